"""Geometry versus SOCP time of Algorithm 1 at high precision (issue 13).

For three stances, with G = ``acc.lozenge(0.55)`` (the paper's Fig. 7
set), Algorithm 1 runs to a relative volume gap of 1 % and of 0.1 %:

* ``paper``: the paper's 3-contact case (``examples.paper_stance``);
* ``grasp``: a bilateral grasp bounded by its CoM ball and a force limit
  (``examples.grasp_stance``), whose region is partly curved;
* ``stairs``: one foot on a step (``examples.stairs_stance``).

Each run records, in the same run, the wall time of the whole refinement,
the wall time inside clarabel (``SupportOracle.time``, the region's
``timings["socp"]``), and the process CPU time of both (the oracle call
timed with ``time.process_time``; on a shared machine the CPU times are
the steadier estimate). The ratio total / SOCP is reported per run and
its median over the runs; the target is a ratio of at most 2 at 0.1 %
(the geometry costs no more than the SOCPs). One call of the public
``robust_polyhedron`` per case checks that ``region.timings`` gives the
same picture.

**Curved boundaries** (issue 13 item 2), in the same run: "before" is
Algorithm 1 on the region itself (the engine above, as
``robust_polyhedron`` ran it before the CoM ball was cut exactly), "after"
is ``robust_polyhedron`` (Algorithm 1 on the relaxation with twice the
ball's radius, gaps of the intersections with the ball, then the ball
polytopes; :mod:`robust_region.curved`). For each case and gap: the
iterations, SOCPs and wall time of both (medians), and the same at 1 %
on two classes of random stances with the default budget
(``DEFAULT_MAX_ITER_3D``): ``examples.random_stance`` (the class the tests
use) and random bilateral grasps bounded by their CoM ball.

The script uses the public API only, so that the same file measures the
code before and after a change (``PYTHONPATH=<old checkout> python
benchmarks/bench_geometry.py``).

Run: ``.venv/bin/python benchmarks/bench_geometry.py [--quick]``.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from common import print_rows, quick_flag, row, write_json

from robust_region import accelerations as acc
from robust_region import examples
from robust_region.exceptions import NoEquilibriumError
from robust_region.projection3d import RecursiveProjection3D
from robust_region.region import DEFAULT_MAX_ITER_3D, robust_polyhedron
from robust_region.socp import build_support_problem
from robust_region.solver import SupportOracle, fast_solver_options
from robust_region.stance import Stance

GM = 0.55  # lozenge amplitude [m/s^2]
TARGET_RATIO = 2.0  # total / SOCP time at 0.1 % [-]
#: Relative volume gaps [-] and their labels in the JSON.
GAPS = {"gap_1pct": 1e-2, "gap_01pct": 1e-3}
CASES: dict[str, Callable[[], Any]] = {
    "paper": examples.paper_stance,
    "grasp": examples.grasp_stance,
    "stairs": examples.stairs_stance,
}
MAX_ITER = 30000  # iterations; the grasp needs ~10^4 at 0.1 %
TIME_LIMIT = 240.0  # [s] per run (the code before issue 13 needs it)
QUICK_MAX_ITER = 150  # iterations per run in the quick mode
#: Random stances per class (full, quick) and the lozenge of G [m/s^2].
RANDOM_STANCES = (20, 3)
RANDOM_GM = 0.5


def one_run(
    stance: Any, tol: float, max_iter: int, time_limit: float
) -> dict[str, Any]:
    """Algorithm 1 on the stance's support SOCP, times split in one run.

    Args:
        stance: The stance.
        tol: Relative volume gap [-].
        max_iter: Iteration budget.
        time_limit: Wall-time budget [s].

    Returns:
        Times [s] (wall and CPU, total and SOCP), ratios [-], iterations,
        the gap reached and the engine's own split.
    """
    G = acc.lozenge(GM)
    problem = build_support_problem(stance, G.accelerations)
    oracle = SupportOracle(problem, **fast_solver_options({}))
    cpu_socp = [0.0]

    def support(direction: np.ndarray) -> np.ndarray:
        start = time.process_time()
        point = oracle(direction)
        cpu_socp[0] += time.process_time() - start
        return point

    wall0, cpu0 = time.perf_counter(), time.process_time()
    engine = RecursiveProjection3D(support)
    reason = engine.run(tol=tol, max_iter=max_iter, time_limit=time_limit)
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    fallbacks = getattr(engine, "fallbacks", {})
    return {
        "iterations": engine.iterations,
        "stop_reason": reason,
        "relative_gap": engine.relative_gap,
        "wall_s": wall,
        "socp_wall_s": oracle.time,
        "cpu_s": cpu,
        "socp_cpu_s": cpu_socp[0],
        "ratio_wall": wall / oracle.time,
        "ratio_cpu": cpu / cpu_socp[0],
        "geometry_per_iteration_ms": 1e3
        * (wall - oracle.time)
        / max(engine.iterations, 1),
        "split_s": dict(engine.timings),
        "fallbacks": dict(fallbacks),
    }


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians over runs of every timing and ratio, plus the last run."""
    keys = (
        "wall_s",
        "socp_wall_s",
        "cpu_s",
        "socp_cpu_s",
        "ratio_wall",
        "ratio_cpu",
        "geometry_per_iteration_ms",
    )
    medians = {key: statistics.median(r[key] for r in runs) for key in keys}
    last = runs[-1]
    return {
        **medians,
        "ratio": medians["ratio_wall"],
        "runs": len(runs),
        "iterations": last["iterations"],
        "stop_reason": last["stop_reason"],
        "relative_gap": last["relative_gap"],
        "split_s": last["split_s"],
        "fallbacks": last["fallbacks"],
        "per_run": runs,
    }


