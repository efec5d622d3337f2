"""Shared helpers of the benchmark and paper-reproduction scripts.

* :func:`measure`: median wall time of N runs after a warm-up, with min
  and max (a :class:`Timing`);
* :func:`machine_info`: CPU model, cores, Python and library versions and
  the date, written at the top of ``REPORT.md``;
* :func:`output_dir`, :func:`write_json`, :func:`save_figure`: every
  script writes its JSON and PNG to ``benchmarks/out/`` or to the folder
  named by the ``ROBUST_BENCH_OUT`` environment variable (``run_all.py
  --out`` sets it, so the tests never overwrite the committed results);
* :func:`row` and :func:`print_rows`: the "ours vs paper vs authors' code
  vs target" rows each script returns and ``run_all.py`` tabulates.

All times are in [s], volumes in [m^3], areas in [m^2].
"""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import math
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Iterable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import matplotlib

matplotlib.use("Agg")

#: Default output folder of the scripts.
DEFAULT_OUT = Path(__file__).resolve().parent / "out"

#: Environment variable overriding :data:`DEFAULT_OUT`.
OUT_ENV = "ROBUST_BENCH_OUT"

#: Resolution of the PNGs [dots per inch]; kept low for small files.
DPI = 90

#: Distributions whose versions the report lists.
LIBRARIES = (
    "robust-posegen",
    "numpy",
    "scipy",
    "clarabel",
    "pycddlib-standalone",
    "matplotlib",
    "casadi",
    "pin",
)


class Timing(NamedTuple):
    """Wall times of repeated runs [s].

    Attributes:
        median: Median over the timed runs [s].
        minimum: Fastest run [s].
        maximum: Slowest run [s].
        runs: Number of timed runs (after the warm-up).
        cpu_median: Median process CPU time of the runs [s]; on a loaded
            machine it estimates the unloaded wall time better.
    """

    median: float
    minimum: float
    maximum: float
    runs: int
    cpu_median: float

    def as_dict(self) -> dict[str, float]:
        """The timing as a JSON-ready dict."""
        return {
            "median_s": self.median,
            "min_s": self.minimum,
            "max_s": self.maximum,
            "runs": self.runs,
            "cpu_median_s": self.cpu_median,
        }


def measure(
    function: Callable[[], Any], runs: int = 5, warmup: int = 1
) -> tuple[Timing, Any]:
    """Median wall time of ``runs`` calls after ``warmup`` untimed calls.

    Args:
        function: Called without arguments.
        runs: Timed calls (at least 1).
        warmup: Untimed calls first (imports, caches, allocator).

    Returns:
        The timing and the result of the last call.
    """
    result = None
    for _ in range(warmup):
        result = function()
    samples, cpu = [], []
    for _ in range(max(1, runs)):
        start, start_cpu = time.perf_counter(), time.process_time()
        result = function()
        samples.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    timing = Timing(
        statistics.median(samples),
        min(samples),
        max(samples),
        len(samples),
        statistics.median(cpu),
    )
    return timing, result


def output_dir() -> Path:
    """The folder the scripts write to (created if missing)."""
    path = Path(os.environ.get(OUT_ENV, str(DEFAULT_OUT)))
    path.mkdir(parents=True, exist_ok=True)
    return path


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _version(name: str) -> str:
    try:
        return importlib.metadata.version(name)
    except importlib.metadata.PackageNotFoundError:
        return "not installed"


def machine_info() -> dict[str, Any]:
    """CPU, cores, load, Python and library versions, and the date."""
    try:
        load = list(os.getloadavg())
    except OSError:
        load = []
    return {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "load_average": load,
        "platform": platform.platform(),
        "python": sys.version.split()[0],
        "libraries": {name: _version(name) for name in LIBRARIES},
        "date": datetime.datetime.now().isoformat(timespec="seconds"),
    }


