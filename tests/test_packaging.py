"""An installed wheel works from any folder; the core needs no posegen
dependency.

The wheel is built from a copy of the source tree (build isolation, so
its build requirements are checked too), unpacked in a temporary folder
and put first on ``PYTHONPATH`` of processes started in an unrelated
folder: every import must then come from the wheel, with its package
data, not from the repository.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

#: Imports the core (robust_region) must not need.
HEAVY = (
    "pinocchio",
    "casadi",
    "coal",
    "example_robot_data",
    "meshcat",
    "matplotlib",
    "dask",
    "distributed",
)


def _source_copy(target: Path) -> Path:
    ignore = shutil.ignore_patterns(
        ".venv",
        ".git",
        "out",
        "build",
        "dist",
        "*.egg-info",
        "__pycache__",
        ".*_cache",
        ".hypothesis",
    )
    shutil.copytree(ROOT, target, ignore=ignore)
    return target


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    base = tmp_path_factory.mktemp("wheel")
    source = _source_copy(base / "source")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            "--quiet",
            "--wheel-dir",
            str(base / "dist"),
            str(source),
        ],
        check=True,
        capture_output=True,
        timeout=600,
    )
    (path,) = (base / "dist").glob("robust_posegen-*.whl")
    return path


@pytest.fixture(scope="module")
def site(wheel, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("site")
    with zipfile.ZipFile(wheel) as archive:
        archive.extractall(folder)
    return folder


def _run(site: Path, cwd: Path, *argv: str, timeout: float = 600):
    env = {**os.environ, "PYTHONPATH": str(site)}
    return subprocess.run(
        [sys.executable, *argv],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_wheel_contents(wheel):
    with zipfile.ZipFile(wheel) as archive:
        names = set(archive.namelist())
        metadata = next(n for n in names if n.endswith("METADATA"))
        text = archive.read(metadata).decode()
    for data in (
        "robust_region/data/paper_stance.json",
        "robust_region/data/stances.jsonl",
        "posegen/scenarios/talos_feet_hand.json",
        "robust_region/__main__.py",
        "posegen/__main__.py",
        "robust_region/py.typed",
    ):
        assert data in names
    assert any(n.endswith("licenses/LICENSE") for n in names)
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
    assert "License-Expression: BSD-3-Clause" in text
    assert "Provides-Extra: scale" in text and "Provides-Extra: all" in text
    core = [
        line
        for line in text.splitlines()
        if line.startswith("Requires-Dist:") and "extra ==" not in line
    ]
    assert not any("pin" in line.split()[1] for line in core), core


def test_installed_wheel_runs_from_any_folder(site, tmp_path):
    work = tmp_path / "elsewhere"
    work.mkdir()
    where = _run(
        site,
        work,
        "-c",
        "import posegen, robust_region, robots; "
        "print(posegen.__file__); print(robust_region.__file__); "
        "print(robots.__file__)",
    )
    assert where.returncode == 0, where.stderr
    for line in where.stdout.split():
        assert line.startswith(str(site)), line
    version = _run(site, work, "-m", "robust_region", "--version")
    assert version.returncode == 0
    assert version.stdout.startswith("robust-region 0.")
    region = _run(
        site,
        work,
        "-m",
        "robust_region",
        "robust",
        "paper_stance",
        "--lozenge",
        "0.55",
        "--out",
        "P.json",
    )
    assert region.returncode == 0, region.stderr
    assert "converged" in region.stdout and (work / "P.json").is_file()
    demo = _run(site, work, "-m", "posegen", "demo", "--out", "demo")
    assert demo.returncode == 0, demo.stderr
    for name in ("talos_feet", "talos_feet_hand", "talos_foot_hand"):
        assert (work / "demo" / name / "viewer.html").is_file()
    assert "report.md" in demo.stdout and "viewer.html" in demo.stdout


def test_core_needs_no_posegen_dependency(tmp_path):
    """robust_region (library and CLI) with the heavy imports blocked."""
    code = f"""
import sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {HEAVY!r}:
            raise ImportError("blocked: " + name)
        return None
sys.meta_path.insert(0, Block())
import robust_region as rr
from robust_region.examples import paper_stance
stance = paper_stance()
P = rr.robust_polyhedron(stance, rr.lozenge(0.55, stance.gravity), tol=3e-2)
assert P.measure_inner > 0.4, P.measure_inner
from robust_region.cli import main
assert main(["static", "paper_stance", "--out", "polygon.json"]) == 0
try:
    import posegen
except ImportError as exn:
    assert "pip install 'robust-posegen[posegen]'" in str(exn), exn
else:
    raise AssertionError("posegen imported without its dependencies")
"""
    done = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
