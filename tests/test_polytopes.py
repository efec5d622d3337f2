"""Tests of the outer polytopes fitted to the collision geometry."""

from __future__ import annotations

import coal
import numpy as np
import pytest
from scipy.spatial import ConvexHull

from robots import Polytope, fit_polytopes, load_robot
from robots import polytopes as P
from robots.collision import hull_vertices

ROBOTS = ("talos", "g1", "romeo")

#: Containment tolerance of the facet inequalities [m].
CONTAINMENT_TOLERANCE = 1e-9

#: Excess bound every object must meet [m].
EXCESS_BOUND = 0.015

#: Objects that cannot reach :data:`EXCESS_BOUND` with 64 vertices, with
#: their measured bound [m] (talos' torso is about 0.5 x 0.5 x 0.3 m).
KNOWN_LOOSE = {("talos", "torso_2_link_0"): 0.022}


@pytest.fixture(scope="module", params=ROBOTS)
def fitted(request):
    """A robot with its polytopes (fitted without the on-disk cache)."""
    robot = load_robot(request.param)
    return robot, P.fit_robot_polytopes(robot)


def _object_points(geometry_object, rng) -> np.ndarray:
    """Points of an object, in its parent joint frame [m]."""
    geometry = geometry_object.geometry
    if isinstance(geometry, (coal.Sphere, coal.Capsule, coal.Cylinder)):
        points = P._boundary_points(geometry_object, 5000, rng)
    else:
        points = hull_vertices(geometry_object)
    placement = geometry_object.placement
    return points @ placement.rotation.T + placement.translation


def test_one_polytope_per_object(fitted):
    robot, polytopes = fitted
    objects = robot.collision_model.geometryObjects
    assert len(polytopes) == len(objects)
    for index, (polytope, geometry_object) in enumerate(
        zip(polytopes, objects, strict=True)
    ):
        assert polytope.geometry == index
        assert polytope.name == geometry_object.name
        assert polytope.parent_joint == geometry_object.parentJoint
        assert 4 <= len(polytope.vertices) <= P.MAX_VERTICES
        assert not polytope.vertices.flags.writeable


def test_containment(fitted, rng):
    robot, polytopes = fitted
    for polytope in polytopes:
        geometry_object = robot.collision_model.geometryObjects[
            polytope.geometry
        ]
        # Facets recomputed independently from the vertices.
        facets = ConvexHull(polytope.vertices).equations
        points = _object_points(geometry_object, rng)
        violation = np.max(points @ facets[:, :3].T + facets[:, 3])
        assert violation <= CONTAINMENT_TOLERANCE, polytope.name


def test_measured_excess(fitted):
    robot, polytopes = fitted
    reports = P.polytope_excess(robot, polytopes)
    for polytope in polytopes:
        excess, violation = reports[polytope.name]
        bound = KNOWN_LOOSE.get((robot.name, polytope.name), EXCESS_BOUND)
        assert excess <= bound, (polytope.name, excess)
        assert violation <= CONTAINMENT_TOLERANCE, polytope.name
        # The excess is attained at a vertex, which the fit measured.
        assert excess == pytest.approx(polytope.excess, abs=1e-4)
        if polytope.excess > P.MAX_EXCESS:
            # Stopped by the vertex budget.
            assert len(polytope.vertices) > P.MAX_VERTICES - 8


def test_tighter_excess_needs_more_vertices():
    robot = load_robot("g1")
    loose = P.fit_robot_polytopes(robot, max_excess=0.03)
    tight = P.fit_robot_polytopes(robot, max_excess=0.01)
    assert sum(len(p.vertices) for p in loose) < sum(
        len(p.vertices) for p in tight
    )
    assert max(p.excess for p in loose) <= 0.03


def test_vertex_budget():
    robot = load_robot("romeo")
    polytopes = P.fit_robot_polytopes(robot, max_vertices=16)
    assert max(len(p.vertices) for p in polytopes) <= 16


def test_cache_round_trip(tmp_path, monkeypatch):
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, str(tmp_path / "c"))
    romeo = load_robot("romeo")
    path = P.polytope_cache_path(romeo)
    assert path is not None and not path.exists()
    fitted = P.cached_fit_polytopes(romeo)
    assert path.exists()
    key = P.polytope_cache_key(romeo)
    loaded = P.load_polytopes(path, romeo, key)
    assert loaded is not None
    for a, b in zip(fitted, loaded, strict=True):
        assert (a.name, a.geometry, a.parent_joint) == (
            b.name,
            b.geometry,
            b.parent_joint,
        )
        np.testing.assert_array_equal(a.vertices, b.vertices)
        assert a.excess == b.excess
    # Other parameters, other key and file.
    assert P.polytope_cache_key(romeo, max_excess=0.02) != key
    assert P.load_polytopes(path, romeo, "other") is None
    path.write_bytes(b"not a zip")
    assert P.load_polytopes(path, romeo, key) is None
    refitted = P.cached_fit_polytopes(romeo)
    assert P.load_polytopes(path, romeo, key) is not None
    assert len(refitted) == len(fitted)


def test_fit_polytopes_is_cached(tmp_path, monkeypatch):
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, str(tmp_path))
    romeo = load_robot("romeo")
    first = fit_polytopes(romeo)
    assert fit_polytopes(romeo) is first
    assert fit_polytopes(romeo, max_excess=0.01, max_vertices=64) is first


def test_cache_disabled_and_unwritable(tmp_path, monkeypatch):
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, "")
    romeo = load_robot("romeo")
    assert P.polytope_cache_path(romeo) is None
    blocker = tmp_path / "file"
    blocker.write_text("")
    monkeypatch.setenv(P.CACHE_ENVIRONMENT_VARIABLE, str(blocker / "sub"))
    path = P.polytope_cache_path(romeo)
    assert path is not None
    polytopes = P.fit_robot_polytopes(romeo, max_vertices=8)
    assert not P.save_polytopes(path, polytopes, "key")


def test_invalid_parameters():
    romeo = load_robot("romeo")
    with pytest.raises(ValueError, match="max_excess -0.1 must be >= 0"):
        fit_polytopes(romeo, max_excess=-0.1)
    with pytest.raises(ValueError, match="max_vertices 4 must be >= 8"):
        fit_polytopes(romeo, max_vertices=4)


def test_invalid_polytope():
    with pytest.raises(ValueError, match="'box': vertices have shape"):
        Polytope("box", 0, 1, np.zeros((3, 3)), 0.0)
    with pytest.raises(ValueError, match="'box': excess -1.0 must be >= 0"):
        Polytope("box", 0, 1, np.eye(4, 3), -1.0)


def test_support_function_of_primitives(rng):
    directions = rng.normal(size=(50, 3))
    for geometry in (
        coal.Sphere(0.1),
        coal.Capsule(0.1, 0.4),
        coal.Cylinder(0.1, 0.4),
    ):

        class _Object:
            name = "primitive"

        geometry_object = _Object()
        geometry_object.geometry = geometry
        shape = P._Shape(geometry_object)
        points = P._boundary_points(geometry_object, 20000, rng)
        sampled = np.max(directions @ points.T, axis=1)
        support = shape.support(directions)
        assert np.all(sampled <= support + 1e-12)
        np.testing.assert_allclose(sampled, support, rtol=2e-2)
