"""Section VII-D and Fig. 10: testing CoM points for robust stability.

10^6 CoMs drawn uniformly in a 1 m x 1 m x 3 m box are classified for the
paper's case and G = lozenge(0.55) with the incremental projection of
section VII-B (``classify_points``): total time (target <= 1 s; paper
~40 s; the authors' code 31.6 s with ~860 SOCPs). Fig. 10: SOCPs versus
the number of query points (1 ... 10^6, several seeds: mean and min-max
band), beside naive testing (one SOCP per point) and the iterations
Algorithm 1 needs for an absolute precision epsilon. Also the median time
of the robustness margin of one CoM (target <= 2 ms).

Run: ``.venv/bin/python benchmarks/bench_testing.py [--quick]``.
"""

from __future__ import annotations

import time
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
    ]
    result_dict["rows"] = rows
    write_json("bench_testing", result_dict)
    print_rows("testing points (section VII-D)", rows)
    return result_dict


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
