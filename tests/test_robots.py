"""Tests of the robots catalog, loader and contact surfaces."""

import numpy as np
import pinocchio as pin
import pytest

import robots
from robots import (
    ContactSurface,
    RobotModel,
    UnknownPostureError,
    UnknownRobotError,
    UnknownSurfaceError,
    list_robots,
    load_robot,
    surface_placement,
)
from robots.catalog import get_description
from robots.loader import example_robot_data_share, flatten_posture

ROBOTS = list_robots()
FEET = ("left_foot", "right_foot")
HANDS = ("left_hand", "right_hand")
TOLERANCE = 1e-6  # [m], [rad]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot(request.param)


def test_all_sorted():
    assert robots.__all__ == sorted(robots.__all__)
    for name in robots.__all__:
        assert hasattr(robots, name)


def test_catalog_has_required_robots():
    assert ROBOTS == tuple(sorted(ROBOTS))
    assert {"talos", "g1"} <= set(ROBOTS)
    assert {"romeo", "icub"} & set(ROBOTS)


def test_share_directory_found_from_distribution():
    share = example_robot_data_share()
    assert (share / "example-robot-data" / "package.xml").is_file()


def test_load_is_cached(robot):
    assert load_robot(robot.name) is robot


def test_free_flyer(robot):
    model = robot.model
    assert model.nq == model.nv + 1
    assert model.joints[1].shortname() == "JointModelFreeFlyer"
    assert robot.urdf_relpath == get_description(robot.name).urdf_relpath


def test_talos_urdf_relpath():
    assert (
        load_robot("talos").urdf_relpath
        == "talos_data/robots/talos_reduced.urdf"
    )


def test_limits_shapes_and_free_flyer(robot):
    nq, nv = robot.model.nq, robot.model.nv
    assert robot.lower_limits.shape == (nq,)
    assert robot.upper_limits.shape == (nq,)
    assert robot.effort_limits.shape == (nv,)
    assert robot.actuated.shape == (nv,)
    assert robot.actuated.dtype == bool
    np.testing.assert_array_equal(robot.lower_limits[:3], -np.inf)
    np.testing.assert_array_equal(robot.upper_limits[:3], np.inf)
    np.testing.assert_array_equal(robot.lower_limits[3:7], -1.0)
    np.testing.assert_array_equal(robot.upper_limits[3:7], 1.0)
    np.testing.assert_array_equal(robot.effort_limits[:6], 0.0)
    assert not robot.actuated[:6].any()
    assert robot.actuated[6:].all()
    assert np.all(robot.effort_limits[6:] > 0.0)
    assert np.all(np.isfinite(robot.lower_limits[7:]))
    assert np.all(robot.lower_limits[7:] < robot.upper_limits[7:])


def test_arrays_are_read_only(robot):
    for array in (
        robot.lower_limits,
        robot.upper_limits,
        robot.effort_limits,
        robot.actuated,
        *robot.postures.values(),
    ):
        with pytest.raises(ValueError):
            array[0] = 0
    with pytest.raises(TypeError):
        robot.postures["other"] = robot.reference_posture()  # type: ignore


def test_romeo_effort_policy():
    romeo = load_robot("romeo")
    model = romeo.model
    # Fingers have effort limit 0 in the URDF: they are unlimited (inf).
    assert len(romeo.unlimited_effort_joints) == 24
    assert "LThumb1" in romeo.unlimited_effort_joints
    for joint_name in romeo.unlimited_effort_joints:
        joint = model.joints[model.getJointId(joint_name)]
        assert model.effortLimit[joint.idx_v] == 0.0
        assert romeo.effort_limits[joint.idx_v] == np.inf
    # Other joints keep their URDF value.
    knee = model.joints[model.getJointId("LKneePitch")]
    assert romeo.effort_limits[knee.idx_v] == pytest.approx(
        model.effortLimit[knee.idx_v]
    )
    assert np.isfinite(romeo.effort_limits[knee.idx_v])


def test_talos_has_finite_efforts():
    talos = load_robot("talos")
    assert talos.unlimited_effort_joints == ()
    assert np.all(np.isfinite(talos.effort_limits))


def test_reference_posture_within_limits(robot):
    q = robot.reference_posture()
    assert q.shape == (robot.model.nq,)
    assert np.all(q >= robot.lower_limits)
    assert np.all(q <= robot.upper_limits)
    assert np.linalg.norm(q[3:7]) == pytest.approx(1.0)


