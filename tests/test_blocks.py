"""Composable posture blocks: composition, immutability, parameters.

Results are checked with Pinocchio's numeric forward kinematics, not the
NLP's expressions.
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from posegen import ContactTarget, build_posture_problem, solve_posture
from posegen.blocks import ExpressionConstraint, ExpressionCost
from posegen.constraints import FramePosition, StaticEquilibrium
from posegen.costs import (
    ComCost,
    FrameOrientationCost,
    FramePositionCost,
    GazeCost,
    PostureCost,
)
from posegen.exceptions import InvalidInputError
from posegen.problem import StructureMismatchError
from robots import load_robot, surface_placement

HAND = "gripper_left_base_link"
HEAD = "head_2_link"


@pytest.fixture(scope="module")
def robot():
    return load_robot("talos")


def _feet(robot, dx: float = 0.0) -> list[ContactTarget]:
    return [
        ContactTarget(
            robot.surface(name),
            pin.SE3(np.eye(3), np.array([dx if y > 0 else 0.0, y, 0.0])),
            0.7,
        )
        for name, y in (("left_foot", 0.1), ("right_foot", -0.1))
    ]


@pytest.fixture(scope="module")
def base(robot):
    problem = build_posture_problem(robot, _feet(robot))
    return problem, solve_posture(problem)


def _frame(robot, q, frame: str) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, np.asarray(q))
    return data.oMf[robot.model.getFrameId(frame)]


def _gaze_angle(robot, q, target) -> float:
    placement = _frame(robot, q, HEAD)
    d = np.asarray(target) - placement.translation
    c = placement.rotation[:, 0] @ d / np.linalg.norm(d)
    return float(np.arccos(np.clip(c, -1, 1)))


def test_groups_are_the_blocks(base):
    problem, _ = base
    names = {b.name for b in problem.constraint_blocks}
    assert {g for g, _, _ in problem.groups} <= names
    assert [c.name for c in problem.cost_blocks] == ["posture", "forces"]
    # Composing the same blocks again gives the same NLP values.
    again = problem.with_blocks()
    x0 = problem.initial_guess()
    assert np.allclose(
        again.constraint_values(x0), problem.constraint_values(x0)
    )
    assert again.cost_value(x0) == pytest.approx(problem.cost_value(x0))


def test_gaze_cost_changes_the_posture(robot, base):
    problem, solution = base
    target = np.array([1.0, -1.0, 0.3])
    before = _gaze_angle(robot, solution.q, target)
    looking = problem.with_costs(GazeCost(HEAD, target, weight=10.0))
    assert looking is not problem
    assert looking._functions is not problem._functions
    after = solve_posture(looking)
    assert _gaze_angle(robot, after.q, target) < before - 0.3
    assert after.cost_terms["gaze"] >= 0.0
    # The original problem is unchanged and still gives its own answer.
    assert np.allclose(solve_posture(problem).q, solution.q, atol=1e-6)


def test_replace_never_reuses_a_stale_solver(base):
    problem, _ = base
    copy = replace(problem, cost=problem.cost * 2)
    assert copy._functions is not problem._functions
    assert copy.cost_value(problem.initial_guess()) == pytest.approx(
        2 * problem.cost_value(problem.initial_guess())
    )


def test_frame_target_constraint_holds(robot, base):
    problem, _ = base
    target = np.array([0.4, 0.3, 1.0])
    reach = problem.with_constraints(
        FramePosition(HAND, target, tolerance=0.005, name="reach")
    )
    solution = solve_posture(reach)
    hand = _frame(robot, solution.q, HAND).translation
    assert np.abs(hand - target).max() <= 0.005 + 1e-6
    assert ("reach", "gripper_left_base_link x") in [
        (g, lbl) for g, lbl in solution.active_constraints(1e-5)
    ] or np.abs(hand - target).max() < 0.005


def test_block_parameters_move_without_rebuild(robot, base):
    problem, _ = base
    pull = problem.with_costs(
        FramePositionCost(HAND, (0.4, 0.3, 1.0), weight=50.0, name="hand")
    )
    first = solve_posture(pull)
    moved = pull.with_parameters(values={"hand target": (0.4, 0.3, 1.2)})
    assert moved._functions is pull._functions
    second = solve_posture(moved, warm_start=first)
    assert second.setup_time_s == 0.0
    z1 = _frame(robot, first.q, HAND).translation[2]
    z2 = _frame(robot, second.q, HAND).translation[2]
    assert z2 > z1 + 0.05
    with pytest.raises(StructureMismatchError, match="nothing"):
        pull.with_parameters(values={"nothing": 1.0})


def test_with_parameters_matches_a_fresh_build(robot, base):
    problem, solution = base
    moved_feet = _feet(robot, dx=0.05)
    moved = problem.with_parameters(targets=moved_feet)
    assert moved._functions is problem._functions
    warm = solve_posture(moved, warm_start=solution)
    fresh = solve_posture(build_posture_problem(robot, moved_feet))
    assert np.allclose(warm.q, fresh.q, atol=1e-4)
    foot = surface_placement(robot, "left_foot", warm.q).translation
    assert np.allclose(foot, [0.05, 0.1, 0.0], atol=1e-6)
    with pytest.raises(StructureMismatchError, match="surfaces"):
        problem.with_parameters(targets=moved_feet[:1])


def test_per_joint_weights_and_user_expressions(robot, base):
    problem, _ = base
    height = 0.9

    def base_height(ctx) -> ca.SX:
        return ctx.q[2]

    low = problem.with_constraints(
        ExpressionConstraint(base_height, -np.inf, height, name="base height")
    )
    solution = solve_posture(low)
    assert solution.q[2] <= height + 1e-6
    # A heavy torso weight keeps the torso at its reference.
    stiff = low.with_blocks(
        costs=[
            PostureCost(joint_weights={"torso_2_joint": 1e4}),
            ExpressionCost(lambda ctx: 1e-3 * ca.sumsqr(ctx.forces[0])),
        ]
    )
    stiff_solution = solve_posture(stiff)
    model = robot.model
    index = model.joints[model.getJointId("torso_2_joint")].idx_q
    reference = low.reference[index]
    assert (
        abs(stiff_solution.q[index] - reference)
        < abs(solution.q[index] - reference) + 1e-9
    )
    assert abs(stiff_solution.q[index] - reference) < 1e-2


def test_com_and_orientation_costs(robot, base):
    problem, solution = base
    target = solution.com + np.array([0.03, 0.0, 0.0])
    shifted = solve_posture(
        problem.with_costs(
            ComCost(target, weight=1e3, axes=(True, False, False))
        )
    )
    data = robot.model.createData()
    com = pin.centerOfMass(robot.model, data, shifted.q)
    assert com[0] > solution.com[0] + 0.01
    head = _frame(robot, solution.q, HEAD)
    turned = pin.SE3(pin.rpy.rpyToMatrix(0, 0, 0.4), np.zeros(3)).rotation
    yawed = solve_posture(
        problem.with_costs(
            FrameOrientationCost(HEAD, turned @ head.rotation, weight=10.0)
        )
    )
    yaw = pin.rpy.matrixToRpy(_frame(robot, yawed.q, HEAD).rotation)[2]
    assert yaw > pin.rpy.matrixToRpy(head.rotation)[2] + 0.1


def test_bad_blocks_are_named_errors(base):
    problem, _ = base
    with pytest.raises(InvalidInputError, match="block"):
        problem.with_constraints("equilibrium")  # type: ignore[arg-type]
    with pytest.raises(InvalidInputError, match="target"):
        FramePosition(HAND, (0.0, np.nan, 1.0))
    with pytest.raises(InvalidInputError, match="rotation"):
        FrameOrientationCost(HEAD, np.ones((3, 3)))
    with pytest.raises(InvalidInputError, match="block"):
        problem.without("no such block")
    without = problem.without("equilibrium")
    assert all(
        not isinstance(b, StaticEquilibrium) for b in without.constraint_blocks
    )
