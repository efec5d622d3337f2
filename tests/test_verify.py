"""Independent verification of postures (posegen.verify)."""

from __future__ import annotations

import dataclasses
import json
import types

import coal
import numpy as np
import pinocchio as pin
import pytest

from posegen.environment import Box, Environment, HalfSpace
from posegen.exceptions import InvalidInputError
from posegen.meshes import coal_distance, half_space_distance
from posegen.problem import ContactTarget, build_posture_problem
from posegen.solve import solve_posture
from posegen.verify import (
    CHECK_NAMES,
    target_kind,
    verify_posture,
)
from robots import check_collisions, load_robot, surface_placement
from robust_region.accelerations import lozenge

FLOOR = Environment((HalfSpace("floor", (0, 0, 0), (0, 0, 1)),))


@pytest.fixture(scope="module")
def robot():
    return load_robot("talos")


@pytest.fixture(scope="module")
def targets(robot):
    q = robot.reference_posture()
    return tuple(
        ContactTarget(
            robot.surface(name), surface_placement(robot, name, q), 0.7
        )
        for name in ("left_foot", "right_foot")
    )


@pytest.fixture(scope="module")
def solution(robot, targets):
    problem = build_posture_problem(robot, targets, ground=False)
    return solve_posture(problem)


@pytest.fixture(scope="module")
def direct(robot, targets):
    problem = build_posture_problem(
        robot,
        targets,
        ground=False,
        accelerations=lozenge(1.0),
        formulation="direct",
    )
    return solve_posture(problem)


def _q_index(robot, joint):
    return robot.model.joints[robot.model.getJointId(joint)].idx_q


def _with_q(solution, q):
    q = np.array(q)
    q.setflags(write=False)
    return dataclasses.replace(solution, q=q)


def test_solution_passes(solution):
    verification = verify_posture(solution, environment=FLOOR)
    assert verification.ok, verification.summary()
    assert verification.failed == []
    assert "robust equilibrium" not in verification.names
    assert "force sets" not in verification.names
    assert set(verification.names) <= set(CHECK_NAMES)
    assert len(verification.summary().splitlines()) == len(verification.checks)
    data = json.loads(json.dumps(verification.to_dict()))
    assert data["ok"] and data["failed"] == []
    assert verification["equilibrium"].value <= 1e-9
    assert verification["environment penetration"].where[1] == "floor"


def test_robust_postures_pass(robot, targets, direct):
    region = solve_posture(
        build_posture_problem(
            robot, targets, ground=False, accelerations=lozenge(1.0)
        )
    )
    for solution in (region, direct):
        verification = verify_posture(solution, environment=FLOOR)
        assert verification.ok, verification.summary()
        assert verification["robust equilibrium"].value >= 0
    assert "force sets" in verify_posture(direct).names


def test_getitem_lists_checks(solution):
    with pytest.raises(KeyError, match="present checks are 'configuration'"):
        verify_posture(solution)["robust equilibrium"]


def test_sunk_feet_fail_contact_and_floor(solution):
    q = np.array(solution.q)
    q[2] -= 0.02
    verification = verify_posture(_with_q(solution, q), environment=FLOOR)
    position = verification["contact position"]
    assert not position.ok
    assert position.where[0] in ("left_foot", "right_foot")
    assert position.value == pytest.approx(0.02, abs=1e-9)
    floor = verification["environment penetration"]
    assert not floor.ok
    assert floor.where[0] in ("leg_left_6_link_0", "leg_right_6_link_0")
    assert floor.where[1] == "floor"
    assert floor.value == pytest.approx(0.02, abs=1e-6)
    # Rigid motion: the posture is still balanced and within limits.
    assert verification["equilibrium"].ok
    assert verification["joint limits"].ok


def _with_data(problem, **changes):
    """The problem with changed data (the NLP is not rebuilt)."""
    return dataclasses.replace(
        problem, data=dataclasses.replace(problem.data, **changes)
    )


def test_floor_from_problem_environment(solution):
    problem = _with_data(solution.problem, environment=FLOOR)
    q = np.array(solution.q)
    q[2] -= 0.02
    sunk = dataclasses.replace(_with_q(solution, q), problem=problem)
    assert not verify_posture(sunk)["environment penetration"].ok


