"""The posture NLP evaluated without IPOPT."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin
import pytest

from posegen.exceptions import InvalidInputError
from posegen.problem import (
    GROUPS,
    ContactTarget,
    build_posture_problem,
)
from robots import load_robot, surface_placement


@pytest.fixture(scope="module")
def robot():
    return load_robot("talos")


@pytest.fixture(scope="module")
def problem(robot):
    q = robot.reference_posture()
    targets = [
        ContactTarget(
            robot.surface(name), surface_placement(robot, name, q), 0.7
        )
        for name in ("left_foot", "right_foot")
    ]
    return build_posture_problem(robot, targets)


def test_groups_cover_constraints(problem):
    stops = [stop for _, _, stop in problem.groups]
    assert stops[-1] == problem.constraints.numel() == problem.lbg.size
    assert all(name in GROUPS for name, _, _ in problem.groups)
    assert problem.n_base_variables == problem.nq + 3 * problem.n_points
    # The only block variable: the lifted CoM of the static region.
    assert [key for key, _, _ in problem.variable_keys] == [
        ("com", "com region")
    ]
    assert problem.nx == problem.n_base_variables + 3


def test_reference_satisfies_geometry(problem):
    x = problem.initial_guess()
    violations = problem.violations(x)
    assert violations["contact"] <= 1e-9
    assert violations["configuration"] <= 1e-12
    assert violations["joint limit"] == 0.0
    assert violations["friction"] == 0.0


def test_static_torques_match_pinocchio(problem, robot):
    rng = np.random.default_rng(3)
    model = robot.model
    data = model.createData()
    lower = np.array(robot.lower_limits)
    upper = np.array(robot.upper_limits)
    lower[:7], upper[:7] = -1.0, 1.0
    q = pin.randomConfiguration(model, lower, upper)
    phi = rng.normal(size=3 * problem.n_points)
    x = np.concatenate([q, phi, problem.com(q)])
    values = problem.constraint_values(x)
    name, start, stop = next(
        g for g in problem.groups if g[0] == "equilibrium"
    )
    tau = pin.computeGeneralizedGravity(model, data, q).copy()
    pin.framesForwardKinematics(model, data, q)
    forces = problem.force_scale * phi.reshape(-1, 3)
    for (frame, local), force in zip(problem.point_frames, forces):
        frame_id = model.getFrameId(frame)
        J = pin.computeFrameJacobian(
            model, data, q, frame_id, pin.LOCAL_WORLD_ALIGNED
        )
        lever = data.oMf[frame_id].rotation @ local
        tau -= (J[:3] - pin.skew(lever) @ J[3:]).T @ force
    weight = problem.mass * 9.81
    assert np.allclose(values[start:stop], tau[:6] / weight, atol=1e-10)


def test_com_region_rows(problem):
    region = problem.com_region
    assert region.kind == "static"
    assert np.allclose(np.linalg.norm(region.H, axis=1), 1.0)
    assert np.allclose(region.H[:, 2], 0.0)
    # The half-sitting CoM is inside the static polygon.
    assert region.signed_distance(problem.com(problem.reference)) > 0.0


def test_invalid_inputs(robot, problem):
    with pytest.raises(InvalidInputError, match="formulation"):
        build_posture_problem(robot, problem.targets, formulation="bad")
    with pytest.raises(InvalidInputError, match="at least one contact"):
        build_posture_problem(robot, [])
    with pytest.raises(InvalidInputError, match="cone_sides"):
        build_posture_problem(robot, problem.targets, cone_sides=3)
    with pytest.raises(InvalidInputError, match="q0"):
        problem.initial_guess(np.zeros(3))
    with pytest.raises(InvalidInputError, match="friction"):
        ContactTarget(robot.surface("left_foot"), pin.SE3.Identity(), -1.0)


def test_fixed_contact_rejects_a_half_turn(robot):
    """A sole turned by half a turn about its normal zeroes the vee rows
    (R_t^T R is symmetric) but violates the orientation-sign row."""
    q = robot.reference_posture()
    left = surface_placement(robot, "left_foot", q)
    turned = pin.SE3(
        left.rotation @ pin.rpy.rpyToMatrix(0, 0, np.pi), left.translation
    )
    targets = [
        ContactTarget(robot.surface("left_foot"), turned, 0.7),
        ContactTarget(
            robot.surface("right_foot"),
            surface_placement(robot, "right_foot", q),
            0.7,
        ),
    ]
    problem = build_posture_problem(robot, targets, reference=q)
    values = problem.constraint_values(problem.initial_guess(q))
    rows = {label: k for k, label in enumerate(problem.labels)}
    for axis in "xyz":
        assert abs(values[rows[f"left_foot orientation {axis}"]]) < 1e-12
    sign = rows["left_foot orientation sign"]
    assert values[sign] == pytest.approx(-2.0)  # trace(Rz(pi)) - 1
    assert values[sign] < problem.lbg[sign]
    details = problem.violation_details(problem.initial_guess(q), 1e-9)
    assert ("contact", 2.0, "left_foot orientation sign") in [
        (g, round(v, 9), w) for g, v, w in details
    ]


def test_moved_contacts_region_starts_from_the_built_one(robot, problem):
    """with_parameters: a certified region, from the old directions."""
    from robust_region import accelerations as acc
    from robust_region.feasibility import is_in_equilibrium
    from robust_region.region import robust_polyhedron

    G = acc.lozenge(1.0, (0.0, 0.0, -9.81))
    robust = build_posture_problem(
        robot, problem.targets, accelerations=G, region_tol=2e-2
    )
    built = robust.com_region.region
    np.testing.assert_array_equal(
        robust.options.region_directions, built.directions
    )
    feet = list(robust.targets)
    moved = pin.SE3(feet[0].placement)
    moved.translation = moved.translation + np.array([0.03, 0.02, 0.0])
    feet[0] = replace(feet[0], placement=moved)
    again = robust.with_parameters(targets=feet)
    region = again.com_region.region
    scratch = robust_polyhedron(again.stance, G, tol=2e-2)
    assert region.converged and region.relative_gap <= 2e-2
    # Started from the built region's directions: they were all queried.
    assert region.solver_calls >= len(built.directions)
    assert region.iterations < scratch.iterations
    # Independent checks on the new stance: every inner vertex is robust,
    # and both pairs bound the same set.
    for vertex in region.inner.vertices[:: max(1, len(region.inner.b) // 8)]:
        assert is_in_equilibrium(again.stance, vertex, G.accelerations)
    for x, y in ((region, scratch), (scratch, region)):
        assert np.all(x.inner.vertices @ y.outer.A.T <= y.outer.b + 1e-6)
    assert len(again.com_region.b) <= again.data.region_capacity


def test_moved_region_from_the_axes_when_the_rows_would_not_fit(
    robot, problem
):
    """A start-directions region with more facets than rows: axes instead."""
    from robust_region import accelerations as acc
    from robust_region.region import robust_polyhedron

    G = acc.lozenge(1.0, (0.0, 0.0, -9.81))
    robust = build_posture_problem(
        robot, problem.targets, accelerations=G, region_tol=2e-2
    )
    feet = list(robust.targets)
    moved = pin.SE3(feet[1].placement)
    moved.translation = moved.translation + np.array([-0.1, -0.05, 0.0])
    feet[1] = replace(feet[1], placement=moved)
    again = robust.with_parameters(targets=feet)
    axes = robust_polyhedron(again.stance, G, tol=2e-2)
    started = again.com_region.region
    assert len(started.inner.b) > len(axes.inner.b)  # the premise
    tight = replace(
        robust, data=replace(robust.data, region_capacity=len(axes.inner.b))
    )
    fitted = tight.with_parameters(targets=feet).com_region
    assert len(fitted.b) <= len(axes.inner.b)
    assert fitted.region.solver_calls == axes.solver_calls