def _clean(value: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, NaN to None."""
    if isinstance(value, Mapping):
        return {str(k): _clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_clean(v) for v in value]
    if hasattr(value, "tolist"):
        return _clean(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def write_text_atomic(path: Path, text: str) -> Path:
    """Write a text file atomically (:func:`robust_region.files.write_text`).

    An interrupted run leaves the previous file intact; the parent folder
    is created if missing.
    """
    from robust_region.files import write_text

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_text(path, text)


def write_json(name: str, data: Mapping[str, Any]) -> Path:
    """Write ``data`` (plus the machine info) as ``<out>/<name>.json``.

    Args:
        name: File stem, e.g. ``"bench_static"``.
        data: JSON-ready mapping (numpy values are converted; non-finite
            floats become null).

    Returns:
        The path written.
    """
    payload = dict(data)
    payload.setdefault("machine", machine_info())
    path = output_dir() / f"{name}.json"
    return write_text_atomic(
        path, json.dumps(_clean(payload), indent=2) + "\n"
    )


def save_figure(figure: Any, name: str) -> Path:
    """Save a matplotlib figure as ``<out>/<name>.png`` and close it."""
    import matplotlib.pyplot as plt

    path = output_dir() / f"{name}.png"
    figure.savefig(path, dpi=DPI, bbox_inches="tight")
    plt.close(figure)
    return path


def row(
    experiment: str,
    ours: float | None,
    unit: str,
    *,
    target: float | None = None,
    paper: float | str | None = None,
    authors: float | str | None = None,
    note: str = "",
    lower_is_better: bool = True,
    cpu: float | None = None,
) -> dict[str, Any]:
    """One line of the comparison table.

    Args:
        experiment: What is measured.
        ours: Our value (this machine), in ``unit``.
        unit: Unit of every numeric column (``"s"``, ``"ms"``, ``"m^3"``).
        target: The design target, if any.
        paper: The paper's value (number or text).
        authors: The authors' code run here (number or text).
        note: Why ours differs, conventions, etc.
        lower_is_better: Whether meeting the target means ``ours <=
            target`` (else ``ours >= target``).
        cpu: For timings, our median process CPU time in ``unit``.

    Returns:
        The row, with ``"meets_target"`` and ``"meets_target_cpu"`` (None
        without a target or value).
    """

    def meets(value: float | None) -> bool | None:
        if target is None or value is None or not math.isfinite(value):
            return None
        return value <= target if lower_is_better else value >= target

    return {
        "experiment": experiment,
        "ours": ours,
        "cpu": cpu,
        "unit": unit,
        "target": target,
        "paper": paper,
        "authors": authors,
        "meets_target": meets(ours),
        "meets_target_cpu": meets(cpu),
        "note": note,
    }


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def format_rows(rows: Iterable[Mapping[str, Any]]) -> list[str]:
    """Plain-text table lines of comparison rows."""
    lines = [
        f"{'experiment':<46} {'ours':>10} {'cpu':>8} {'target':>9} "
        f"{'paper':>9} {'authors':>10} unit"
    ]
    for r in rows:
        verdict = {True: " ok", False: " OVER", None: ""}[r["meets_target"]]
        lines.append(
            f"{r['experiment'][:46]:<46} {_cell(r['ours']):>10} "
            f"{_cell(r['cpu']):>8} {_cell(r['target']):>9} "
            f"{_cell(r['paper']):>9} {_cell(r['authors']):>10} "
            f"{r['unit']}{verdict}"
        )
    return lines


def print_rows(title: str, rows: Iterable[Mapping[str, Any]]) -> None:
    """Print a titled comparison table."""
    print(f"== {title}")
    for line in format_rows(rows):
        print(line)


def run_capped(
    engine: Any, *, tol: float, max_iter: int, max_seconds: float
) -> float:
    """Step a recursive-projection engine with a wall-time budget.

    Args:
        engine: A :class:`~robust_region.projection3d.RecursiveProjection3D`.
        tol: Stop at this relative volume gap [-].
        max_iter: Stop after this many steps.
        max_seconds: Stop once this much wall time is spent [s].

    Returns:
        The wall time spent [s].
    """
    start = time.perf_counter()
    for _ in range(max_iter):
        if engine.relative_gap <= tol or engine.converged:
            break
        if time.perf_counter() - start > max_seconds:
            break
        engine.step()
    return time.perf_counter() - start


def quick_flag(description: str) -> bool:
    """Parse the ``--quick`` flag of a script's command line."""
    import argparse

    parser = argparse.ArgumentParser(description=description)
    parser.add_argument(
        "--quick", action="store_true", help="reduced run (for the tests)"
    )
    return bool(parser.parse_args().quick)


def intersection_measure(A: Any, b: Any) -> float:
    """Volume (area in 2D) of :math:`\\{x \\mid A x \\le b\\}`, 0 if flat.

    A plain qhull computation from the Chebyshev centre (scipy ``linprog``
    and ``HalfspaceIntersection``), without the vertex/facet consistency
    check of :func:`robust_region.polyhedron.polyhedron_from_halfspaces`,
    which rejects intersections of polytopes with nearly coplanar facets
    (see :func:`delta`).

    Args:
        A: Normals, shape (m, d).
        b: Offsets [m], shape (m,).

    Returns:
        The measure [m^d].
    """
    import numpy as np
    from scipy.optimize import linprog
    from scipy.spatial import ConvexHull, HalfspaceIntersection

    A = np.asarray(A, dtype=float)
    b = np.asarray(b, dtype=float)
    norms = np.linalg.norm(A, axis=1)
    A, b = A / norms[:, None], b / norms
    d = A.shape[1]
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    lp = linprog(
        cost,
        A_ub=np.column_stack([A, np.ones(len(A))]),
        b_ub=b,
        bounds=[(None, None)] * d + [(0.0, None)],
    )
    if not lp.success or lp.x[-1] <= 1e-9:
        return 0.0
    halfspaces = np.column_stack([A, -b])
    vertices = HalfspaceIntersection(halfspaces, lp.x[:d]).intersections
    return float(ConvexHull(vertices).volume)


def delta(P1: Any, P2: Any) -> float:
    """Eq. (31) between two polytopes with H-reps ``A x <= b``.

    Same value as :func:`robust_region.polyhedron.symmetric_difference`,
    which however returns 1 (no common interior) when its vertex
    enumeration of :math:`P_1 \\cap P_2` fails, e.g. for a right prism whose
    top plane is nearly coplanar with a facet of P.
    """
    import numpy as np

    v1 = intersection_measure(P1.A, P1.b)
    v2 = intersection_measure(P2.A, P2.b)
    common = intersection_measure(
        np.vstack([P1.A, P2.A]), np.concatenate([P1.b, P2.b])
    )
    return float(np.clip((v1 + v2 - 2.0 * common) / (v1 + v2), 0.0, 1.0))
