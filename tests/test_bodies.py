"""Collision bodies of the NLP: capsule and polytope rows vs numerics."""

import casadi as ca
import numpy as np
import pytest

from posegen.bodies import body_set
from posegen.environment import Box, HalfSpace
from posegen.kinematics import symbolic_kinematics
from posegen.problem import initial_planes
from robots import load_robot


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def _random_q(robot, rng):
    q = robot.reference_posture()
    lower, upper = robot.lower_limits[7:], robot.upper_limits[7:]
    q[7:] = np.clip(q[7:] + rng.uniform(-0.3, 0.3, len(lower)), lower, upper)
    return q


@pytest.mark.parametrize("kind", ["capsules", "polytopes"])
def test_halfspace_rows_match_numeric_distances(talos, kind):
    bodies = body_set(talos, kind)
    kin = symbolic_kinematics(talos.model)
    floor = HalfSpace("floor", [0, 0, 0.3], [0, 0.3, 1.0])
    rng = np.random.default_rng(3)
    q = _random_q(talos, rng)
    world = bodies.world(q)
    for k in rng.choice(len(bodies), 10, replace=False):
        rows = bodies.obstacle_rows(kin, int(k), floor, 0.0, None)
        values = np.asarray(ca.Function("r", [kin.q], [rows.expr])(q)).reshape(
            -1
        )
        numeric = bodies.obstacle_distances(world, [floor], [(int(k), 0)])
        # The rows' minimum is the exact clearance of the body.
        assert values.min() == pytest.approx(numeric[0], abs=1e-9)


def test_polytope_planes_certify_distance(talos):
    """At the initial plane, the rows hold iff the bodies are apart."""
    bodies = body_set(talos, "polytopes")
    kin = symbolic_kinematics(talos.model)
    q = talos.reference_posture()
    world = bodies.world(q)
    pairs = list(bodies.self_pairs())
    distances = bodies.self_distances(world, pairs)
    far = [p for p, d in zip(pairs, distances) if 0.05 < d < 0.3][:8]
    assert far
    for a, b in far:
        plane = ca.SX.sym("plane", 4)
        rows = bodies.self_rows(kin, a, b, 0.02, plane)
        x0 = initial_planes(bodies, None, [("collision", a, b)], q)
        values = np.asarray(
            ca.Function("r", [kin.q, plane], [rows.expr])(q, x0)
        ).reshape(-1)
        assert np.all(values >= rows.lower - 1e-9)
    # A box obstacle: the plane through the closest points separates.
    box = Box("box", [0.45, 0.0, 0.8], np.eye(3), [0.2, 0.4, 0.1])
    hand = next(
        k
        for k in range(len(bodies))
        if "gripper_right_base" in bodies.label(k)
    )
    env = type("E", (), {"obstacles": (box,)})()
    d = bodies.obstacle_distances(world, [box], [(hand, 0)])[0]
    plane = ca.SX.sym("plane", 4)
    rows = bodies.obstacle_rows(kin, hand, box, 0.5 * d, plane)
    x0 = initial_planes(bodies, env, [("environment", hand, 0)], q)
    values = np.asarray(
        ca.Function("r", [kin.q, plane], [rows.expr])(q, x0)
    ).reshape(-1)
    assert d > 0 and np.all(values >= rows.lower - 1e-9)


def test_unknown_geometry_raises(talos):
    from posegen import InvalidInputError

    with pytest.raises(InvalidInputError, match="collision_geometry"):
        body_set(talos, "spheres")


@pytest.mark.parametrize("kind", ["capsules", "polytopes"])
def test_distances_below_a_band_are_exact_and_others_lower_bounds(talos, kind):
    bodies = body_set(talos, kind)
    rng = np.random.default_rng(11)
    pairs = list(bodies.self_pairs())
    floor = HalfSpace("floor", [0, 0, 0.2], [0, 0, 1.0])
    box = Box("box", [0.3, -0.2, 0.9], np.eye(3), [0.3, 0.3, 0.3])
    obstacles = [floor, box]
    env_pairs = [(k, o) for k in range(len(bodies)) for o in range(2)]
    for _ in range(3):
        q = _random_q(talos, rng)
        world = bodies.world(q)
        for band in (0.005, 0.05):
            exact = bodies.self_distances(world, pairs)
            fast = bodies.self_distances(world, pairs, below=band)
            near = exact < band
            assert np.allclose(fast[near], exact[near], atol=1e-12)
            assert np.all(fast[~near] >= band)
            assert np.all(fast <= exact + 1e-9)
            exact = bodies.obstacle_distances(world, obstacles, env_pairs)
            fast = bodies.obstacle_distances(
                world, obstacles, env_pairs, below=band
            )
            near = exact < band
            assert near.any() and (~near).any()
            assert np.allclose(fast[near], exact[near], atol=1e-12)
            assert np.all(fast[~near] >= band)
            assert np.all(fast <= exact + 1e-9)