def region_check(
    stance: Any, tol: float, max_iter: int, time_limit: float
) -> dict[str, Any]:
    """The public entry point's own split (``region.timings``)."""
    region = robust_polyhedron(
        stance,
        acc.lozenge(GM),
        tol=tol,
        max_iter=max_iter,
        time_limit=time_limit,
    )
    socp = float(region.timings["socp"])
    return {
        "time_s": region.time_s,
        "socp_s": socp,
        "geometry_s": float(region.timings["geometry"]),
        "ratio": region.time_s / socp,
        "iterations": region.iterations,
        "stop_reason": region.stop_reason,
    }


def curved_run(
    stance: Any, tol: float, max_iter: int, time_limit: float
) -> dict[str, Any]:
    """``robust_polyhedron`` (the CoM ball cut exactly), one run.

    Returns:
        Iterations, SOCPs, wall times [s] (total, SOCP, ball polytopes),
        the gap reached and the size of the returned pair.
    """
    region = robust_polyhedron(
        stance,
        acc.lozenge(GM),
        tol=tol,
        max_iter=max_iter,
        time_limit=time_limit,
    )
    return {
        "iterations": region.iterations,
        "solver_calls": region.solver_calls,
        "wall_s": region.time_s,
        "socp_wall_s": float(region.timings["socp"]),
        "ball_wall_s": float(region.timings.get("ball", 0.0)),
        "relative_gap": region.relative_gap,
        "stop_reason": region.stop_reason,
        "inner_vertices": int(region.inner.vertices.shape[0]),
        "outer_facets": int(region.outer.b.shape[0]),
    }


