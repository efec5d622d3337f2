"""Symbolic capsule distances of posegen.collision against brute force."""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest
from test_kinematics import load_model, random_configurations

from posegen.collision import (
    capsule_distance_sx,
    capsule_ground_clearances_sx,
    capsule_ground_distance_sx,
    capsule_segment_sx,
    segment_distance_sx,
)
from posegen.exceptions import InvalidInputError
from posegen.kinematics import symbolic_kinematics

SAMPLES = 401  # points per segment for the brute-force distance


@dataclass(frozen=True)
class Capsule:
    """Duck-typed stand-in for robots.Capsule."""

    name: str
    parent_joint: int
    a: np.ndarray
    b: np.ndarray
    radius: float


def brute_segment_distance(p1, q1, p2, q2) -> tuple[float, float]:
    """Sampled segment distance and its worst-case excess over the exact."""
    s = np.linspace(0.0, 1.0, SAMPLES)[:, None]
    points1 = p1 + s * (q1 - p1)
    points2 = p2 + s * (q2 - p2)
    distances = np.linalg.norm(points1[:, None] - points2[None], axis=2)
    spacing = (np.linalg.norm(q1 - p1) + np.linalg.norm(q2 - p2)) / (
        SAMPLES - 1
    )
    return float(distances.min()), spacing / 2.0


@pytest.fixture(scope="module")
def talos():
    model = load_model("talos")
    return model, symbolic_kinematics(model)


def random_capsules(model, rng, count) -> list[Capsule]:
    capsules = []
    for k in range(count):
        joint = int(rng.integers(1, model.njoints))
        a = rng.uniform(-0.15, 0.15, 3)
        length = 0.0 if k % 7 == 3 else rng.uniform(0.05, 0.4)
        direction = rng.normal(size=3)
        b = a + length * direction / np.linalg.norm(direction)
        capsules.append(
            Capsule(f"c{k}", joint, a, b, float(rng.uniform(0.01, 0.08)))
        )
    return capsules


def test_segment_distance_known_cases():
    cases = [
        # Crossing at right angles, 1 m apart.
        ([0, 0, 0], [1, 0, 0], [0.5, -1, 1], [0.5, 1, 1], 1.0),
        # Parallel and overlapping: the perpendicular distance.
        ([0, 0, 0], [1, 0, 0], [0.5, 0.3, 0], [1.5, 0.3, 0], 0.3),
        # Parallel, disjoint along the axis: end to end.
        ([0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0], 1.0),
        # Collinear and overlapping.
        ([0, 0, 0], [1, 0, 0], [0.5, 0, 0], [1.5, 0, 0], 0.0),
        # End of one segment to the interior of the other.
        ([0, 0, 0], [1, 0, 0], [0.5, 0.2, 0], [0.5, 1.2, 0], 0.2),
    ]
    ends = [ca.SX.sym(n, 3) for n in ("p1", "q1", "p2", "q2")]
    for p1, q1, p2, q2, expected in cases:
        length1 = float(np.linalg.norm(np.subtract(q1, p1)))
        length2 = float(np.linalg.norm(np.subtract(q2, p2)))
        function = ca.Function(
            "d", ends, [segment_distance_sx(*ends, length1, length2)]
        )
        value = float(function(p1, q1, p2, q2))
        assert value == pytest.approx(expected, abs=1e-8)


def test_segment_distance_matches_brute_force_in_free_space():
    rng = np.random.default_rng(3)
    ends = [ca.SX.sym(n, 3) for n in ("p1", "q1", "p2", "q2")]
    for trial in range(200):
        p1, p2 = rng.normal(size=3), rng.normal(size=3) * 0.5
        d1, d2 = rng.normal(size=3), rng.normal(size=3)
        if trial % 10 == 0:
            d2 = d1 * rng.uniform(-2, 2)  # exactly parallel
        if trial % 10 == 1:
            d2 = np.zeros(3)  # a point
        if trial % 10 == 2:
            d1 = np.zeros(3)  # a point
        lengths = float(np.linalg.norm(d1)), float(np.linalg.norm(d2))
        function = ca.Function(
            "d", ends, [segment_distance_sx(*ends, *lengths)]
        )
        exact = float(function(p1, p1 + d1, p2, p2 + d2))
        brute, excess = brute_segment_distance(p1, p1 + d1, p2, p2 + d2)
        assert exact <= brute + 1e-9
        assert brute - exact <= excess + 1e-9


