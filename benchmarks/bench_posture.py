"""Posture solve times on talos, feet + right hand, robust (lozenge 1.5).

Run: ``.venv/bin/python benchmarks/bench_posture.py [repeats]``. Prints the
median IPOPT wall time per posture (solver creation and region
computation excluded, reported separately as build time).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

from posegen.scenario import load_scenario
from posegen.solve import solve_posture

SCENARIO = (
    Path(__file__).resolve().parents[1]
    / "posegen"
    / "scenarios"
    / ("talos_feet_hand.json")
)


def bench(label: str, repeats: int, **options: object) -> None:
    """Build once, solve ``repeats`` times, print the median."""
    scenario = load_scenario(SCENARIO)
    start = time.perf_counter()
    problem = scenario.build(robust=True, **options)
    build = time.perf_counter() - start
    solve_posture(problem)  # creates the solver, grows the active set
    times, iterations = [], 0
    for _ in range(repeats):
        solution = solve_posture(problem)
        times.append(solution.time_s)
        iterations = solution.iterations
    print(
        f"{label:38s} median {statistics.median(times) * 1e3:7.1f} ms  "
        f"({iterations} it, build {build:.2f} s)"
    )


def main() -> None:
    """Run the benchmark cases."""
    repeats = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    bench("region, self-collision", repeats, collisions=True)
    bench(
        "region, self-collision, capsules",
        repeats,
        collisions=True,
        collision_geometry="capsules",
    )
    bench("region, no collision", repeats, collisions=False)
    bench(
        "direct, self-collision",
        repeats,
        collisions=True,
        formulation="direct",
    )
    bench(
        "direct, no collision",
        repeats,
        collisions=False,
        formulation="direct",
    )


if __name__ == "__main__":
    main()