def curved_summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians of the times over runs, counts of the last run."""
    keys = ("wall_s", "socp_wall_s", "ball_wall_s")
    out = {key: statistics.median(r[key] for r in runs) for key in keys}
    out.update({k: v for k, v in runs[-1].items() if k not in keys})
    out["runs"] = len(runs)
    return out


def random_class(
    make: Callable[[np.random.Generator], Stance], count: int, seed: int
) -> dict[str, Any]:
    """Before and after at 1 % with the default budget, on random stances.

    Stances without a robust region (``NoEquilibriumError``) are drawn
    again.

    Returns:
        Per stance and in summary (medians, worst, share converged):
        iterations, SOCPs and wall times [s] before and after.
    """
    rng = np.random.default_rng(seed)
    before: list[dict[str, Any]] = []
    after: list[dict[str, Any]] = []
    while len(after) < count:
        stance = make(rng)
        G = acc.lozenge(RANDOM_GM, stance.gravity)
        start = time.perf_counter()
        try:
            region = robust_polyhedron(stance, G, tol=1e-2)
        except NoEquilibriumError:
            continue
        after.append(
            {
                "iterations": region.iterations,
                "solver_calls": region.solver_calls,
                "wall_s": time.perf_counter() - start,
                "converged": region.converged,
            }
        )
        problem = build_support_problem(stance, G.accelerations)
        oracle = SupportOracle(problem, **fast_solver_options({}))
        start = time.perf_counter()
        engine = RecursiveProjection3D(oracle)
        reason = engine.run(tol=1e-2, max_iter=DEFAULT_MAX_ITER_3D)
        before.append(
            {
                "iterations": engine.iterations,
                "solver_calls": oracle.calls,
                "wall_s": time.perf_counter() - start,
                "converged": reason == "tol",
            }
        )

    def stats(rows: list[dict[str, Any]]) -> dict[str, Any]:
        out: dict[str, Any] = {"count": len(rows)}
        for key in ("iterations", "solver_calls", "wall_s"):
            values = [r[key] for r in rows]
            out[f"{key}_median"] = statistics.median(values)
            out[f"{key}_max"] = max(values)
        out["converged_share"] = sum(r["converged"] for r in rows) / len(rows)
        return out

    return {
        "before": stats(before),
        "after": stats(after),
        "per_stance": {"before": before, "after": after},
    }


def main(quick: bool = False) -> dict[str, Any]:
    runs = 1 if quick else 3
    max_iter = QUICK_MAX_ITER if quick else MAX_ITER
    result: dict[str, Any] = {
        "script": "bench_geometry",
        "quick": quick,
        "accelerations": f"lozenge({GM})",
        "max_iter": max_iter,
        "time_limit_s": TIME_LIMIT,
    }
    rows = []
    for name, make in CASES.items():
        stance = make()
        entry: dict[str, Any] = {}
        for label, tol in GAPS.items():
            one_run(stance, tol, min(max_iter, 20), TIME_LIMIT)  # warm-up
            measured = [
                one_run(stance, tol, max_iter, TIME_LIMIT) for _ in range(runs)
            ]
            entry[label] = summary(measured)
            entry[label]["region"] = region_check(
                stance, tol, max_iter, TIME_LIMIT
            )
            entry[label]["curved"] = curved_summary(
                [
                    curved_run(stance, tol, max_iter, TIME_LIMIT)
                    for _ in range(runs)
                ]
            )
            stats = entry[label]
            after = stats["curved"]
            rows.append(
                row(
                    f"{name}: wall time to {100 * tol:g} % gap, after "
                    "(CoM ball cut exactly)",
                    after["wall_s"],
                    "s",
                    note=f"after: {after['iterations']} iterations, "
                    f"{after['solver_calls']} SOCPs "
                    f"({after['stop_reason']}, gap "
                    f"{100 * after['relative_gap']:.3g} %), ball polytopes "
                    f"{after['ball_wall_s']:.3g} s; before: "
                    f"{stats['iterations']} iterations "
                    f"({stats['stop_reason']}), {stats['wall_s']:.3g} s; "
                    f"median of {runs}",
                )
            )
            rows.append(
                row(
                    f"{name}: total / SOCP time to {100 * tol:g} % gap",
                    stats["ratio_wall"],
                    "x",
                    cpu=stats["ratio_cpu"],
                    target=TARGET_RATIO if tol < 5e-3 else None,
                    note=f"{stats['iterations']} iterations "
                    f"({stats['stop_reason']}), total "
                    f"{stats['wall_s']:.3g} s wall / {stats['cpu_s']:.3g} s "
                    f"CPU, SOCP {stats['socp_wall_s']:.3g} s / "
                    f"{stats['socp_cpu_s']:.3g} s, median of {runs}",
                )
            )
        result[name] = entry
    count = RANDOM_STANCES[1] if quick else RANDOM_STANCES[0]
    classes = {
        "random_stance": random_class(examples.random_stance, count, 13),
        "bilateral": random_class(examples.random_grasp_stance, count, 14),
    }
    result["random_classes"] = classes
    for name, data in classes.items():
        b, a = data["before"], data["after"]
        rows.append(
            row(
                f"{name} x {a['count']}: iterations to 1 % gap, worst (after)",
                a["iterations_max"],
                "it",
                target=float(DEFAULT_MAX_ITER_3D),
                note=f"median {a['iterations_median']:g}, "
                f"{100 * a['converged_share']:.0f} % converged, time "
                f"median {a['wall_s_median']:.3g} s / worst "
                f"{a['wall_s_max']:.3g} s; before: median "
                f"{b['iterations_median']:g} / worst "
                f"{b['iterations_max']} iterations, "
                f"{100 * b['converged_share']:.0f} % converged, time "
                f"median {b['wall_s_median']:.3g} s / worst "
                f"{b['wall_s_max']:.3g} s",
            )
        )
    result["rows"] = rows
    write_json("bench_geometry", result)
    print_rows("Geometry versus SOCP time (Algorithm 1)", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__.splitlines()[0]))
