"""Tests of the planar contact faces (palms, forearms, knees) and of
user-defined surfaces (:mod:`robots.surfaces`)."""

import coal
import numpy as np
import pinocchio as pin
import pytest

from robots import (
    ContactSurface,
    InvalidSurfaceError,
    RobotModel,
    RobotsError,
    UnknownFrameError,
    UnsupportedGeometryError,
    custom_surface,
    list_robots,
    load_robot,
    planar_surface,
    surface_placement,
)
from robots.catalog import get_description
from robots.collision import hull_geometry, hull_vertices

ROBOTS = list_robots()
PALMS = ("left_palm", "right_palm")
FOREARMS = ("left_forearm", "right_forearm")
KNEES = ("left_knee", "right_knee")
FACES = PALMS + FOREARMS + KNEES
SUPPORT_TOLERANCE = 1e-6  # [m]
MAX_GAP = 5e-3  # [m], points to hull
GJK_TOLERANCE = 1e-6  # [m]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> RobotModel:
    return load_robot(request.param)


def _subtree(model: pin.Model, frame_id: int) -> set[int]:
    """Frames whose parentFrame chain reaches frame_id (independent)."""
    frames = set()
    for index in range(len(model.frames)):
        current = index
        for _ in range(len(model.frames)):
            if current == frame_id:
                frames.add(index)
                break
            if current == 0:
                break
            current = model.frames[current].parentFrame
    return frames


def _face_geometry(robot: RobotModel, name: str):
    """Geometry model and objects a face must support, per the catalog."""
    spec = {f.name: f for f in get_description(robot.name).faces}[name]
    model = robot.model
    frame_id = model.getFrameId(spec.frame)
    frames = _subtree(model, frame_id) if spec.descendants else {frame_id}
    for geometry_model in (robot.collision_model, robot.visual_model):
        indices = [
            k
            for k, g in enumerate(geometry_model.geometryObjects)
            if g.parentFrame in frames
        ]
        if indices:
            return spec, geometry_model, indices
    raise AssertionError(f"no geometry for {name}")


def _world_hulls(robot: RobotModel, name: str, q: np.ndarray):
    """World hull vertices and coal hulls with placements of a face."""
    spec, geometry_model, indices = _face_geometry(robot, name)
    data = robot.model.createData()
    geometry_data = pin.GeometryData(geometry_model)
    pin.updateGeometryPlacements(
        robot.model, data, geometry_model, geometry_data, q
    )
    result = []
    for k in indices:
        geometry_object = geometry_model.geometryObjects[k]
        placement = geometry_data.oMg[k]
        vertices = hull_vertices(geometry_object)
        world = vertices @ placement.rotation.T + placement.translation
        result.append((world, hull_geometry(geometry_object), placement))
    return spec, result


def test_catalog_faces(robot):
    description = get_description(robot.name)
    names = [face.name for face in description.faces]
    assert sorted(names) == sorted(FACES)
    for name in FACES:
        surface = robot.surface(name)
        assert isinstance(surface, ContactSurface)
        assert surface.kind == "surface"
        assert surface.points.shape == (4, 3)
        np.testing.assert_array_equal(surface.points[:, 2], 0.0)
        # Counter-clockwise rectangle seen from +z, centred on the origin.
        edges = np.roll(surface.points, -1, axis=0) - surface.points
        cross = np.cross(edges, np.roll(edges, -1, axis=0))[:, 2]
        assert np.all(cross > 0.0)
        np.testing.assert_allclose(
            surface.points.mean(axis=0), 0.0, atol=1e-12
        )
        extent = np.ptp(surface.points[:, :2], axis=0)
        assert np.all(extent >= 0.005), (name, extent)  # [m]
        spec = {f.name: f for f in description.faces}[name]
        assert np.all(extent <= np.asarray(spec.size) + 1e-12)


@pytest.mark.parametrize("name", FACES)
def test_plane_supports_hulls_at_reference(robot, name):
    q = robot.reference_posture()
    placement = surface_placement(robot, name, q)
    _, hulls = _world_hulls(robot, name, q)
    heights = np.concatenate(
        [
            (world - placement.translation) @ placement.rotation[:, 2]
            for world, _, _ in hulls
        ]
    )
    # Every vertex of the link (and fingers) is on the robot's side...
    assert heights.min() >= -SUPPORT_TOLERANCE
    # ... and the plane touches the hull: it is a supporting plane.
    assert heights.min() <= SUPPORT_TOLERANCE


@pytest.mark.parametrize("name", FACES)
def test_points_are_close_to_hull(robot, name):
    q = robot.reference_posture()
    surface = robot.surface(name)
    placement = surface_placement(robot, surface, q)
    _, hulls = _world_hulls(robot, name, q)
    request = coal.DistanceRequest()
    request.gjk_tolerance = 1e-9
    probe = coal.Sphere(1e-9)
    for point in surface.world_points(placement):
        distances = []
        for _, geometry, geometry_placement in hulls:
            result = coal.DistanceResult()
            distances.append(
                coal.distance(
                    geometry,
                    coal.Transform3s(
                        geometry_placement.rotation,
                        geometry_placement.translation,
                    ),
                    probe,
                    coal.Transform3s(np.eye(3), point),
                    request,
                    result,
                )
            )
        assert min(distances) <= MAX_GAP + GJK_TOLERANCE, (name, distances)


