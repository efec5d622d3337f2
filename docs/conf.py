"""Sphinx configuration of the robust-posegen documentation.

Build with ``make docs`` (warnings are errors). Nothing here reaches the
network: no intersphinx, and MathJax is served from the build folder
(``sphinx-mathjax-offline``), so the pages also render offline.
"""

import sys
from pathlib import Path

import robust_region

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE / "_ext"))

# -- Project ---------------------------------------------------------------

project = "robust-posegen"
author = "The robust-posegen developers"
copyright = f"2026, {author}"
release = robust_region.__version__
version = ".".join(release.split(".")[:2])

# -- General ---------------------------------------------------------------

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",
    "myst_parser",
    "apiref",
]

source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
language = "en"
add_module_names = False  # the page title names the module

# Cross-references must resolve: a :func:`name` that points nowhere is a
# warning, hence an error. Names of other libraries (no intersphinx, to
# stay offline) are not checked.
nitpicky = True
nitpick_ignore_regex = [
    (
        r"py:.*",
        r"(?s)(numpy|np|npt|scipy|casadi|ca|pinocchio|pin|coal|hppfcl"
        r"|meshcat|matplotlib|mpl|mpl_toolkits|dask|distributed|clarabel"
        r"|cdd|tqdm|trimesh|robot_descriptions|example_robot_data|os"
        r"|pathlib|typing"
        r"|collections|json|logging|argparse|io|subprocess|concurrent"
        r"|threading|dataclasses|enum|types|contextlib|abc|numbers"
        r"|hashlib|tempfile)(\..*)?",
    ),
    # Names that annotations use unqualified (standard library, matplotlib).
    (
        "py:class",
        r"(Path|Any|Callable|Iterator|Iterable|Mapping|Sequence|Figure)",
    ),
    # Private names are not documented: a reference to one stays code.
    (r"py:.*", r"(?s)(.*\.)?_[A-Za-z]\w*"),
    # Type variables and aliases without a docstring.
    ("py:class", r"robust_region\.scale\.Key|CollisionGeometry"),
]

# -- autodoc, napoleon (Google style) ------------------------------------

# One page per public module of these packages (docs/_ext/apiref.py).
apiref_packages = ["robust_region", "posegen", "robots"]
apiref_folder = "api/generated"
autodoc_default_options = {
    "members": True,
    "show-inheritance": True,
    "ignore-module-all": True,
}
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_preserve_defaults = True
autodoc_type_aliases = {
    "npt.ArrayLike": "numpy.typing.ArrayLike",
    "ArrayLike": "numpy.typing.ArrayLike",
}
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_rtype = False
napoleon_attr_annotations = True

# -- MyST (Markdown pages) ---------------------------------------------------

myst_enable_extensions = [
    "amsmath",
    "colon_fence",
    "deflist",
    "dollarmath",
    "substitution",
]
myst_substitutions = {"release": release}
myst_heading_anchors = 3

# -- HTML --------------------------------------------------------------------

html_theme = "furo"
html_title = f"robust-posegen {release}"
html_static_path: list[str] = []
