"""Robust polyhedron P of the paper's 3-contact case (sections VI, V-B).

(a) Fig. 7: G = lozenge(0.55), 50 iterations of Algorithm 1: wall time
    (target median <= 60 ms; paper 1.29 s; the authors' code 1.4-1.7 s for
    an absolute gap of 0.032-0.048 m^3), its split into init, SOCP,
    volumes, invalidation and hull, and the final gap -> fig07_breakdown.
(b) Time to a 1 % relative volume gap (target <= 0.5 s).
(c) Table I: 50 support SOCPs for the bounds formulation (eq. 18) and for
    ball polytopes with |G| = 4 ... 18 vertices (eq. 19); target <= 0.15 s
    for 18 vertices (paper 8.22 s; the authors' code 3.8 s).
(d) Prism intersection (section V-B) to within delta <= 1 % (eq. 31) of
    the converged region (recursive at a relative gap of 1e-3, eq. 31 by
    ``common.delta``): the
    coarsest prism tolerance that gets there, and its time (target
    <= 30 ms; the authors' code 0.27 s).
(e) Fig. 9: the near-sphere worst case (six contacts): precision
    V_out - V_in versus iterations, log-log with a fitted slope
    -> fig09_sphere. Eq. (32) predicts slope -2 / (N - 1) = -1 in 3D.

Run: ``.venv/bin/python benchmarks/bench_robust.py [--quick]``.
"""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import matplotlib.pyplot as plt
import numpy as np
from common import (
    delta,
    measure,
    print_rows,
    quick_flag,
    row,
    run_capped,
    save_figure,
    write_json,
)

from robust_region import accelerations as acc
from robust_region.examples import paper_stance, sphere_stance
from robust_region.projection3d import RecursiveProjection3D
from robust_region.region import robust_polyhedron
from robust_region.socp import build_support_problem
from robust_region.solver import SupportOracle

GM = 0.55  # lozenge amplitude [m/s^2]
ITERATIONS = 50  # Fig. 7
TARGET_50 = 60e-3  # [s]
PAPER_50 = 1.29  # [s]
PAPER_GAP_50 = 0.043  # [m^3]
AUTHORS_50 = "1.4-1.7"  # [s], absolute gap 0.032-0.048 m^3
TARGET_1PCT = 0.5  # [s]
PAPER_ABS_GAP = 0.043  # the paper's precision of Fig. 7 [m^3]
TABLE_RADIUS = 0.55  # radius of the ball polytopes of Table I [m/s^2]
BOUNDS_RADIUS = 0.1  # radius of the bounds formulation [m/s^2]; eq. (8)
# is so conservative that P is empty for r >~ 0.4 on this stance
TABLE_SOCPS = 50
TABLE_SIZES = (4, 6, 8, 10, 14, 18)
PAPER_TABLE = {
    "bounds": 0.372,
    4: 0.628,
    6: 1.23,
    8: 1.70,
    10: 2.58,
    14: 5.01,
    18: 8.22,
}  # [s]
TARGET_TABLE_18 = 0.15  # [s]
AUTHORS_TABLE_18 = 3.8  # [s]
PRISM_DELTA = 0.01  # eq. (31) [-]
PRISM_TOLS = (0.1, 0.05, 0.03, 0.02, 0.015, 0.01, 0.007, 0.005, 0.003)
TARGET_PRISM = 30e-3  # [s]
AUTHORS_PRISM = 0.27  # [s]
PAPER_PRISM = 0.83  # [s]
REFERENCE_BUDGET = 120.0  # wall-time cap of the converged reference [s]
SPHERE_BUDGET = 90.0  # wall-time cap of the Fig. 9 run [s]


def breakdown(region: Any) -> dict[str, float]:
    """Fig. 7 slices [s] of a recursive run (they sum to its time)."""
    timings = region.timings
    init = float(timings.get("init", 0.0))
    # clarabel time outside of the initialization queries
    socp = max(float(timings["socp"]) - init, 0.0)
    parts = {
        "init": init,
        "socp": min(socp, float(timings.get("support", socp))),
        "volume": float(timings.get("volume", 0.0)),
        "invalidate": float(timings.get("invalidate", 0.0)),
        "hull": float(timings.get("hull", 0.0)),
    }
    parts["other"] = max(region.time_s - sum(parts.values()), 0.0)
    return parts


