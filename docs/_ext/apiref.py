"""Sphinx glue for the API reference of robust-posegen.

* **Re-exported names.** The packages re-export their API
  (``robust_region.static_polygon`` is ``robust_region.region.
  static_polygon``) and modules import each other's names; autodoc
  documents each object once, at its defining module. The Python domain is
  extended so that a cross-reference to any name under which the object
  can be imported (in the pages and in the docstrings) resolves to that
  documentation, and so that a short name that several objects share
  resolves to the one the referring module means (e.g. the
  ``InvalidInputError`` of :mod:`robust_region` or of :mod:`posegen`).
  Roles wrapped over two docstring lines (`` :func:`robust_region.io.
  stance_from_dict` ``) are read without the line break.
* **One page per public module** (no leading underscore in its path),
  written at the start of each build into ``api/generated/`` (a build
  product, not versioned): ``automodule`` of the module, the table of a
  package's re-exported ``__all__`` names (the ``public-api`` directive:
  each name linked to its documentation, with its one-line summary), and
  a package's submodules with their summaries. Modules are imported by
  path, so a module that its package shadows with a function of the same
  name (``posegen.constraints.self_collision``) is still documented.
* **Docstring conventions.** Module and class attributes are documented
  by ``#:`` comments whose first line often reads ``Meaning [unit]:
  details``; napoleon would take ``Meaning [unit]`` for a type, so
  attribute, data and property docstrings are parsed as ordinary Google
  docstrings (their types come from the annotations). Members that a
  class's ``Attributes:`` section already documents (NamedTuple fields,
  protocol properties) are not documented a second time. Signatures are
  made parseable: a type alias inside a union is shown by its name
  (``numpy.typing.ArrayLike | None``) and a dataclass field's
  ``<factory>`` default as ``...``.
"""

from __future__ import annotations

import functools
import importlib
import inspect
import pkgutil
import re
import sys
from pathlib import Path
from typing import Any

from docutils import nodes
from docutils.statemachine import StringList
from sphinx.application import Sphinx
from sphinx.domains.python import PythonDomain
from sphinx.ext.napoleon import _process_docstring as _napoleon_process
from sphinx.util.docutils import SphinxDirective
from sphinx.util.rst import escape

#: Object kinds whose docstrings napoleon would split as ``type: text``.
_ATTRIBUTE_KINDS = frozenset({"attribute", "data", "property"})

_FORWARD_REF = re.compile(r"TypeAliasForwardRef\('([^']*)'\)")
_SECTION_ITEM = re.compile(r"^(\s+)(\w+)(\s*\(.*\))?\s*:")


@functools.lru_cache(maxsize=None)
def _lookup(dotted: str) -> tuple[Any, tuple[str, ...]] | None:
    """The deepest object on the path ``dotted`` and the parts left over.

    ``robots.RobotModel.lower_limits`` gives ``(RobotModel,
    ("lower_limits",))`` when the attribute exists only on instances (a
    dataclass field); None when no module prefix imports.
    """
    parts = dotted.split(".")
    for cut in range(len(parts), 0, -1):
        try:
            obj: Any = importlib.import_module(".".join(parts[:cut]))
        except ImportError:
            continue
        except Exception:  # noqa: BLE001 - a name that is no module
            return None
        rest = parts[cut:]
        while rest and hasattr(obj, rest[0]):
            obj = getattr(obj, rest.pop(0))
        return obj, tuple(rest)
    return None


def canonical_name(obj: Any) -> str | None:
    """``module.qualname`` where ``obj`` is defined, None if unknown."""
    if inspect.ismodule(obj):
        return obj.__name__
    if isinstance(obj, property) and obj.fget is not None:
        obj = obj.fget
    module = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    if not isinstance(module, str) or not isinstance(qualname, str):
        return None
    return f"{module}.{qualname}"