def test_reference_posture_is_a_writable_copy(robot):
    q = robot.reference_posture()
    q[0] += 1.0
    assert robot.postures["half_sitting"][0] != q[0]


@pytest.mark.parametrize("foot", FEET)
def test_reference_posture_soles_flat(robot, foot):
    q = robot.reference_posture("half_sitting")
    surface = robot.surface(foot)
    placement = surface_placement(robot, surface, q)
    assert abs(placement.translation[2]) < TOLERANCE
    np.testing.assert_allclose(
        placement.rotation[:, 2], [0.0, 0.0, 1.0], atol=TOLERANCE
    )
    corners = surface.world_points(placement)
    np.testing.assert_allclose(corners[:, 2], 0.0, atol=TOLERANCE)


def test_feet_are_apart_and_face_forward(robot):
    q = robot.reference_posture()
    left = surface_placement(robot, "left_foot", q)
    right = surface_placement(robot, "right_foot", q)
    assert left.translation[1] > right.translation[1] + 0.05
    for placement in (left, right):
        # Toes (surface x axis) point forward, along world +x.
        assert placement.rotation[0, 0] > 0.9


def test_romeo_half_sitting_raised_from_srdf():
    romeo = load_robot("romeo")
    # The SRDF puts the base at z = 0 (soles at z = -0.84 m).
    assert romeo.reference_posture()[2] == pytest.approx(0.84, abs=0.01)


def test_flatten_posture_recovers_tilted_base():
    talos = load_robot("talos")
    q = talos.reference_posture()
    tilted = q.copy()
    tilted[:7] = pin.SE3ToXYZQUAT(
        pin.SE3(pin.utils.rpyToMatrix(0.05, -0.1, 0.3), np.array([1, 2, 3]))
        * pin.XYZQUATToSE3(q[:7])
    )
    feet = (talos.surface("left_foot"), talos.surface("right_foot"))
    flat, residual = flatten_posture(talos.model, tilted, feet)
    assert residual < 1e-10
    placement = surface_placement(talos, "left_foot", flat)
    assert abs(placement.translation[2]) < TOLERANCE
    np.testing.assert_allclose(placement.rotation[:, 2], [0, 0, 1], atol=1e-9)
    # Joint angles are unchanged: only the base moved.
    np.testing.assert_allclose(flat[7:], q[7:], atol=1e-8)


def test_surfaces_names_and_points(robot):
    assert set(FEET + HANDS) <= set(robot.surfaces)
    for name in FEET:
        surface = robot.surface(name)
        assert isinstance(surface, ContactSurface)
        assert surface.kind == "surface"
        assert surface.points.shape == (4, 3)
        np.testing.assert_array_equal(surface.points[:, 2], 0.0)
        extent = np.ptp(surface.points[:, :2], axis=0)
        assert 0.1 < extent[0] < 0.35  # foot length [m]
        assert 0.04 < extent[1] < 0.2  # foot width [m]
        assert robot.model.existFrame(surface.frame)
    for name in HANDS:
        surface = robot.surface(name)
        assert surface.kind == "point"
        assert surface.points.shape == (1, 3)
        assert robot.model.existFrame(surface.frame)


def test_surface_points_read_only(robot):
    with pytest.raises(ValueError):
        robot.surface("left_foot").points[0, 0] = 1.0


def test_foot_corners_under_foot_geometry(robot):
    # Every foot vertex is above the sole plane, and the corners span the
    # footprint of the geometry.
    from robots.collision import hull_vertices

    q = robot.reference_posture()
    model = robot.model
    data = model.createData()
    geometry_data = pin.GeometryData(robot.collision_model)
    pin.updateGeometryPlacements(
        model, data, robot.collision_model, geometry_data, q
    )
    for name in FEET:
        surface = robot.surface(name)
        joint = model.frames[model.getFrameId(surface.frame)].parentJoint
        for k, geometry_object in enumerate(
            robot.collision_model.geometryObjects
        ):
            if geometry_object.parentJoint != joint:
                continue
            if hasattr(geometry_object.geometry, "radius"):  # g1 spheres
                placement = geometry_data.oMg[k]
                bottom = placement.translation[2] - (
                    geometry_object.geometry.radius
                )
                assert bottom == pytest.approx(0.0, abs=TOLERANCE)
                continue
            vertices = hull_vertices(geometry_object)
            placement = geometry_data.oMg[k]
            world = vertices @ placement.rotation.T + placement.translation
            assert world[:, 2].min() == pytest.approx(0.0, abs=TOLERANCE)