def test_scaled_forces_break_equilibrium(solution):
    forces = 1.1 * np.asarray(solution.forces)
    verification = verify_posture(dataclasses.replace(solution, forces=forces))
    assert [c.name for c in verification.failed] == ["equilibrium"]
    check = verification["equilibrium"]
    assert check.where == ("root_joint", "force z")
    assert check.value == pytest.approx(0.1, rel=1e-6)


def test_scaled_forces_exceed_torque(solution):
    forces = 30.0 * np.asarray(solution.forces)
    check = verify_posture(dataclasses.replace(solution, forces=forces))[
        "torque"
    ]
    assert not check.ok
    assert check.value > 0
    assert check.where[0].startswith("leg_")
    assert check.where[0].endswith("_joint")


def test_tangential_force_breaks_friction(solution):
    forces = np.array(solution.forces)
    f_n = forces[2, 2]
    forces[2] += np.array([0.8 * f_n, 0.0, 0.0])  # |f_t| / f_n = 0.8 > 0.7
    check = verify_posture(dataclasses.replace(solution, forces=forces))[
        "friction"
    ]
    assert not check.ok
    assert check.where == (
        f"{solution.problem.targets[0].surface.name}[2]",
        "nominal",
    )
    assert check.value == pytest.approx(0.1 * f_n, rel=1e-6)


def test_direct_force_set_friction(direct):
    sets = np.array(direct.force_sets)
    sets[1, 0] *= -1.0  # pulling on the ground
    check = verify_posture(dataclasses.replace(direct, force_sets=sets))[
        "friction"
    ]
    assert not check.ok
    assert check.where == ("left_foot[0]", "set 1")


def test_joint_past_limit(robot, solution):
    q = np.array(solution.q)
    index = _q_index(robot, "arm_left_4_joint")
    q[index] = robot.upper_limits[index] + 0.01
    check = verify_posture(_with_q(solution, q))["joint limits"]
    assert not check.ok
    assert check.where == ("arm_left_4_joint",)
    assert check.value == pytest.approx(0.01, abs=1e-12)


def test_rotated_fixed_contact(solution):
    # Rotate the left foot target by 1e-3 rad about its x axis.
    problem = solution.problem
    first = problem.targets[0]
    rotation = pin.SE3(pin.utils.rotate("x", 1e-3), np.zeros(3))
    rotated = dataclasses.replace(first, placement=first.placement * rotation)
    moved = _with_data(problem, targets=(rotated, *problem.targets[1:]))
    verification = verify_posture(dataclasses.replace(solution, problem=moved))
    check = verification["contact orientation"]
    assert not check.ok
    assert check.where == ("left_foot", "log3")
    assert check.value == pytest.approx(1e-3, rel=1e-6)
    assert not verification["contact position"].ok
    assert verification["contact position"].where[0] == "left_foot"


def _yawed_normal_target(target, yaw, kind):
    """The target turned about its normal, with a given kind."""
    placement = target.placement * pin.SE3(
        pin.utils.rotate("z", yaw), np.zeros(3)
    )
    fields = {f.name for f in dataclasses.fields(target)}
    if "kind" in fields:
        return dataclasses.replace(target, placement=placement, kind=kind)
    base = dataclasses.replace(target, placement=placement)
    return types.SimpleNamespace(
        surface=base.surface,
        placement=base.placement,
        friction=base.friction,
        normal=base.normal,
        world_points=base.world_points,
        local_points=base.local_points,
        kind=kind,
    )


def test_normal_target_ignores_yaw(solution):
    problem = solution.problem
    fixed = _yawed_normal_target(problem.targets[0], 0.3, "fixed")
    normal = _yawed_normal_target(problem.targets[0], 0.3, "normal")
    assert target_kind(normal) == "normal"
    for target, ok in ((fixed, False), (normal, True)):
        moved = _with_data(problem, targets=(target, *problem.targets[1:]))
        verification = verify_posture(
            dataclasses.replace(solution, problem=moved)
        )
        assert verification["contact position"].ok is ok
        assert verification["contact orientation"].ok is ok
    # A normal target whose plane is 1 cm lower fails on the plane.
    lowered = dataclasses.replace(problem.targets[0])
    lowered = _yawed_normal_target(
        dataclasses.replace(
            lowered,
            placement=pin.SE3(
                lowered.placement.rotation,
                lowered.placement.translation - np.array([0, 0, 0.01]),
            ),
        ),
        0.0,
        "normal",
    )
    moved = _with_data(problem, targets=(lowered, *problem.targets[1:]))
    check = verify_posture(dataclasses.replace(solution, problem=moved))[
        "contact position"
    ]
    assert not check.ok
    assert check.where[0] == "left_foot"
    assert check.value == pytest.approx(0.01, abs=1e-9)


