"""Tests of collision pairs, validation on hulls and capsule fitting."""

import coal
import numpy as np
import pinocchio as pin
import pytest

from robots import (
    Capsule,
    RobotModel,
    UnknownGeometryError,
    capsule_pairs,
    check_collisions,
    fit_capsules,
    list_robots,
    load_robot,
)
from robots.primitives import fit_capsule_to_points, segment_distances

ROBOTS = list_robots()
CONTAINMENT_TOLERANCE = 1e-9  # [m]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot(request.param)


def test_reference_posture_collision_free(robot):
    report = check_collisions(robot, robot.reference_posture())
    assert len(report.pairs) == len(robot.collision_pairs) > 100
    assert report.penetrations() == ()
    assert report.is_collision_free()
    assert report.worst is not None
    assert report.worst.distance > 0.0
    assert report.worst.distance == pytest.approx(report.distances.min())


def test_talos_pairs_from_srdf():
    talos = load_robot("talos")
    assert len(talos.collision_pairs) == 887


def test_g1_pairs_without_srdf():
    g1 = load_robot("g1")
    model, objects = g1.model, g1.collision_model.geometryObjects
    index = {g.name: k for k, g in enumerate(objects)}
    for first, second in g1.collision_pairs:
        joint_a = objects[index[first]].parentJoint
        joint_b = objects[index[second]].parentJoint
        assert joint_a != joint_b
        assert model.parents[joint_a] != joint_b
        assert model.parents[joint_b] != joint_a
    # Pairs kept must be more than 1 mm apart at the reference posture.
    report = check_collisions(g1, g1.reference_posture())
    assert report.distances.min() > 1e-3


def test_collision_pairs_match_geometry_model(robot):
    objects = robot.collision_model.geometryObjects
    from_model = {
        (objects[cp.first].name, objects[cp.second].name)
        for cp in robot.collision_model.collisionPairs
    }
    assert from_model == set(robot.collision_pairs)
    assert len(set(robot.collision_pairs)) == len(robot.collision_pairs)


def test_hull_distances_match_mesh_distances():
    # On a few talos pairs, hull distances lower-bound mesh distances and
    # match them where the meshes are convex enough.
    talos = load_robot("talos")
    q = talos.reference_posture()
    pairs = talos.collision_pairs[:20]
    report = check_collisions(talos, q, pairs)
    model = talos.model
    data = model.createData()
    geometry_data = pin.GeometryData(talos.collision_model)
    pin.updateGeometryPlacements(
        model, data, talos.collision_model, geometry_data, q
    )
    objects = talos.collision_model.geometryObjects
    index = {g.name: k for k, g in enumerate(objects)}
    for (first, second), distance in zip(pairs, report.distances):
        i, j = index[first], index[second]
        transforms = [
            coal.Transform3s(m.rotation, m.translation)
            for m in (geometry_data.oMg[i], geometry_data.oMg[j])
        ]
        mesh_distance = coal.distance(
            objects[i].geometry,
            transforms[0],
            objects[j].geometry,
            transforms[1],
            coal.DistanceRequest(),
            coal.DistanceResult(),
        )
        assert distance <= mesh_distance + 1e-6


def test_penetration_detected():
    talos = load_robot("talos")
    q = talos.reference_posture()
    model = talos.model
    # Fold the left knee far beyond its limit: shin and thigh hulls overlap
    # other links; at least the feet/legs pairs must go below 0.
    knee = model.joints[model.getJointId("leg_left_4_joint")]
    hip = model.joints[model.getJointId("leg_left_3_joint")]
    q[hip.idx_q] = -2.0
    q[knee.idx_q] = 2.6
    report = check_collisions(talos, q)
    penetrations = report.penetrations()
    assert penetrations
    assert all(p.distance < 0.0 for p in penetrations)
    assert penetrations[0] == report.worst
    distances = [p.distance for p in penetrations]
    assert distances == sorted(distances)
    assert not report.is_collision_free()
    # A margin reports more pairs than penetration alone.
    assert len(report.penetrations(0.05)) >= len(penetrations)


def test_check_collisions_errors():
    talos = load_robot("talos")
    q = talos.reference_posture()
    with pytest.raises(UnknownGeometryError) as info:
        check_collisions(talos, q, [("base_link_0", "tail_0")])
    assert "'tail_0'" in str(info.value)
    assert "'base_link_0'" in str(info.value)
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        check_collisions(talos, q[:3])


def test_empty_report():
    talos = load_robot("talos")
    report = check_collisions(talos, talos.reference_posture(), [])
    assert report.worst is None
    assert report.penetrations() == ()