def test_hand_normal_points_back_along_forearm(robot):
    # The hand normal (z) points from the hand tip back towards the elbow.
    model = robot.model
    data = model.createData()
    q = robot.reference_posture()
    pin.framesForwardKinematics(model, data, q)
    for name in HANDS:
        surface = robot.surface(name)
        frame = model.frames[model.getFrameId(surface.frame)]
        elbow = model.parents[model.parents[model.parents[frame.parentJoint]]]
        placement = surface_placement(robot, surface, q)
        to_elbow = data.oMi[elbow].translation - placement.translation
        cosine = placement.rotation[:, 2] @ to_elbow / np.linalg.norm(to_elbow)
        assert cosine > 0.9


def test_contact_surface_validation():
    with pytest.raises(ValueError, match="kind 'plane'.*'point', 'surface'"):
        ContactSurface("x", "f", pin.SE3.Identity(), np.zeros((1, 3)), "plane")
    with pytest.raises(ValueError, match=r"shape \(2,\)"):
        ContactSurface("x", "f", pin.SE3.Identity(), np.zeros(2), "point")


def test_unknown_robot():
    with pytest.raises(UnknownRobotError) as info:
        load_robot("asimo")
    message = str(info.value)
    assert "'asimo'" in message
    for name in ROBOTS:
        assert repr(name) in message
    assert info.value.valid == ROBOTS
    assert isinstance(info.value, robots.RobotsError)


def test_unknown_posture(robot):
    with pytest.raises(UnknownPostureError) as info:
        robot.reference_posture("lotus")
    assert "'lotus'" in str(info.value)
    assert "'half_sitting'" in str(info.value)


def test_unknown_surface(robot):
    with pytest.raises(UnknownSurfaceError) as info:
        robot.surface("left_elbow")
    message = str(info.value)
    assert "'left_elbow'" in message
    for name in robot.surfaces:
        assert repr(name) in message


@pytest.mark.parametrize("name", ["talos", "g1"])
def test_visual_model_is_lazy_and_surfaces_match_full_geometry(name):
    """Loading builds no full visual model; surfaces equal a full build.

    g1's rubber hand has no collision geometry: its palm falls back to the
    visual meshes, which the loader reads for a few links only.
    """
    import pickle

    from robots.loader import REFERENCE_POSTURE, _build, resolve_files
    from robots.surfaces import hand_surface, planar_surface

    description = get_description(name)
    robot = _build(description, resolve_files(description))
    assert not robot.visual.loaded
    # Independent route: every visual mesh, as pin.buildModelsFromUrdf
    # loads them, measured by the same surface functions.
    files = resolve_files(description)
    model, _, full = pin.buildModelsFromUrdf(
        str(files.urdf),
        package_dirs=[str(d) for d in files.package_dirs],
        root_joint=pin.JointModelFreeFlyer(),
    )
    assert robot.visual_model is robot.visual_model
    assert robot.visual.loaded
    assert len(robot.visual_model.geometryObjects) == len(full.geometryObjects)
    from robots.collada import correct_up_axes

    correct_up_axes(
        full, {model.getBodyId(link) for link in description.ignore_up_axis}
    )
    for hand in description.hands:
        expected = hand_surface(
            model, full, hand.name, hand.frame, hand.distal_axis
        )
        assert np.allclose(
            robot.surfaces[hand.name].offset.homogeneous,
            expected.offset.homogeneous,
            atol=1e-12,
        )
    for face in description.faces:
        expected = planar_surface(
            model,
            robot.collision_model,
            face.name,
            face.frame,
            face.outward_axis,
            face.length_axis,
            face.size,
            descendants=face.descendants,
            region=face.region,
            q=robot.postures[REFERENCE_POSTURE],
            fallback_model=full,
        )
        actual = robot.surfaces[face.name]
        assert np.allclose(actual.points, expected.points, atol=1e-12)
        assert np.allclose(
            actual.offset.homogeneous,
            expected.offset.homogeneous,
            atol=1e-12,
        )
    copy = pickle.loads(pickle.dumps(robot.visual))
    assert copy.loaded