def test_target_kind_defaults(robot, targets):
    assert target_kind(targets[0]) == "fixed"
    hand = ContactTarget(robot.surface("right_hand"), pin.SE3.Identity(), 0.5)
    assert target_kind(hand) == "point"
    bad = types.SimpleNamespace(surface=targets[0].surface, kind="glued")
    with pytest.raises(InvalidInputError, match="kind"):
        target_kind(bad)


def test_negative_tolerance_raises(solution):
    with pytest.raises(InvalidInputError, match="placement_tol"):
        verify_posture(solution, placement_tol=-1.0)


def test_wrong_force_shape_raises(solution):
    bad = dataclasses.replace(solution, forces=np.zeros((3, 3)))
    with pytest.raises(InvalidInputError, match="forces"):
        verify_posture(bad)


def _placements(robot, q):
    model = robot.model
    data = model.createData()
    geometry_data = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(
        model, data, robot.collision_model, geometry_data, q
    )
    return geometry_data.oMg


def test_half_space_matches_coal(robot, rng):
    """Closed form vs coal's Halfspace on the real hulls, both signs."""
    q = robot.reference_posture()
    placements = _placements(robot, q)
    for k in range(len(robot.hulls)):
        normal = rng.normal(size=3)
        normal /= np.linalg.norm(normal)
        point = placements[k].translation + 0.05 * rng.normal(size=3)
        obstacle = HalfSpace("plane", point, normal)
        exact = half_space_distance(robot.hulls[k], placements[k], obstacle)
        shape, shape_placement = obstacle.coal_geometry()
        coal_value = coal_distance(
            robot.hulls[k], placements[k], shape, shape_placement
        )
        assert exact == pytest.approx(coal_value, abs=1e-8)


def test_box_partly_below_half_space():
    box = coal.Box(0.2, 0.2, 0.2)
    floor = HalfSpace("floor", (0, 0, 0), (0, 0, 1))
    placement = pin.SE3(np.eye(3), np.array([0.3, -0.1, 0.07]))
    exact = half_space_distance(box, placement, floor)
    assert exact == pytest.approx(-0.03, abs=1e-12)
    shape, shape_placement = floor.coal_geometry()
    assert coal_distance(
        box, placement, shape, shape_placement
    ) == pytest.approx(-0.03, abs=1e-9)


def test_hull_pushed_into_box(robot, solution):
    """The head's hull 1 cm into a ceiling box above it."""
    names = [g.name for g in robot.collision_model.geometryObjects]
    k = names.index("head_2_link_0")
    placement = _placements(robot, solution.q)[k]
    vertices = np.array(robot.hulls[k].points())
    top = float(
        (vertices @ placement.rotation.T + placement.translation)[:, 2].max()
    )
    centre = placement.translation.copy()
    centre[2] = top - 0.01 + 0.25
    ceiling = Box("ceiling", centre, np.eye(3), (1.0, 1.0, 0.5))
    check = verify_posture(solution, environment=Environment((ceiling,)))[
        "environment penetration"
    ]
    assert not check.ok
    assert check.where == ("head_2_link_0", "ceiling")
    assert check.value == pytest.approx(0.01, abs=1e-6)


def test_arm_into_torso_self_penetration(robot, solution):
    q = np.array(solution.q)
    q[_q_index(robot, "arm_left_2_joint")] = -0.3
    report = check_collisions(robot, q)
    worst = report.worst
    assert worst is not None and worst.distance < -0.01
    verification = verify_posture(_with_q(solution, q))
    check = verification["self penetration"]
    assert not check.ok
    assert check.where == worst.pair == ("base_link_0", "arm_left_5_link_0")
    assert check.value == pytest.approx(-worst.distance)
    assert not verification["joint limits"].ok
    assert verification["joint limits"].where == ("arm_left_2_joint",)