class ProjectPythonDomain(PythonDomain):
    """The Python domain, resolving imported names to their definition."""

    _suffixes: tuple[int, dict[str, list[str]]] = (-1, {})

    def _by_suffix(self) -> dict[str, list[str]]:
        """Documented names by each of their dotted suffixes (cached)."""
        if self._suffixes[0] != len(self.objects):
            index: dict[str, list[str]] = {}
            for oname, entry in self.objects.items():
                if entry.aliased:
                    continue
                parts = oname.split(".")
                for cut in range(1, len(parts)):
                    index.setdefault(".".join(parts[cut:]), []).append(oname)
            self._suffixes = (len(self.objects), index)
        return self._suffixes[1]

    def _find_specific(
        self, modname: str, classname: str, name: str, type: str | None
    ) -> list[tuple[str, Any]]:
        """``PythonDomain.find_obj`` in search mode 1, by the suffix index.

        Same order as Sphinx (``module.Class.name``, ``module.name``,
        ``name``, then any object whose name ends with ``.name``), without
        scanning every object for each of the thousands of type names in
        the signatures.
        """
        if type is None:
            objtypes: list[str] | None = list(self.object_types)
        else:
            objtypes = self.objtypes_for_role(type)
        if objtypes is None:
            return []
        candidates = [name]
        if modname:
            candidates.insert(0, f"{modname}.{name}")
            if classname:
                candidates.insert(0, f"{modname}.{classname}.{name}")
        for candidate in candidates:
            entry = self.objects.get(candidate)
            if entry is not None and entry.objtype in objtypes:
                return [(candidate, entry)]
        return [
            (oname, self.objects[oname])
            for oname in self._by_suffix().get(name, ())
            if self.objects[oname].objtype in objtypes
        ]

    def find_obj(  # type: ignore[override]
        self,
        env: Any,
        modname: str,
        classname: str,
        name: str,
        type: str | None,
        searchmode: int = 0,
    ) -> list[tuple[str, Any]]:
        """Find an object; see the module docstring for the additions."""
        name = "".join(name.split())
        if searchmode == 1:
            matches = self._find_specific(modname, classname, name, type)
        else:
            matches = super().find_obj(
                env, modname, classname, name, type, searchmode
            )
        if len(matches) == 1:
            return matches
        candidates = []
        if modname and classname:
            candidates.append(f"{modname}.{classname}.{name}")
        if modname:
            candidates.append(f"{modname}.{name}")
        candidates.append(name)
        for candidate in candidates:
            found = _lookup(candidate)
            if found is None:
                continue
            target = canonical_name(found[0])
            if target is None or (found[1] and inspect.ismodule(found[0])):
                continue
            target = ".".join([target, *found[1]])
            if target in self.objects:
                return [(target, self.objects[target])]
        if not matches:
            # A docstring inherited by a subclass in another module still
            # names its objects relative to the base class's module.
            matches = [
                (oname, self.objects[oname])
                for oname in self._by_suffix().get(name, ())
            ]
        if len(matches) > 1 and modname:
            package = modname.split(".")[0]
            for prefix in (modname, package):
                near = [m for m in matches if m[0].startswith(prefix + ".")]
                if len(near) == 1:
                    return near
        return matches


class PublicApi(SphinxDirective):
    """``.. public-api:: package``: table of the re-exported ``__all__``."""

    required_arguments = 1

    def run(self) -> list[nodes.Node]:
        """Parse a list-table of links and one-line summaries."""
        package = importlib.import_module(self.arguments[0])
        rows = []
        for name in getattr(package, "__all__", ()):
            obj = getattr(package, name)
            target = canonical_name(obj)
            if target is None or target == f"{package.__name__}.{name}":
                continue  # data (e.g. __version__) or defined here
            rows += [
                f"   * - :py:obj:`{name} <{target}>`",
                f"     - {_summary(obj) or '-'}",
            ]
        if not rows:
            return []
        lines = [
            ".. rubric:: Public API",
            "",
            f"Importable as ``{package.__name__}.NAME``; each name links to "
            "its defining module.",
            "",
            ".. list-table::",
            "   :widths: 30 70",
            "",
            *rows,
        ]
        container = nodes.container()
        self.state.nested_parse(
            StringList(lines, source=f"<public-api {package.__name__}>"),
            self.content_offset,
            container,
        )
        return container.children


def _summary(obj: Any) -> str:
    """First paragraph of a docstring, on one line."""
    return " ".join((inspect.getdoc(obj) or "").split("\n\n")[0].split())


def public_modules(package: str) -> list[str]:
    """``package`` and its submodules without a private part, sorted."""
    root = importlib.import_module(package)
    names = [package]
    for info in pkgutil.walk_packages(root.__path__, f"{package}."):
        if not any(part.startswith("_") for part in info.name.split(".")):
            names.append(info.name)
    return sorted(names)


def _module_page(name: str, modules: list[str]) -> str:
    """The reST source of the page of module ``name``."""
    children = [
        m for m in modules if m.rpartition(".")[0] == name and m != name
    ]
    lines = [
        escape(name),
        "=" * len(escape(name)),
        "",
        f".. automodule:: {name}",
        "",
        f".. public-api:: {name}",
        "",
    ]
    if children:
        lines += [
            ".. rubric:: Modules",
            "",
            ".. list-table::",
            "   :widths: 35 65",
            "",
        ]
        for child in children:
            module = importlib.import_module(child)
            lines += [
                f"   * - :py:mod:`{child}`",
                f"     - {_summary(module) or '-'}",
            ]
        lines += ["", ".. toctree::", "   :hidden:", ""]
        lines += [f"   {child}" for child in children]
        lines.append("")
    return "\n".join(lines)