def plot_breakdown(parts: dict[str, float], total: float, gap: float) -> None:
    figure, ax = plt.subplots(figsize=(5.0, 3.6))
    labels = [k for k, v in parts.items() if v > 0]
    values = [parts[k] for k in labels]
    ax.pie(
        values,
        labels=[f"{k}\n{parts[k] * 1e3:.1f} ms" for k in labels],
        startangle=90,
        wedgeprops={"linewidth": 1, "edgecolor": "white"},
    )
    ax.set_title(
        f"Fig. 7: {ITERATIONS} iterations, lozenge gm={GM}\n"
        f"total {total * 1e3:.1f} ms, final gap {gap:.4f} m^3",
        fontsize="medium",
    )
    save_figure(figure, "fig07_breakdown")


def part_a(stance: Any, G: Any, quick: bool) -> tuple[dict, list]:
    timing, region = measure(
        lambda: robust_polyhedron(stance, G, tol=0.0, max_iter=ITERATIONS),
        runs=2 if quick else 7,
    )
    gap = region.measure_outer - region.measure_inner
    parts = breakdown(region)
    plot_breakdown(parts, region.time_s, gap)
    data = {
        "time": timing.as_dict(),
        "iterations": region.iterations,
        "solver_calls": region.solver_calls,
        "volume_inner_m3": region.measure_inner,
        "volume_outer_m3": region.measure_outer,
        "gap_m3": gap,
        "relative_gap": region.relative_gap,
        "breakdown_s": parts,
    }
    rows = [
        row(
            f"(a) P, {ITERATIONS} iterations (median)",
            timing.median,
            "s",
            cpu=timing.cpu_median,
            target=TARGET_50,
            paper=PAPER_50,
            authors=AUTHORS_50,
            note=", ".join(f"{k} {v * 1e3:.0f} ms" for k, v in parts.items()),
        ),
        row(
            f"(a) absolute gap after {ITERATIONS} iterations",
            gap,
            "m^3",
            paper=PAPER_GAP_50,
            authors="0.032-0.048",
            note=f"relative {region.relative_gap:.2%}",
        ),
    ]
    return data, rows


def part_b(stance: Any, G: Any, quick: bool) -> tuple[dict, list]:
    """P to a 1 % relative gap, and to the paper's own precision.

    The paper's "0.043 m^3 (1.02 %)" is an absolute gap, 1.02 % of the
    4.19 m^3 CoM ball: about 10 % of P's volume, so it is compared with a
    run at ``abs_tol`` = 0.043 m^3, not with the 1 % relative gap.
    """
    timing, region = measure(
        lambda: robust_polyhedron(stance, G, tol=0.01, max_iter=2000),
        runs=1 if quick else 3,
        warmup=0,
    )
    paper_timing, paper_region = measure(
        lambda: robust_polyhedron(
            stance, G, tol=0.0, abs_tol=PAPER_ABS_GAP, max_iter=2000
        ),
        runs=1 if quick else 3,
        warmup=0,
    )
    ball = 4.0 / 3.0 * np.pi * stance.com_ball.radius**3
    data = {
        "time": timing.as_dict(),
        "iterations": region.iterations,
        "solver_calls": region.solver_calls,
        "relative_gap": region.relative_gap,
        "volume_inner_m3": region.measure_inner,
        "paper_precision": {
            "time": paper_timing.as_dict(),
            "abs_gap_m3": paper_region.measure_outer
            - paper_region.measure_inner,
            "iterations": paper_region.iterations,
            "gap_of_ball": PAPER_ABS_GAP / ball,
            "relative_gap": paper_region.relative_gap,
        },
    }
    rows = [
        row(
            "(b) P to a 1 % relative gap (median)",
            timing.median,
            "s",
            cpu=timing.cpu_median,
            target=TARGET_1PCT,
            note=f"{region.iterations} iterations; the paper reports no "
            "run to this precision",
        ),
        row(
            f"(b) P to the paper's gap, {PAPER_ABS_GAP} m^3 (median)",
            paper_timing.median,
            "s",
            cpu=paper_timing.cpu_median,
            paper="~1",
            note=f"{paper_region.iterations} iterations; "
            f"{PAPER_ABS_GAP} m^3 is {PAPER_ABS_GAP / ball:.2%} of the "
            f"{ball:.2f} m^3 CoM ball (the paper's '1.02 %') and "
            f"{paper_region.relative_gap:.1%} of P",
        ),
    ]
    return data, rows