def _outward(robot: RobotModel, name: str, q: np.ndarray) -> np.ndarray:
    """Outward face normal (minus the surface z axis) in the world."""
    return -surface_placement(robot, name, q).rotation[:, 2]


@pytest.mark.parametrize("robot_name", ["talos", "g1"])
def test_palms_face_the_thighs(robot_name):
    # With the arms hanging at the reference posture, the palms face the
    # body: the left palm looks towards -y, the right one towards +y.
    robot = load_robot(robot_name)
    q = robot.reference_posture()
    assert _outward(robot, "left_palm", q)[1] < -0.9
    assert _outward(robot, "right_palm", q)[1] > 0.9
    for name in PALMS:
        # The palm is beside the body, not in front of or behind it.
        assert abs(surface_placement(robot, name, q).translation[1]) > 0.1


def test_romeo_palms_face_backwards():
    # romeo's half_sitting pronates the hands: the palms look backwards
    # (and down), the fingers and thumb curl that way.
    robot = load_robot("romeo")
    q = robot.reference_posture()
    for name in PALMS:
        outward = _outward(robot, name, q)
        assert outward[0] < -0.5
        assert outward[2] < 0.0


def test_forearm_faces_the_palm_side(robot):
    # At zero joint angles (wrist straight) the forearm face looks the same
    # way as the palm: it is the underside when leaning palms down.
    q = pin.neutral(robot.model)
    for palm, forearm in zip(PALMS, FOREARMS, strict=True):
        cosine = _outward(robot, palm, q) @ _outward(robot, forearm, q)
        assert cosine > 0.99, (palm, forearm, cosine)


def test_forearm_face_runs_along_forearm(robot):
    # The rectangle's length (surface x) is along the forearm, from the
    # elbow side to the wrist side, and the face is orthogonal to it.
    model = robot.model
    data = model.createData()
    q = robot.reference_posture()
    pin.framesForwardKinematics(model, data, q)
    for forearm, hand in zip(
        FOREARMS, ("left_hand", "right_hand"), strict=True
    ):
        placement = surface_placement(robot, forearm, q)
        hand_point = surface_placement(robot, hand, q).translation
        joint = model.frames[
            model.getFrameId(robot.surface(forearm).frame)
        ].parentJoint
        axis = hand_point - data.oMi[model.parents[joint]].translation
        axis /= np.linalg.norm(axis)
        assert abs(placement.rotation[:, 2] @ axis) < 0.5
        assert placement.rotation[:, 0] @ axis > 0.8


def test_knees_point_backwards_below_the_knee(robot):
    model = robot.model
    data = model.createData()
    q = robot.reference_posture()
    pin.framesForwardKinematics(model, data, q)
    for name in KNEES:
        surface = robot.surface(name)
        placement = surface_placement(robot, surface, q)
        # Normal into the shin: backwards (-x world), bent knees tilt it up.
        assert placement.rotation[0, 2] < -0.8
        assert placement.rotation[2, 2] > 0.0
        # Just below the knee joint, in front of it.
        knee = data.oMi[
            model.frames[model.getFrameId(surface.frame)].parentJoint
        ].translation
        below = knee[2] - surface.world_points(placement)[:, 2]
        assert np.all(below > 0.0) and np.all(below < 0.15)
        assert placement.translation[0] > knee[0]


def test_left_and_right_faces_are_mirrored(robot):
    q = robot.reference_posture()
    mirror = np.diag([1.0, -1.0, 1.0])
    for left, right in (PALMS, FOREARMS, KNEES):
        left_surface = robot.surface(left)
        right_surface = robot.surface(right)
        np.testing.assert_allclose(
            np.ptp(left_surface.points, axis=0),
            np.ptp(right_surface.points, axis=0),
            atol=2e-3,
        )
        if robot.name == "romeo" and left == "left_palm":
            continue  # romeo's half_sitting wrists are not mirrored
        np.testing.assert_allclose(
            mirror @ _outward(robot, left, q),
            _outward(robot, right, q),
            atol=0.05,
        )


# --- planar_surface -------------------------------------------------------


@pytest.fixture(scope="module")
def talos() -> RobotModel:
    return load_robot("talos")


def test_planar_surface_size_and_region(talos):
    q = talos.reference_posture()
    small = planar_surface(
        talos.model,
        talos.collision_model,
        "shin",
        "leg_left_4_link",
        (1.0, 0.0, 0.0),
        (0.0, 0.0, -1.0),
        (0.02, 0.01),
        region=(0.0, 0.12),
        q=q,
    )
    np.testing.assert_allclose(
        np.ptp(small.points[:, :2], axis=0), [0.02, 0.01]
    )
    # Same plane as the catalog knee (same normal, the whole shin).
    knee = talos.surface("left_knee")
    np.testing.assert_allclose(
        small.offset.rotation, knee.offset.rotation, atol=1e-12
    )
    normal = knee.offset.rotation[:, 2]
    assert small.offset.translation @ normal == pytest.approx(
        knee.offset.translation @ normal, abs=1e-12
    )


