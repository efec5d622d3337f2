"""Posture framework timings: cold ``posegen solve`` and warm re-solves.

Two targets of the posture-framework issue, each against a baseline run
in the same script:

* **cold**: ``posegen solve talos_feet_hand --robust``
  (self-collision, robust, end to end in a new process) within 2x of a
  new process that merely imports Pinocchio and loads talos with its
  collision meshes (``pin.buildModelFromUrdf`` and ``buildGeomFromUrdf``
  with ``COLLISION``; the URDF path is found by this script, so the
  baseline imports nothing but Pinocchio). A second baseline, the *import
  floor*, also imports the libraries the solve needs (NumPy, SciPy's
  sparse, spatial and linalg modules, CasADi, coal, Clarabel), which any
  Python posture tool built on them pays in every process. All run
  alternately as subprocesses; medians of the wall times. Our packages
  are byte-compiled first, as ``pip install`` does for a wheel (a checkout
  run with ``PYTHONDONTWRITEBYTECODE=1`` would otherwise recompile them in
  every process, about 0.4 s).
* **warm**: in one process, after a first posture, a second posture for
  a new contact placement (the right hand moved by up to 5 cm) in at
  most 0.25 s: ``problem.with_parameters(targets=...)`` (new region,
  environment and reference, same compiled solver) and
  ``solve_posture(moved, warm_start=previous)`` (primal and dual start).
  The baseline is a cold build and solve of the same posture.

Run: ``.venv/bin/python benchmarks/bench_framework.py [--quick]``.
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin
from common import print_rows, quick_flag, row, write_json

from posegen.scenario import load_scenario
from posegen.solve import solve_posture

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "posegen" / "scenarios" / "talos_feet_hand.json"
COLD_RATIO_TARGET = 2.0  # [-]
WARM_TARGET = 0.25  # [s]

#: Import Pinocchio, load talos with its collision meshes [s]; argv[1]
#: is example-robot-data's share directory.
BASELINE = """
import sys
import pinocchio as pin
share = sys.argv[1]
robots = share + "/example-robot-data/robots/"
urdf = robots + "talos_data/robots/talos_reduced.urdf"
model = pin.buildModelFromUrdf(urdf, pin.JointModelFreeFlyer())
pin.buildGeomFromUrdf(
    model, urdf, pin.GeometryType.COLLISION, package_dirs=[share]
)
"""

#: The same, after importing every library the solve uses [s].
BASELINE_IMPORTS = (
    "import numpy, scipy.sparse, scipy.spatial, scipy.linalg, casadi, "
    "coal, clarabel\n" + BASELINE
)


def _wall(command: list[str]) -> float:
    """Wall time of a subprocess [s] (raises if it fails)."""
    start = time.perf_counter()
    subprocess.run(command, check=True, capture_output=True, cwd=ROOT)
    return time.perf_counter() - start


def cold(runs: int) -> dict[str, Any]:
    """Alternate the CLI solve and the baselines; medians [s]."""
    from robots.loader import example_robot_data_share

    python = sys.executable
    share = str(example_robot_data_share())
    subprocess.run(
        [python, "-m", "compileall", "-q", "robust_region", "posegen"]
        + ["robots"],
        check=True,
        capture_output=True,
        cwd=ROOT,
    )
    solve, load, floor = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        out = str(Path(tmp) / "posture.json")
        command = [python, "-m", "posegen.cli", "solve", str(SCENARIO)]
        command += ["--robust", "--out", out]
        _wall(command)  # fills the on-disk fit caches
        for _ in range(runs):
            load.append(_wall([python, "-c", BASELINE, share]))
            floor.append(_wall([python, "-c", BASELINE_IMPORTS, share]))
            solve.append(_wall(command))
    solve_s = statistics.median(solve)
    return {
        "solve_s": solve_s,
        "load_s": statistics.median(load),
        "ratio": solve_s / statistics.median(load),
        "floor_s": statistics.median(floor),
        "ratio_floor": solve_s / statistics.median(floor),
        "runs": runs,
    }


def warm(count: int, seed: int = 0) -> dict[str, Any]:
    """Re-solves for moved hand placements, and cold solves of the same."""
    scenario = load_scenario(SCENARIO)
    problem = scenario.build(robust=True)
    previous = solve_posture(problem)
    rng = np.random.default_rng(seed)
    warm_times, warm_iterations, cold_times, cold_iterations = [], [], [], []
    setup = 0.0
    for _ in range(count):
        targets = list(problem.targets)
        hand = targets[-1]
        moved = pin.SE3(hand.placement)
        moved.translation = moved.translation + rng.uniform(-0.05, 0.05, 3)
        targets[-1] = replace(hand, placement=moved)
        start = time.perf_counter()
        again = problem.with_parameters(targets=targets)
        solution = solve_posture(again, warm_start=previous)
        warm_times.append(time.perf_counter() - start)
        warm_iterations.append(solution.iterations)
        setup += solution.setup_time_s
        previous = solution
        start = time.perf_counter()
        # A new problem (its own solver) for the same contacts.
        fresh = scenario.build(robust=True).with_parameters(targets=targets)
        cold_solution = solve_posture(fresh)
        cold_times.append(time.perf_counter() - start)
        cold_iterations.append(cold_solution.iterations)
    return {
        "warm_median_s": statistics.median(warm_times),
        "warm_iterations": statistics.median(warm_iterations),
        "warm_setup_s": setup,
        "cold_median_s": statistics.median(cold_times),
        "cold_iterations": statistics.median(cold_iterations),
        "count": count,
    }


def sequence() -> dict[str, Any]:
    """The step-climbing example: chained (warm) versus each step cold."""
    import importlib.util

    from posegen.problem import build_posture_problem
    from posegen.sequence import solve_sequence
    from robots import load_robot
    from robust_region.accelerations import lozenge

    spec = importlib.util.spec_from_file_location(
        "talos_step_sequence", ROOT / "examples" / "talos_step_sequence.py"
    )
    assert spec is not None and spec.loader is not None
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    robot = load_robot("talos")
    steps, environment = example.climbing_steps(robot)
    G = lozenge(example.G_RADIUS)
    start = time.perf_counter()
    results = solve_sequence(
        robot, steps, accelerations=G, environment=environment, collisions=True
    )
    chained = time.perf_counter() - start
    cold_times = []
    for step in steps:
        start = time.perf_counter()
        problem = build_posture_problem(
            robot,
            step.targets,
            accelerations=G,
            environment=environment,
            collisions=True,
        )
        solve_posture(problem)
        cold_times.append(time.perf_counter() - start)
    return {
        "chained_s": chained,
        "cold_s": sum(cold_times),
        "steps": [
            {
                "name": r.step.name,
                "margin": r.margin,
                "iterations": r.solution.iterations,
                "wall_s": r.wall_time_s,
                "reused": r.reused,
                "cold_s": t,
            }
            for r, t in zip(results, cold_times)
        ],
    }


def main(quick: bool = False) -> dict[str, Any]:
    """Run the measurements and write ``bench_framework.json``."""
    cold_result = cold(2 if quick else 5)
    warm_result = warm(3 if quick else 10)
    sequence_result = sequence()
    rows = [
        row(
            "cold posegen solve / import Pinocchio + load talos",
            cold_result["ratio"],
            "-",
            target=COLD_RATIO_TARGET,
            note=(
                f"solve {cold_result['solve_s']:.2f} s, load "
                f"{cold_result['load_s']:.2f} s (medians)"
            ),
        ),
        row(
            "cold posegen solve / import floor + load talos",
            cold_result["ratio_floor"],
            "-",
            note=(
                "baseline also imports NumPy, SciPy, CasADi, coal, "
                f"Clarabel: {cold_result['floor_s']:.2f} s"
            ),
        ),
        row(
            "warm re-solve, hand moved <= 5 cm",
            warm_result["warm_median_s"],
            "s",
            target=WARM_TARGET,
            note=(
                f"{warm_result['warm_iterations']:.0f} it; cold build+solve "
                f"{warm_result['cold_median_s']:.2f} s, "
                f"{warm_result['cold_iterations']:.0f} it"
            ),
        ),
        row(
            "step-climbing sequence, 5 robust stances",
            sequence_result["chained_s"],
            "s",
            note=(
                f"each stance cold: {sequence_result['cold_s']:.2f} s; "
                "margins "
                + ", ".join(
                    f"{s['margin']:.2f}" for s in sequence_result["steps"]
                )
                + " m/s^2 (G 0.5)"
            ),
        ),
    ]
    result = {
        "script": "bench_framework",
        "quick": quick,
        "cold": cold_result,
        "warm": warm_result,
        "sequence": sequence_result,
        "rows": rows,
    }
    write_json("bench_framework", result)
    print_rows("Posture framework", rows)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__ or ""))