def time_socps(problem: Any, count: int, rng: np.random.Generator) -> Any:
    """Wall time of ``count`` support SOCPs in random unit directions."""
    oracle = SupportOracle(problem)
    directions = rng.normal(size=(count, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    oracle.query(directions[0])  # warm-up: first factorization
    timing, _ = measure(
        lambda: [oracle.query(d) for d in directions], runs=3, warmup=0
    )
    return timing


def part_c(stance: Any, quick: bool) -> tuple[dict, list]:
    rng = np.random.default_rng(0)
    count = 10 if quick else TABLE_SOCPS
    table: dict[str, Any] = {}
    scale = TABLE_SOCPS / count
    problems = {
        "bounds": build_support_problem(stance, bounds_radius=BOUNDS_RADIUS)
    }
    for k in TABLE_SIZES:
        G = acc.ball(TABLE_RADIUS, k, stance.gravity)
        problems[str(k)] = build_support_problem(stance, G.accelerations)
    for key, problem in problems.items():
        timing = time_socps(problem, count, rng)
        table[key] = {
            "time_s": timing.median * scale,
            "cpu_s": timing.cpu_median * scale,
            "n_vars": problem.conic.n_vars,
        }
    rows = []
    for key, value in table.items():
        paper_key: Any = key if key == "bounds" else int(key)
        label = "bounds (eq. 18)" if key == "bounds" else f"|G| = {key}"
        rows.append(
            row(
                f"(c) Table I: {TABLE_SOCPS} SOCPs, {label}",
                value["time_s"],
                "s",
                cpu=value["cpu_s"],
                target=TARGET_TABLE_18 if key == "18" else None,
                paper=PAPER_TABLE[paper_key],
                authors=AUTHORS_TABLE_18 if key == "18" else None,
                note=f"{value['n_vars']} variables",
            )
        )
    data = {
        "radius": TABLE_RADIUS,
        "bounds_radius": BOUNDS_RADIUS,
        "count": TABLE_SOCPS,
        "table": table,
    }
    if quick:
        data["extrapolated_from"] = count
    return data, rows


def part_d(stance: Any, G: Any, quick: bool) -> tuple[dict, list]:
    ref_tol = 1e-2 if quick else 1e-3
    engine = RecursiveProjection3D(
        SupportOracle(build_support_problem(stance, G.accelerations))
    )
    ref_time = run_capped(
        engine, tol=ref_tol, max_iter=5000, max_seconds=REFERENCE_BUDGET
    )
    reference = SimpleNamespace(
        inner=engine.inner,
        measure_inner=engine.inner_volume,
        measure_outer=engine.outer_volume,
        relative_gap=engine.relative_gap,
        iterations=engine.iterations,
        time_s=ref_time,
    )
    sweep = []
    chosen = None
    for tol in PRISM_TOLS:
        region = robust_polyhedron(stance, G, method="prisms", tol=tol)
        error = delta(region.inner, reference.inner)
        sweep.append(
            {
                "tol": tol,
                "delta": error,
                "time_s": region.time_s,
                "solver_calls": region.solver_calls,
                "volume_inner_m3": region.measure_inner,
                "volume_outer_m3": region.measure_outer,
            }
        )
        if error <= PRISM_DELTA:
            chosen = tol
            break
    if chosen is None:
        chosen = PRISM_TOLS[-1]
    timing, region = measure(
        lambda: robust_polyhedron(stance, G, method="prisms", tol=chosen),
        runs=2 if quick else 5,
    )
    error = delta(region.inner, reference.inner)
    data = {
        "reference": {
            "tol": ref_tol,
            "reached_relative_gap": reference.relative_gap,
            "time_s": reference.time_s,
            "iterations": reference.iterations,
            "volume_inner_m3": reference.measure_inner,
            "volume_outer_m3": reference.measure_outer,
        },
        "sweep": sweep,
        "chosen_tol": chosen,
        "delta": error,
        "time": timing.as_dict(),
        "timings_s": dict(region.timings),
    }
    rows = [
        row(
            "(d) prisms to delta <= 1 % of converged P",
            timing.median,
            "s",
            cpu=timing.cpu_median,
            target=TARGET_PRISM,
            paper=PAPER_PRISM,
            authors=AUTHORS_PRISM,
            note=f"prism tol {chosen}, delta {error:.2%}, "
            f"{region.solver_calls} SOCPs; reference: recursive, gap "
            f"{reference.relative_gap:.1e} in {reference.time_s:.1f} s "
            f"({reference.iterations} iterations)",
        )
    ]
    return data, rows


def part_e(quick: bool) -> tuple[dict, list]:
    stance = sphere_stance()
    iterations = 200 if quick else 1000
    oracle = SupportOracle(build_support_problem(stance))
    engine = RecursiveProjection3D(oracle)
    elapsed = run_capped(
        engine, tol=0.0, max_iter=iterations, max_seconds=SPHERE_BUDGET
    )
    records = engine.history
    history = np.array(
        [(h.iterations, h.inner_volume, h.outer_volume) for h in records]
    )
    n, gap = history[:, 0], history[:, 2] - history[:, 1]
    fit = (n >= 10) & (gap > 0)
    slope, intercept = np.polyfit(np.log(n[fit]), np.log(gap[fit]), 1)
    figure, ax = plt.subplots(figsize=(5.0, 3.6))
    ax.loglog(n, gap, label="V_out - V_in")
    ax.loglog(
        n[fit],
        np.exp(intercept) * n[fit] ** slope,
        "--",
        label=f"fit: slope {slope:.2f}",
    )
    ax.set_xlabel("iterations")
    ax.set_ylabel("precision (m^3)")
    ax.set_title("Fig. 9: near-sphere worst case", fontsize="medium")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    save_figure(figure, "fig09_sphere")
    data = {
        "iterations": int(n[-1]),
        "requested_iterations": iterations,
        "time_s": elapsed,
        "final_gap_m3": float(gap[-1]),
        "volume_inner_m3": float(history[-1, 1]),
        "slope": float(slope),
        "intercept": float(intercept),
        "history": history.tolist(),
    }
    rows = [
        row(
            "(e) Fig. 9 log-log slope of the precision",
            float(slope),
            "-",
            paper="-1.1",
            note=f"eq. (32): -1; final gap {gap[-1]:.2e} m^3 after "
            f"{int(n[-1])} iterations",
            target=None,
        )
    ]
    return data, rows


def main(quick: bool = False) -> dict[str, Any]:
    stance = paper_stance()
    G = acc.lozenge(GM, stance.gravity)
    result: dict[str, Any] = {"script": "bench_robust", "quick": quick}
    rows: list = []
    for name, part in (
        ("a_fig07", lambda: part_a(stance, G, quick)),
        ("b_one_percent", lambda: part_b(stance, G, quick)),
        ("c_table1", lambda: part_c(stance, quick)),
        ("d_prisms", lambda: part_d(stance, G, quick)),
        ("e_fig09", lambda: part_e(quick)),
    ):
        data, part_rows = part()
        result[name] = data
        rows += part_rows
    result["rows"] = rows
    write_json("bench_robust", result)
    print_rows("robust polyhedron (paper's 3-contact case)", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
