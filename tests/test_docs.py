"""The documentation site builds without warnings, and its snippets are true.

The build (Sphinx, ``-W --keep-going``, as ``make docs``) runs on a copy of
``docs/`` in a temporary folder, so that the API pages it generates are
not written into the source tree; it needs the ``[docs]`` extra. The
snippet tests need only the package.
"""

from __future__ import annotations

import importlib.util
import pkgutil
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import robust_region

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
README = ROOT / "README.md"

#: One page per concept of the paper (docs/concepts/<name>.md).
CONCEPTS = (
    "static-polygon",
    "robust-polyhedron",
    "prisms",
    "bounds",
    "point-testing",
    "margins",
    "morphing",
    "robust-2d-3d",
    "posture-generation",
    "batch",
)

#: Modules of the [docs] extra that the build imports.
DOCS_MODULES = ("sphinx", "myst_parser", "furo", "sphinx-mathjax-offline")

#: (module page, object) pairs that the API reference must document.
API_OBJECTS = (
    ("robust_region.region", "robust_region.region.static_polygon"),
    ("robust_region.region", "robust_region.region.robust_polyhedron"),
    ("robust_region.region", "robust_region.region.Region"),
    ("robust_region.testing", "robust_region.testing.classify_points"),
    ("robust_region.margin", "robust_region.margin.robustness_margin"),
    ("robust_region.morphing", "robust_region.morphing.morph_polyhedra"),
    ("robust_region.batch", "robust_region.batch.compute_regions"),
    ("posegen.solve", "posegen.solve.solve_posture"),
    ("posegen.problem", "posegen.problem.build_posture_problem"),
    (
        "posegen.constraints.self_collision",
        "posegen.constraints.self_collision.SelfCollision",
    ),
    ("robots.loader", "robots.loader.load_robot"),
)

PAGES = sorted(DOCS.glob("*.md")) + sorted((DOCS / "concepts").glob("*.md"))


def public_modules() -> list[str]:
    """Modules of the three packages without a private part."""
    names = []
    for package in ("robust_region", "posegen", "robots"):
        root = importlib.import_module(package)
        names.append(package)
        for info in pkgutil.walk_packages(root.__path__, f"{package}."):
            if not any(p.startswith("_") for p in info.name.split(".")):
                names.append(info.name)
    return names


@pytest.fixture(scope="module")
def site(tmp_path_factory) -> Path:
    """The HTML site, built from a copy of docs/ with warnings as errors."""
    missing = [m for m in DOCS_MODULES if importlib.util.find_spec(m) is None]
    if missing:
        pytest.skip(
            f"the [docs] extra is not installed ({', '.join(missing)} "
            "missing): pip install -e '.[docs]', or run make docs"
        )
    source = tmp_path_factory.mktemp("docs-source")
    shutil.copytree(
        DOCS,
        source,
        dirs_exist_ok=True,
        ignore=shutil.ignore_patterns("_build", "generated", "__pycache__"),
    )
    html = tmp_path_factory.mktemp("docs-html")
    done = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q"]
        + ["-b", "html", str(source), str(html)],
        cwd=source,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert done.returncode == 0, done.stderr[-5000:]
    return html


def test_concept_pages_are_built(site):
    for name in CONCEPTS:
        page = (site / "concepts" / f"{name}.html").read_text()
        assert "What is certified" in page, name
        assert "api/generated/" in page, f"{name} links no API page"
    index = (site / "index.html").read_text()
    for name in CONCEPTS:
        assert f'href="concepts/{name}.html"' in index, name
    for page in ("getting-started", "citing", "api/index"):
        assert (site / f"{page}.html").is_file(), page


def test_every_public_module_has_an_api_page(site):
    pages = site / "api" / "generated"
    missing = [
        m for m in public_modules() if not (pages / f"{m}.html").is_file()
    ]
    assert not missing
    assert not (pages / "robust_region._validation.html").exists()


@pytest.mark.parametrize(("page", "target"), API_OBJECTS)
def test_api_pages_document_the_objects(site, page, target):
    html = (site / "api" / "generated" / f"{page}.html").read_text()
    assert f'id="{target}"' in html


def test_package_pages_link_the_reexported_api(site):
    html = (site / "api" / "generated" / "robust_region.html").read_text()
    assert "robust_region.region.html#robust_region.region.static_polygon" in (
        html
    )
    html = (site / "api" / "generated" / "posegen.html").read_text()
    assert "posegen.solve.html#posegen.solve.solve_posture" in html


def test_math_renders_offline(site):
    assert (site / "_static" / "mathjax" / "tex-chtml.js").is_file()
    page = (site / "concepts" / "robust-polyhedron.html").read_text()
    scripts = re.findall(r'<script[^>]*src="([^"]+)"', page)
    assert scripts and not [s for s in scripts if "://" in s], scripts


def test_citation_metadata_match_the_version():
    version = robust_region.__version__
    cff = (ROOT / "CITATION.cff").read_text()
    assert re.search(r"^cff-version: 1\.2\.0$", cff, re.M)
    assert re.search(rf"^version: {re.escape(version)}$", cff, re.M)
    assert re.search(r"^license: BSD-3-Clause$", cff, re.M)
    assert "doi: 10.1109/TRO.2017.2786683" in cff
    assert "preferred-citation:" in cff
    citing = (DOCS / "citing.md").read_text()
    assert f"version = {{{version}}}" in citing
    assert "doi     = {10.1109/TRO.2017.2786683}" in citing


def _python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


def _is_subsequence(lines: list[str], of: list[str]) -> bool:
    remaining = iter(of)
    return all(line in remaining for line in lines)


def test_posture_and_first_snippets_come_from_the_readme_tour():
    """The getting-started snippets and every posegen snippet are the
    README tour's code (lines dropped at most), so they stay true."""
    tour = [
        [line for line in block.splitlines() if line.strip()]
        for block in _python_blocks(README)
    ]
    for page in PAGES:
        for block in _python_blocks(page):
            if page.name != "getting-started.md" and not _uses_posegen(block):
                continue
            lines = [line for line in block.splitlines() if line.strip()]
            assert any(_is_subsequence(lines, t) for t in tour), (
                f"{page.name}: a snippet is not from the README tour:\n{block}"
            )


def _uses_posegen(block: str) -> bool:
    return bool(
        re.search(r"^\s*(from|import) (posegen|robots)\b", block, re.M)
    )


def _snippets(posegen: bool) -> list:
    """The pages' Python snippets (each distinct one once)."""
    cases, seen = [], set()
    for page in PAGES:
        for index, block in enumerate(_python_blocks(page)):
            if _uses_posegen(block) == posegen and block not in seen:
                seen.add(block)
                cases.append(pytest.param(block, id=f"{page.stem}-{index}"))
    return cases


@pytest.mark.parametrize("block", _snippets(posegen=False))
def test_region_snippets_run(block, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "<docs snippet>", "exec"), {})  # noqa: S102


@pytest.mark.slow
@pytest.mark.parametrize("block", _snippets(posegen=True))
def test_posture_snippets_run(block, tmp_path, monkeypatch, capsys):
    pytest.importorskip("casadi", reason="needs the [posegen] extra")
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "<docs snippet>", "exec"), {})  # noqa: S102