def test_capsule_distance_matches_brute_force(talos):
    model, kin = talos
    rng = np.random.default_rng(5)
    capsules = random_capsules(model, rng, 14)
    pairs = [(capsules[i], capsules[i + 1]) for i in range(0, 14, 2)]
    distances = [capsule_distance_sx(kin, c1, c2) for c1, c2 in pairs]
    function = kin.function("d", distances)
    data = model.createData()
    for q in random_configurations(model, 20):
        values = [float(v) for v in function(q)]
        pin.forwardKinematics(model, data, q)
        for (c1, c2), value in zip(pairs, values):
            ends = []
            for capsule in (c1, c2):
                placement = data.oMi[capsule.parent_joint]
                ends += [placement.act(capsule.a), placement.act(capsule.b)]
            brute, excess = brute_segment_distance(*ends)
            brute -= c1.radius + c2.radius
            assert value <= brute + 1e-9
            assert brute - value <= excess + 1e-9


def test_capsule_distance_gradient_matches_finite_differences(talos):
    model, kin = talos
    rng = np.random.default_rng(11)
    c1, c2 = random_capsules(model, rng, 2)
    distance = capsule_distance_sx(kin, c1, c2)
    function = kin.function("d", [distance, ca.gradient(distance, kin.q)])
    step = 1e-6
    for q in random_configurations(model, 5):
        _, gradient = function(q)
        numeric = np.zeros(model.nq)
        for i in range(model.nq):
            dq = np.zeros(model.nq)
            dq[i] = step
            plus = float(function(q + dq)[0])
            minus = float(function(q - dq)[0])
            numeric[i] = (plus - minus) / (2 * step)
        assert np.abs(gradient.full().ravel() - numeric).max() < 1e-6


def test_sphere_chain_is_a_tight_lower_bound(talos):
    model, kin = talos
    rng = np.random.default_rng(8)
    capsules = random_capsules(model, rng, 10)
    pairs = [(capsules[i], capsules[i + 1]) for i in range(0, 10, 2)]
    tolerance, sharpness = 0.005, 500.0
    exact = [capsule_distance_sx(kin, *pair) for pair in pairs]
    smooth = [
        capsule_distance_sx(
            kin,
            *pair,
            method="spheres",
            sphere_tolerance=tolerance,
            sharpness=sharpness,
        )
        for pair in pairs
    ]
    function = kin.function("d", [ca.vertcat(*exact), ca.vertcat(*smooth)])
    for q in random_configurations(model, 20):
        exact_values, smooth_values = (v.full().ravel() for v in function(q))
        for (c1, c2), d, d_smooth in zip(pairs, exact_values, smooth_values):
            counts = [
                max(
                    1,
                    math.ceil(
                        np.linalg.norm(c.b - c.a)
                        / (
                            2
                            * math.sqrt(
                                (c.radius + tolerance) ** 2 - c.radius**2
                            )
                        )
                    )
                    + 1,
                )
                for c in (c1, c2)
            ]
            bound = 2 * tolerance + math.log(counts[0] * counts[1]) / sharpness
            if d >= 0.0:  # the covering argument holds without contact
                assert d_smooth <= d + 1e-9
            assert d_smooth >= d - bound - 1e-9


def test_ground_distance_matches_brute_force(talos):
    model, kin = talos
    rng = np.random.default_rng(9)
    capsule = random_capsules(model, rng, 1)[0]
    height = 0.1
    function = kin.function(
        "g",
        [
            capsule_ground_distance_sx(kin, capsule, height),
            capsule_ground_clearances_sx(kin, capsule, height),
            *capsule_segment_sx(kin, capsule),
        ],
    )
    data = model.createData()
    for q in random_configurations(model, 10):
        distance, clearances, a_w, b_w = function(q)
        pin.forwardKinematics(model, data, q)
        placement = data.oMi[capsule.parent_joint]
        a, b = placement.act(capsule.a), placement.act(capsule.b)
        assert np.allclose(a_w.full().ravel(), a, 0, 1e-12)
        assert np.allclose(b_w.full().ravel(), b, 0, 1e-12)
        s = np.linspace(0, 1, SAMPLES)[:, None]
        lowest = (a + s * (b - a))[:, 2].min() - capsule.radius - height
        assert float(distance) == pytest.approx(lowest, abs=1e-12)
        assert float(distance) == pytest.approx(clearances.full().min())


def test_malformed_capsules_raise(talos):
    _, kin = talos
    good = Capsule("good", 1, np.zeros(3), np.ones(3), 0.1)
    with pytest.raises(InvalidInputError, match="bad.a: expected a finite"):
        capsule_distance_sx(
            kin, good, Capsule("bad", 1, np.zeros(2), np.ones(3), 0.1)
        )
    with pytest.raises(InvalidInputError, match="bad.radius: expected >= 0"):
        capsule_ground_distance_sx(
            kin, Capsule("bad", 1, np.zeros(3), np.ones(3), -0.1)
        )
    with pytest.raises(InvalidInputError, match="method: expected"):
        capsule_distance_sx(kin, good, good, method="gjk")  # type: ignore
    with pytest.raises(InvalidInputError, match="joint_id: expected"):
        capsule_segment_sx(
            kin, Capsule("far", 10_000, np.zeros(3), np.ones(3), 0.1)
        )
