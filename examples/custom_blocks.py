"""Compose your own posture problem: a reach target and a gaze cost.

Talos stands on both feet; its left hand reaches a point in front of it
(no contact, no force: a frame target) and its head looks at a point on
the floor (a gaze cost). The standard problem's blocks are kept; two
blocks are added; the target is then moved without rebuilding the NLP
(it is an NLP parameter).

Run: ``.venv/bin/python examples/custom_blocks.py``.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from posegen import ContactTarget, build_posture_problem, solve_posture
from posegen.constraints import FramePosition
from posegen.costs import GazeCost
from robots import load_robot

HAND = "gripper_left_base_link"
HEAD = "head_2_link"


def gaze_error(robot: object, q: np.ndarray, target: np.ndarray) -> float:
    """Angle [rad] between the head's x axis and the line to ``target``."""
    model = robot.model  # type: ignore[attr-defined]
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    placement = data.oMf[model.getFrameId(HEAD)]
    direction = target - placement.translation
    cosine = placement.rotation[:, 0] @ direction / np.linalg.norm(direction)
    return float(np.arccos(np.clip(cosine, -1.0, 1.0)))


def main() -> None:
    """Solve, print the reach and gaze errors, move the target, re-solve."""
    robot = load_robot("talos")
    feet = [
        ContactTarget(
            robot.surface(name),
            pin.SE3(np.eye(3), np.array([0.0, y, 0.0])),
            0.7,
        )
        for name, y in (("left_foot", 0.1), ("right_foot", -0.1))
    ]
    reach = np.array([0.45, 0.25, 1.0])
    look = np.array([1.5, 0.0, 0.0])
    problem = build_posture_problem(
        robot,
        feet,
        collisions=True,
        constraints=[FramePosition(HAND, reach, tolerance=0.01, name="reach")],
        costs=[GazeCost(HEAD, look, weight=5.0)],
    )
    solution = solve_posture(problem)
    model, data = robot.model, robot.model.createData()
    pin.framesForwardKinematics(model, data, solution.q)
    hand = data.oMf[model.getFrameId(HAND)].translation
    print(
        f"reach error {np.abs(hand - reach).max() * 1e3:.1f} mm "
        f"(tolerance 10 mm), gaze error "
        f"{np.degrees(gaze_error(robot, solution.q, look)):.1f} deg, "
        f"{solution.iterations} it"
    )
    print(
        "cost terms:", {k: round(v, 4) for k, v in solution.cost_terms.items()}
    )
    moved = problem.with_parameters(
        values={"reach target": reach + (0, 0.1, 0)}
    )
    again = solve_posture(moved, warm_start=solution)
    print(
        f"moved target: {again.iterations} it, {again.time_s * 1e3:.0f} ms "
        f"IPOPT, solver created in this call: {again.setup_time_s:.2f} s"
    )


if __name__ == "__main__":
    main()