def _write_pages(app: Sphinx) -> None:
    """``builder-inited``: one page per public module, stale ones removed."""
    folder = Path(app.srcdir) / app.config.apiref_folder
    folder.mkdir(parents=True, exist_ok=True)
    modules = [
        name
        for package in app.config.apiref_packages
        for name in public_modules(package)
    ]
    wanted = {f"{name}.rst": _module_page(name, modules) for name in modules}
    for path in folder.glob("*.rst"):
        if path.name not in wanted:
            path.unlink()
    for filename, text in wanted.items():
        path = folder / filename
        if not path.exists() or path.read_text() != text:
            path.write_text(text)  # unchanged pages keep their mtime


def _process_docstring(
    app: Sphinx,
    what: str,
    name: str,
    obj: Any,
    options: Any,
    lines: list[str],
) -> None:
    """Napoleon, with attribute docstrings parsed as plain docstrings."""
    if what in _ATTRIBUTE_KINDS:
        what = "object"
    _napoleon_process(app, what, name, obj, options, lines)


def _section_names(cls: Any, section: str = "Attributes") -> set[str]:
    """Names listed in one Google section of a class docstring."""
    names: set[str] = set()
    lines = (inspect.getdoc(cls) or "").splitlines()
    try:
        start = lines.index(f"{section}:") + 1
    except ValueError:
        return names
    indent = None
    for line in lines[start:]:
        if line and not line[0].isspace():
            break
        match = _SECTION_ITEM.match(line)
        if match and (indent is None or len(match.group(1)) == indent):
            indent = len(match.group(1))
            names.add(match.group(2))
    return names


def _owner(function: Any) -> Any:
    """The class that defines ``function`` (a property's getter)."""
    module = sys.modules.get(getattr(function, "__module__", ""))
    owner: Any = module
    for part in function.__qualname__.split(".")[:-1]:
        owner = getattr(owner, part, None)
    return owner if inspect.isclass(owner) else None


def _skip_member(
    app: Sphinx, what: str, name: str, obj: Any, skip: bool, options: Any
) -> bool | None:
    """Skip members already documented by the ``Attributes:`` section."""
    doc = getattr(obj, "__doc__", None)
    if isinstance(doc, str) and doc.startswith("Alias for field number"):
        return True  # a NamedTuple field: the class documents it
    if isinstance(obj, property) and obj.fget is not None:
        owner = _owner(obj.fget)
        if owner is not None and name in _section_names(owner):
            return True
    return None


def _signature(
    app: Sphinx,
    what: str,
    name: str,
    obj: Any,
    options: Any,
    signature: str | None,
    return_annotation: str | None,
) -> tuple[str | None, str | None]:
    """Signatures that the Python domain can parse and show."""

    def clean(text: str | None) -> str | None:
        if text is None:
            return None
        # A dataclass field's default_factory shows as ``<factory>``, which
        # the signature parser cannot read (it would split the annotations
        # at their commas).
        return _FORWARD_REF.sub(r"\1", text).replace("<factory>", "...")

    return clean(signature), clean(return_annotation)


def _join_wrapped_roles(app: Sphinx, doctree: nodes.document) -> None:
    """``doctree-read``: a role wrapped after a dot, read as one name."""
    from sphinx.addnodes import pending_xref

    for node in doctree.findall(pending_xref):
        target = node.get("reftarget", "")
        if node.get("refdomain") != "py" or not re.search(r"\.\s", target):
            continue
        node["reftarget"] = re.sub(r"\.\s+", ".", target)
        for text in list(node.findall(nodes.Text)):
            joined = re.sub(r"\.\s+", ".", str(text))
            if joined != str(text):
                text.parent.replace(text, nodes.Text(joined))


def setup(app: Sphinx) -> dict[str, Any]:
    """Register the domain, the directive and the autodoc hooks."""
    app.setup_extension("sphinx.ext.autodoc")
    app.setup_extension("sphinx.ext.napoleon")
    for listener in list(app.events.listeners["autodoc-process-docstring"]):
        if listener.handler is _napoleon_process:
            app.disconnect(listener.id)
    app.connect("autodoc-process-docstring", _process_docstring)
    app.connect("autodoc-skip-member", _skip_member)
    app.connect("autodoc-process-signature", _signature)
    app.connect("doctree-read", _join_wrapped_roles)
    app.add_domain(ProjectPythonDomain, override=True)
    app.add_directive("public-api", PublicApi)
    app.add_config_value("apiref_packages", [], "env", list)
    app.add_config_value("apiref_folder", "api/generated", "env", str)
    app.connect("builder-inited", _write_pages)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