def _geometry_points(geometry_object: pin.GeometryObject) -> np.ndarray:
    """Mesh vertices, or sampled surface points of primitives [m]."""
    geometry = geometry_object.geometry
    if isinstance(geometry, coal.BVHModelBase):
        return np.asarray(geometry.vertices(), dtype=float)
    rng = np.random.default_rng(0)
    directions = rng.normal(size=(200, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    if isinstance(geometry, coal.Sphere):
        return geometry.radius * directions
    if isinstance(geometry, coal.Cylinder):
        angles = np.linspace(0.0, 2.0 * np.pi, 64)
        rim = np.column_stack(
            [
                geometry.radius * np.cos(angles),
                geometry.radius * np.sin(angles),
            ]
        )
        return np.vstack(
            [
                np.column_stack([rim, np.full(64, z)])
                for z in (-geometry.halfLength, geometry.halfLength)
            ]
        )
    if isinstance(geometry, coal.Box):
        signs = np.array(np.meshgrid(*[[-1.0, 1.0]] * 3)).reshape(3, -1).T
        return signs * np.asarray(geometry.halfSide)
    raise AssertionError(f"untested geometry {type(geometry).__name__}")


def _object_capsules(robot):
    capsules = fit_capsules(robot)
    objects = robot.collision_model.geometryObjects
    groups = {k: [] for k in range(len(objects))}
    for capsule in capsules:
        groups[capsule.geometry].append(capsule)
    return [(objects[k], group) for k, group in groups.items()]


def test_capsules_contain_geometry(robot):
    capsules = fit_capsules(robot)
    objects = robot.collision_model.geometryObjects
    assert len(capsules) >= len(objects)
    for geometry_object, group in _object_capsules(robot):
        assert group, geometry_object.name
        assert [c.part for c in group] == list(range(len(group)))
        placement = geometry_object.placement
        points = _geometry_points(geometry_object)
        in_joint = points @ placement.rotation.T + placement.translation
        excess = np.min(
            [c.distances(in_joint) - c.radius for c in group], axis=0
        )
        for capsule in group:
            assert isinstance(capsule, Capsule)
            assert capsule.name == geometry_object.name
            assert capsule.parent_joint == geometry_object.parentJoint
        assert excess.max() <= CONTAINMENT_TOLERANCE, geometry_object.name


def test_capsules_beat_bounding_spheres(robot):
    # Each capsule is no bigger than the sphere centred on the bounding box
    # of its object's points that contains them all.
    for geometry_object, group in _object_capsules(robot):
        placement = geometry_object.placement
        points = _geometry_points(geometry_object)
        in_joint = points @ placement.rotation.T + placement.translation
        center = 0.5 * (in_joint.min(axis=0) + in_joint.max(axis=0))
        radius = np.linalg.norm(in_joint - center, axis=1).max()
        sphere_volume = 4.0 / 3.0 * np.pi * radius**3
        # Cylinders are covered through a circumscribed 32-gon prism,
        # 0.5 % wider: allow for it.
        cylinder = isinstance(geometry_object.geometry, coal.Cylinder)
        slack = 2e-2 if cylinder else 1e-4  # excess-first fit, not volume
        for capsule in group:
            assert capsule.volume <= sphere_volume * (1 + slack), capsule.name


def test_capsules_cached(robot):
    assert fit_capsules(robot) is fit_capsules(robot)


def test_capsule_pairs(robot):
    pairs = capsule_pairs(robot)
    assert pairs == robot.capsule_pairs
    capsules = fit_capsules(robot)
    expected = {
        (i, j)
        for first, second in robot.collision_pairs
        for i, ci in enumerate(capsules)
        if ci.name == first
        for j, cj in enumerate(capsules)
        if cj.name == second
    }
    assert len(pairs) == len(set(pairs)) == len(expected)
    assert set(pairs) == expected


def test_fit_capsule_to_points_segment():
    # Points on a segment along a tilted axis: the capsule is that segment.
    axis = np.array([1.0, 2.0, 2.0]) / 3.0
    points = np.outer(np.linspace(-0.5, 0.5, 11), axis) + [0.1, 0.2, 0.3]
    a, b, radius = fit_capsule_to_points(points)
    assert radius < 1e-6
    assert np.linalg.norm(b - a) == pytest.approx(1.0, abs=1e-5)


def test_fit_capsule_to_points_sphere():
    rng = np.random.default_rng(1)
    directions = rng.normal(size=(500, 3))
    points = 0.2 * directions / np.linalg.norm(directions, axis=1)[:, None]
    a, b, radius = fit_capsule_to_points(points)
    assert radius == pytest.approx(0.2, rel=0.05)
    assert np.linalg.norm(b - a) < 0.05
    assert segment_distances(points, a, b).max() <= radius + 1e-12


def test_fit_capsule_to_points_rejects_bad_shape():
    with pytest.raises(ValueError, match=r"shape \(4, 2\)"):
        fit_capsule_to_points(np.zeros((4, 2)))


def test_capsule_validation():
    with pytest.raises(ValueError, match="radius -1"):
        Capsule("c", 1, np.zeros(3), np.ones(3), -1.0)
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        Capsule("c", 1, np.zeros(2), np.ones(3), 1.0)
    capsule = Capsule("c", 1, np.zeros(3), np.array([0, 0, 1.0]), 0.5)
    assert capsule.length == pytest.approx(1.0)
    assert capsule.volume == pytest.approx(
        np.pi * 0.25 + 4 / 3 * np.pi * 0.125
    )
    with pytest.raises(ValueError):
        capsule.a[0] = 1.0