def test_planar_surface_errors(talos):
    model, collision = talos.model, talos.collision_model
    args = (model, collision, "shin", "leg_left_4_link")
    with pytest.raises(InvalidSurfaceError, match="length_axis.*parallel"):
        planar_surface(*args, (1, 0, 0), (-2, 0, 0), (0.02, 0.01))
    with pytest.raises(InvalidSurfaceError, match="outward_axis"):
        planar_surface(*args, (0, 0, 0), (0, 0, 1), (0.02, 0.01))
    with pytest.raises(InvalidSurfaceError, match=r"size \(0.02, -0.01\)"):
        planar_surface(*args, (1, 0, 0), (0, 0, 1), (0.02, -0.01))
    with pytest.raises(InvalidSurfaceError, match=r"region \(2.0, 3.0\)"):
        planar_surface(
            *args, (1, 0, 0), (0, 0, -1), (0.02, 0.01), region=(2.0, 3.0)
        )
    with pytest.raises(InvalidSurfaceError, match=r"region \(0.1, 0.0\)"):
        planar_surface(
            *args, (1, 0, 0), (0, 0, -1), (0.02, 0.01), region=(0.1, 0.0)
        )
    with pytest.raises(UnknownFrameError, match="'shin_link'"):
        planar_surface(
            model, collision, "x", "shin_link", (1, 0, 0), (0, 0, 1), (1, 1)
        )
    # A frame without geometry, and no fallback model.
    with pytest.raises(UnsupportedGeometryError, match="'imu_link'"):
        planar_surface(
            model, collision, "x", "imu_link", (1, 0, 0), (0, 0, 1), (1, 1)
        )


# --- custom_surface -------------------------------------------------------

SQUARE = [
    [-0.01, -0.01, 0],
    [0.01, -0.01, 0],
    [0.01, 0.01, 0],
    [-0.01, 0.01, 0],
]


def test_custom_surface(talos):
    surface = custom_surface(
        talos,
        "pad",
        "gripper_left_base_link",
        position=[0.0, 0.0, -0.15],
        rpy=[np.pi, 0.0, 0.5],
        points=np.array(SQUARE) + [0.0, 0.0, 1e-10],
    )
    assert surface.kind == "surface"
    assert surface.frame == "gripper_left_base_link"
    np.testing.assert_array_equal(surface.points[:, 2], 0.0)
    np.testing.assert_allclose(
        surface.offset.rotation, pin.utils.rpyToMatrix(np.pi, 0.0, 0.5)
    )
    np.testing.assert_allclose(surface.offset.translation, [0, 0, -0.15])
    # Accepts a bare Pinocchio model and a single point.
    point = custom_surface(
        talos.model,
        "tip",
        "gripper_left_base_link",
        [0, 0, 0],
        [0, 0, 0],
        [0, 0, 0],
        kind="point",
    )
    assert point.points.shape == (1, 3)
    placement = surface_placement(talos, surface, talos.reference_posture())
    assert placement.rotation.shape == (3, 3)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"position": [0, np.nan, 0]}, r"invalid position \[0.0, nan, 0.0\]"),
        ({"position": [0, 0]}, r"invalid position \[0.0, 0.0\]"),
        ({"rpy": [0, 0, np.inf]}, r"invalid rpy \[0.0, 0.0, inf\]"),
        ({"points": np.zeros((2, 2))}, r"invalid points shape \(2, 2\)"),
        ({"points": np.zeros((0, 3))}, r"invalid points shape \(0, 3\)"),
        ({"points": [[0, 0, np.nan]]}, r"invalid points \[\[0.0, 0.0, nan"),
        ({"points": [[0, 0, 0], [0, 0, 1e-6]]}, r"invalid point 1 z 1e-06"),
        ({"kind": "patch"}, r"invalid kind 'patch'.*'point', 'surface'"),
        ({"name": ""}, r"invalid name ''"),
    ],
)
def test_custom_surface_errors(talos, kwargs, match):
    arguments = {
        "name": "pad",
        "frame": "gripper_left_base_link",
        "position": [0, 0, 0],
        "rpy": [0, 0, 0],
        "points": SQUARE,
    }
    arguments.update(kwargs)
    with pytest.raises(InvalidSurfaceError, match=match) as info:
        custom_surface(talos, **arguments)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, RobotsError)


def test_custom_surface_unknown_frame(talos):
    with pytest.raises(UnknownFrameError) as info:
        custom_surface(talos, "pad", "palm_link", [0, 0, 0], [0, 0, 0], SQUARE)
    message = str(info.value)
    assert "'palm_link'" in message
    assert "'gripper_left_base_link'" in message


def test_contact_surface_rejects_non_finite_points():
    with pytest.raises(InvalidSurfaceError, match="points.*finite numbers"):
        ContactSurface(
            "x", "f", pin.SE3.Identity(), [[0.0, np.inf, 0.0]], "point"
        )
