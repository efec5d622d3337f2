"""Section VII-D and Fig. 10: testing CoM points for robust stability.

10^6 CoMs drawn uniformly in a 1 m x 1 m x 3 m box are classified for the
paper's case and G = lozenge(0.55) with the incremental projection of
section VII-B (``classify_points``): total time (target <= 1 s; paper
~40 s; the authors' code 31.6 s with ~860 SOCPs). Fig. 10: SOCPs versus
the number of query points (1 ... 10^6, several seeds: mean and min-max
band), beside naive testing (one SOCP per point) and the iterations
Algorithm 1 needs for an absolute precision epsilon. Also the median time
of the robustness margin of one CoM (target <= 2 ms).

Scale (issue 13, item 4): the peak memory (``VmHWM`` of a fresh
subprocess) and the time of ``classify_points`` at 10^7 points (10^5 with
``--quick``), target <= 400 MB with every point decided; the
measurements of the code before the chunked classifier are kept as
:data:`BEFORE_SCALE` for the comparison.

Run: ``.venv/bin/python benchmarks/bench_testing.py [--quick]``.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from common import (
    measure,
    print_rows,
    quick_flag,
    row,
    save_figure,
    write_json,
)

from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.margin import robustness_margin
from robust_region.projection3d import RecursiveProjection3D
from robust_region.socp import build_support_problem
from robust_region.solver import SupportOracle
from robust_region.testing import classify_points

GM = 0.55  # [m/s^2]
BOX_LOW = np.array([-0.5, -0.5, -1.5])  # [m]
BOX_HIGH = np.array([0.5, 0.5, 1.5])  # [m]
TARGET_TOTAL = 1.0  # [s] for 10^6 points
PAPER_TOTAL = 40.0  # [s]
AUTHORS_TOTAL = 31.6  # [s]
AUTHORS_SOCPS = 860
TARGET_MARGIN = 2e-3  # [s]
EPSILONS = (2.5e-1, 2.5e-2, 2.5e-3, 2.5e-4)  # Fig. 10 [m^3]
EPSILON_BUDGET = 45.0  # wall-time cap of the Algorithm 1 run [s]
MARGIN_COM = (0.05, 0.0, 0.0)  # [m]
SCALE_POINTS = 10**7  # quick: 10**5
SCALE_TARGET_MB = 400.0  # peak memory at 10^7 points [MB]
#: Before the chunked classifier (commit f4ac60b, same machine, same
#: points, seed 0): peak VmHWM [MB], bytes per point beyond the points
#: themselves, wall and CPU time [s], SOCPs. The masks of the chunked
#: classifier were identical at 10^5, 10^6 and 10^7 points.
BEFORE_SCALE = {
    10**6: {
        "peak_mb": 209.1,
        "extra_bytes_per_point": 107.9,
        "wall_s": 0.81,
        "cpu_s": 0.77,
        "socps": 787,
    },
    10**7: {
        "peak_mb": 1345.0,
        "extra_bytes_per_point": 102.8,
        "wall_s": 6.55,
        "cpu_s": 6.08,
        "socps": 1958,
    },
}

#: Run in a fresh interpreter: imports, then the points, then the
#: classification; prints the JSON of the measurement.
_SCALE_SCRIPT = """
import json, sys, time
import numpy as np
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1]) * 1024
from robust_region import accelerations as acc
from robust_region.examples import paper_stance
from robust_region.testing import classify_points
n = int(sys.argv[1])
stance = paper_stance()
G = acc.lozenge(%(gm)r, stance.gravity)
classify_points(stance, G, np.zeros((10, 3)))
rng = np.random.default_rng(0)
points = rng.uniform(%(low)r, %(high)r, size=(n, 3))
base = status("VmRSS")
start, start_cpu = time.perf_counter(), time.process_time()
result = classify_points(stance, G, points, rng=0)
wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
peak = status("VmHWM")
print(json.dumps({
    "points": n, "peak_mb": peak / 1e6, "rss_with_points_mb": base / 1e6,
    "extra_bytes_per_point": (peak - base) / n, "wall_s": wall,
    "cpu_s": cpu, "socps": result.solver_calls,
    "undecided": result.rejected_at_max_iter,
    "robust": int(result.mask.sum()),
}))
"""


def scale_measurement(n: int) -> dict[str, Any]:
    """Peak memory and time of ``classify_points`` on n points.

    In a subprocess, so that its peak resident size (``VmHWM``) is that
    of this one call (plus the interpreter, imports and the points).

    Args:
        n: Number of points (uniform in the box, seed 0).

    Returns:
        The measurement: ``peak_mb`` [MB], ``extra_bytes_per_point``
        (beyond the points' own 24 bytes), ``wall_s``, ``cpu_s`` [s],
        ``socps``, ``undecided`` and ``robust`` counts.
    """
    script = _SCALE_SCRIPT % {
        "gm": GM,
        "low": BOX_LOW.tolist(),
        "high": BOX_HIGH.tolist(),
    }
    root = Path(__file__).resolve().parent.parent
    done = subprocess.run(
        [sys.executable, "-c", script, str(n)],
        capture_output=True,
        text=True,
        check=True,
        cwd=root,
    )
    return dict(json.loads(done.stdout.strip().splitlines()[-1]))


def iterations_to_precision(
    stance: Any, G: Any, epsilons: tuple[float, ...]
) -> dict[str, int | None]:
    """SOCPs Algorithm 1 needs to reach each absolute gap [m^3]."""
    engine = RecursiveProjection3D(
        SupportOracle(build_support_problem(stance, G.accelerations))
    )
    reached: dict[str, int | None] = {f"{e:g}": None for e in epsilons}
    start = time.perf_counter()
    for eps in sorted(epsilons, reverse=True):
        while engine.gap > eps and not engine.converged:
            if time.perf_counter() - start > EPSILON_BUDGET:
                return reached
            engine.step()
        reached[f"{eps:g}"] = engine.support_calls
    return reached


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    G = acc.lozenge(GM, stance.gravity)
    exponent = 4 if quick else 6
    counts = np.unique(
        np.round(np.logspace(0, exponent, 2 * exponent + 1)).astype(int)
    )
    seeds = (0, 1) if quick else (0, 1, 2)
    calls = np.zeros((len(seeds), len(counts)))
    wall = np.zeros_like(calls)
    cpu = np.zeros_like(calls)
    for i, seed in enumerate(seeds):
        rng = np.random.default_rng(seed)
        points = rng.uniform(BOX_LOW, BOX_HIGH, size=(counts[-1], 3))
        for j, n in enumerate(counts):
            start_cpu = time.process_time()
            result = classify_points(stance, G, points[:n], rng=seed)
            cpu[i, j] = time.process_time() - start_cpu
            wall[i, j] = result.time_s
            calls[i, j] = result.solver_calls
    epsilons = EPSILONS[:2] if quick else EPSILONS
    reference = iterations_to_precision(stance, G, epsilons)
    margin_timing, margin = measure(
        lambda: robustness_margin(stance, MARGIN_COM, G),
        runs=11 if quick else 51,
        warmup=2,
    )
    scale_points = 10**5 if quick else SCALE_POINTS
    scale = scale_measurement(scale_points)
    before = BEFORE_SCALE.get(scale_points)

    figure, ax = plt.subplots(figsize=(5.5, 4.0))
    ax.fill_between(
        counts,
        calls.min(axis=0),
        calls.max(axis=0),
        alpha=0.3,
        label="min-max",
    )
    ax.loglog(counts, calls.mean(axis=0), "b-", label="incremental (mean)")
    ax.loglog(counts, counts, "r-", label="naive: 1 SOCP per point")
    for eps, value in reference.items():
        if value is not None:
            ax.axhline(value, color="k", linestyle="--", linewidth=0.8)
            ax.text(counts[0], value * 1.08, f"eps = {eps} m^3", fontsize=7)
    ax.set_xlabel("number of query points")
    ax.set_ylabel("number of SOCPs")
    ax.set_title(
        f"Fig. 10: testing, lozenge gm = {GM}, {len(seeds)} seeds",
        fontsize="medium",
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small", loc="upper left")
    save_figure(figure, "fig10_testing")

    n_max = int(counts[-1])
    total = float(np.median(wall[:, -1]))
    total_cpu = float(np.median(cpu[:, -1]))
    socps = float(np.mean(calls[:, -1]))
    result_dict = {
        "script": "bench_testing",
        "quick": quick,
        "counts": counts.tolist(),
        "seeds": list(seeds),
        "solver_calls": calls.tolist(),
        "time_s": wall.tolist(),
        "cpu_s": cpu.tolist(),
        "largest": {
            "points": n_max,
            "median_time_s": total,
            "median_cpu_s": total_cpu,
            "mean_solver_calls": socps,
        },
        "iterations_to_precision": reference,
        "margin": {"com": list(MARGIN_COM), "value": margin}
        | margin_timing.as_dict(),
        "scale": scale | {"before": before},
    }
    full = n_max == 10**6
    rows = [
        row(
            f"classify {n_max:.0e} points (median)",
            total,
            "s",
            cpu=total_cpu,
            target=TARGET_TOTAL if full else None,
            paper=PAPER_TOTAL if full else None,
            authors=AUTHORS_TOTAL if full else None,
        ),
        row(
            f"SOCPs to classify {n_max:.0e} points (mean)",
            socps,
            "SOCPs",
            authors=AUTHORS_SOCPS if full else None,
        ),
        row(
            "robustness margin of one CoM (median)",
            margin_timing.median * 1e3,
            "ms",
            cpu=margin_timing.cpu_median * 1e3,
            target=TARGET_MARGIN * 1e3,
            note=f"margin {margin:.3f} m/s^2 at {MARGIN_COM}",
        ),
        row(
            f"peak memory, classify {scale_points:.0e} points",
            scale["peak_mb"],
            "MB",
            target=SCALE_TARGET_MB if scale_points == SCALE_POINTS else None,
            note=(
                f"{scale['extra_bytes_per_point']:.1f} B/point beyond the "
                f"points' 24; {scale['undecided']} undecided, "
                f"{scale['socps']} SOCPs"
                + (
                    f"; before: {before['peak_mb']:.0f} MB, "
                    f"{before['extra_bytes_per_point']:.0f} B/point"
                    if before
                    else ""
                )
            ),
        ),
        row(
            f"classify {scale_points:.0e} points (one run)",
            scale["wall_s"],
            "s",
            cpu=scale["cpu_s"],
            note=(
                f"before: {before['wall_s']:.1f} s wall, "
                f"{before['cpu_s']:.1f} s CPU"
                if before
                else ""
            ),
        ),
    ]
    result_dict["rows"] = rows
    write_json("bench_testing", result_dict)
    print_rows("testing points (section VII-D)", rows)
    return result_dict


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
