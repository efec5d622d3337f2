"""Links in contact touch their supports but do not sink into them.

A contact link (and the links just below it) may touch the obstacles
supporting its contact; the touch rows of
:func:`posegen.constraints.collision.touch_pairs` keep it on or above
their support surfaces, to within
:data:`posegen.environment.TOUCH_ALLOWANCE`. Checked here by routes that
do not use the NLP's values: coal on the collision hulls (the mesh check
of :func:`posegen.verify.verify_posture` and a direct measurement), and
NumPy for the rows' geometry. Before the touch rows, talos's fingertips
ended 15-47 mm inside a table, the floor or a bar under a point hand.

Also: a face's supporting plane supports all the geometry of its link
in both models (collision and the fallback visual), and a g1 palm lies
flat on a table at 0.8 m.
"""

import dataclasses
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from posegen import (
    ContactTarget,
    InvalidInputError,
    StructureMismatchError,
    parse_scenario,
    solve_posture,
)
from posegen.bodies import body_set, touch_rows
from posegen.constraints import EnvironmentCollision
from posegen.constraints.collision import TouchPair, touch_pairs
from posegen.environment import (
    TOUCH_ALLOWANCE,
    Bar,
    Environment,
    HalfSpace,
    support_surface_distance,
)
from posegen.kinematics import symbolic_kinematics
from posegen.meshes import geometry_obstacle_distances, hull_world_points
from posegen.verify import verify_posture
from robots import load_robot, surface_placement
from robots.surfaces import (
    _extent_vertices,
    descendant_joints,
    planar_surface,
)

FLOOR = {
    "type": "plane",
    "name": "floor",
    "point": [0, 0, 0],
    "normal": [0, 0, 1],
}
FEET = [
    {"surface": "left_foot", "position": [0, 0.1, 0], "friction": 0.7},
    {"surface": "right_foot", "position": [0, -0.1, 0], "friction": 0.7},
]


def _table(x: float, y: float, height: float, *, depth: float) -> dict:
    """A 0.6 m wide table box on the floor, centred at (x, y) [m]."""
    return {
        "type": "box",
        "name": "table",
        "center": [x, y, height / 2],
        "size": [depth, 0.6, height],
    }


#: Measured penetration (coal, hulls) of the verified postures is at
#: most TOUCH_ALLOWANCE (0.99 mm on the table, 0.77 mm on the floor, 0.1
#: mm on the bar); this bounds it with rounding.
PENETRATION_BOUND = TOUCH_ALLOWANCE + 2e-4


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


DOCUMENTS = {
    d["name"]: d
    for d in json.loads(
        (
            Path(__file__).parent / "data" / "talos_user_scenarios.json"
        ).read_text()
    )
}


def _deepest(solution, obstacle: str) -> float:
    """Deepest penetration [m] of any collision hull into an obstacle."""
    problem = solution.problem
    distances = geometry_obstacle_distances(
        problem.robot, problem.environment, solution.q
    )
    column = problem.environment.names().index(obstacle)
    return float(max(0.0, -distances[:, column].min()))


def test_point_hand_on_the_floor_touches_without_sinking():
    """talos crouching, a point hand on the floor of the default
    environment (its fingertips ended 16.3 mm in it): touching, verified.
    The point hands on a table and on a bar are user scenarios
    (tests/test_user_scenarios.py)."""
    document = {
        "robot": "talos",
        "collisions": True,
        "contacts": [
            *FEET,
            {
                "surface": "right_hand",
                "position": [0.4, -0.3, 0.0],
                "friction": 0.6,
            },
        ],
    }
    solution = solve_posture(parse_scenario(document).build(robust=False))
    report = verify_posture(solution)
    assert report.ok, report.summary()
    assert _deepest(solution, "floor") <= PENETRATION_BOUND
    assert (
        report["environment penetration"]
        .where[0]
        .startswith("gripper_right_fingertip")
    )


def test_bar_touches_share_one_plane_per_hand_from_the_tangent_plane():
    """Two point hands on a bar: one separating plane per hand, started
    at the contact's tangent plane (the bar's top, z = 1.045 m)."""
    problem = parse_scenario(DOCUMENTS["point_hands_bar"]).build(robust=False)
    (block,) = [
        b
        for b in problem.constraint_blocks
        if isinstance(b, EnvironmentCollision)
    ]
    groups = block.bar_touches(problem.environment)
    assert sorted(groups) == [(2, 1), (3, 1)]
    start = block.initial_values(problem, problem.reference)
    assert start[-8:] == pytest.approx([0, 0, 1, 1.045] * 2, abs=1e-12)
    labels = [label for label in problem.labels if "bar touch side" in label]
    assert len(labels) == 4  # the two ends of the bar, per hand


@pytest.mark.parametrize("robot_name", ["talos", "romeo", "g1"])
def test_point_contact_touching_is_feasible_at_the_reference(robot_name):
    """The point of a catalog point hand lies on the plane supporting its
    hand's hulls, fingers included, along the surface normal: with the
    surface frame on a table top, no hull of the hand or of a finger is
    below it (hull vertices placed by Pinocchio, independent of the
    polytopes), so touching with the allowance is feasible. romeo's
    fingers used to reach 11.8 mm past its point, and a point hand on a
    table was infeasible."""
    robot = load_robot(robot_name)
    model = robot.model
    for name in ("left_hand", "right_hand"):
        surface = robot.surface(name)
        q = robot.reference_posture()
        placement = surface_placement(robot, surface, q)
        # Put the hand's point on a table top, surface z axis up.
        frame_up = pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.8]))
        shift = frame_up * placement.inverse()
        table = HalfSpace("table", [0, 0, 0.8], [0, 0, 1])
        hand_joint = model.frames[model.getFrameId(surface.frame)].parentJoint
        hand_joints = descendant_joints(model, hand_joint)
        lowest = np.inf
        for joint, points in hull_world_points(robot, q):
            if joint not in hand_joints:
                continue
            world = points @ shift.rotation.T + shift.translation
            lowest = min(lowest, float(table.signed_distance(world).min()))
        assert lowest >= -1e-9, (name, lowest)
        if robot_name == "g1":
            # The rubber hand has no collision hull: its visual mesh sets
            # the point, 0.13 m past the wrist's hull.
            assert lowest > 0.1
            continue
        assert lowest <= 1e-6, (name, lowest)
        target = ContactTarget(surface, frame_up, 0.6)
        (pair, *_) = touch_pairs(
            robot,
            [target],
            Environment((table,)),
            body_set(robot, "polytopes"),
        )
        assert pair.allowance == pytest.approx(TOUCH_ALLOWANCE, abs=1e-9)


@pytest.mark.parametrize("height", [0.6, 1.0])
@pytest.mark.parametrize("robust", [False, True], ids=["static", "robust"])
def test_romeo_point_hand_on_a_table_solves_and_verifies(height, robust):
    """romeo, feet on the floor and a point hand on a table 0.6 or 1.0 m
    high: used to end Infeasible_Problem_Detected (its fingers reached
    past the hand point). Verified on the meshes by coal and by a
    separate SOCP; no finger hull vertex is below the table top."""
    document = {
        "name": f"romeo_point_hand_table_{height}",
        "robot": "romeo",
        "collisions": True,
        "robust": {"lozenge": 1.0},
        "contacts": [
            *FEET,
            {
                "surface": "right_hand",
                "position": [0.35, -0.25, height],
                "friction": 0.6,
            },
        ],
        "environment": [
            FLOOR,
            _table(0.5, -0.25, height, depth=0.5),
        ],
    }
    solution = solve_posture(parse_scenario(document).build(robust=robust))
    report = verify_posture(solution)
    assert report.ok, report.summary()
    assert report["environment penetration"].value <= PENETRATION_BOUND
    robot = solution.problem.robot
    model = robot.model
    frame = robot.surface("right_hand").frame
    hand_joints = descendant_joints(
        model, model.frames[model.getFrameId(frame)].parentJoint
    )
    heights = [
        points[:, 2].min()
        for joint, points in hull_world_points(robot, solution.q)
        if joint in hand_joints
    ]
    assert min(heights) >= height - PENETRATION_BOUND


def test_fixed_contacts_get_no_touch_rows_and_capsules_none(talos):
    """Feet (fixed placement): their heights are fixed, no rows; capsule
    bodies exceed the hulls too much to touch: no rows either."""
    q = talos.reference_posture()
    feet = [
        ContactTarget(talos.surface(f), surface_placement(talos, f, q), 0.7)
        for f in ("left_foot", "right_foot")
    ]
    floor = Environment((HalfSpace("floor", [0, 0, 0], [0, 0, 1]),))
    assert touch_pairs(talos, feet, floor) == []
    hand = talos.surface("right_hand")
    point = ContactTarget(hand, pin.SE3(np.eye(3), np.zeros(3)), 0.6)
    assert (
        touch_pairs(talos, [point], floor, body_set(talos, "capsules")) == []
    )
    assert touch_pairs(talos, [point], floor) != []


def test_touch_rows_are_the_support_distances_of_the_vertices(talos):
    """At random configurations, the NLP's touch rows equal the support
    distances of the touch vertices computed with Pinocchio and NumPy
    (:func:`support_surface_distance`), for a table face and a floor."""
    problem = parse_scenario(DOCUMENTS["point_hand_table075"]).build(
        robust=False
    )
    rows = [
        i for i, label in enumerate(problem.labels) if "touch vertex" in label
    ]
    assert rows
    (block,) = [
        b
        for b in problem.constraint_blocks
        if isinstance(b, EnvironmentCollision)
    ]
    rng = np.random.default_rng(3)
    model = talos.model
    data = model.createData()
    for _ in range(3):
        q = pin.randomConfiguration(model)
        q[:3] = rng.normal(scale=0.3, size=3)
        values = problem.constraint_values(problem.initial_guess(q))[rows]
        pin.forwardKinematics(model, data, q)
        expected = []
        for touch in block.touches:
            placement = data.oMi[touch.joint]
            world = (
                touch.vertices @ placement.rotation.T + placement.translation
            )
            obstacle = problem.environment.obstacles[touch.obstacle]
            expected.append(
                support_surface_distance(obstacle, touch.face, world)
            )
        assert values == pytest.approx(np.concatenate(expected), abs=1e-9)


def test_touch_vertices_contain_the_hull_and_are_tight(talos):
    """A touch polytope contains its body's hull (every hull vertex is in
    the cut polytope, scipy) and its lowest point along the contact
    normal is the hull's."""
    from scipy.spatial import Delaunay

    bodies = body_set(talos, "polytopes")
    model = talos.model
    hand = talos.surface("right_hand")
    frame = model.frames[model.getFrameId(hand.frame)]
    # The surface normal in the hand's joint frame.
    direction = frame.placement.rotation @ hand.offset.rotation[:, 2]
    q = talos.reference_posture()
    hulls = hull_world_points(talos, q)
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    checked = 0
    for k, body in enumerate(bodies.bodies):
        if not body.name.startswith("gripper_right_fingertip"):
            continue
        vertices = bodies.touch_vertices(k, direction)
        joint, world = hulls[int(body.geometry)]
        placement = data.oMi[joint]
        local = (world - placement.translation) @ placement.rotation
        assert np.all(Delaunay(vertices).find_simplex(local, tol=1e-9) >= 0)
        assert (vertices @ direction).min() == pytest.approx(
            (local @ direction).min(), abs=1e-9
        )
        # The body's own polytope reaches lower along the normal.
        assert (np.asarray(body.vertices) @ direction).min() < (
            local @ direction
        ).min() - 1e-4
        checked += 1
    assert checked == 3


def test_bad_touch_inputs_raise(talos):
    hand = talos.surface("right_hand")
    point = ContactTarget(hand, pin.SE3(np.eye(3), np.zeros(3)), 0.6)
    floor = Environment((HalfSpace("floor", [0, 0, 0], [0, 0, 1]),))
    with pytest.raises(InvalidInputError, match="touch_allowance.*>= 0"):
        touch_pairs(talos, [point], floor, allowance=-1e-3)
    with pytest.raises(InvalidInputError, match="allowance.*>= 0"):
        TouchPair(0, 0, 0, float("nan"), 0, "x", "j", np.zeros((4, 3)))
    with pytest.raises(InvalidInputError, match="no touch rows.*capsules"):
        body_set(talos, "capsules").touch_vertices(0, np.array([0, 0, 1.0]))
    bar = Bar("bar", [0, 0, 0], [1, 0, 0], 0.02)
    kin = symbolic_kinematics(talos.model)
    with pytest.raises(InvalidInputError, match="separating plane"):
        touch_rows(kin, 1, np.zeros((4, 3)), bar, None, 1e-3, "x")


def _surface_z(robot, surface, q, points):
    placement = surface_placement(robot, surface, q)
    return (np.asarray(points) - placement.translation) @ placement.rotation[
        :, 2
    ]


def _face_geometry_heights(robot, surface, frame, descendants, q):
    """Heights [m] above a face's plane of every collision hull on the
    link's joint (and below, with descendants) and of the link's visual
    geometry, placed by Pinocchio."""
    model = robot.model
    frame_id = model.getFrameId(frame)
    joint = model.frames[frame_id].parentJoint
    joints = {joint}
    if descendants:
        joints |= {
            j
            for j in range(1, model.njoints)
            if joint in list(model.supports[j])
        }
    heights = []
    for parent, points in hull_world_points(robot, q):
        if parent in joints:
            heights.append(_surface_z(robot, surface, q, points).min())
    visual = robot.visual_model
    data = model.createData()
    geometry_data = pin.GeometryData(visual)
    pin.updateGeometryPlacements(model, data, visual, geometry_data, q)
    for k, geometry in enumerate(visual.geometryObjects):
        if geometry.parentFrame != frame_id:
            continue
        placement = geometry_data.oMg[k]
        points = (
            _extent_vertices(geometry) @ placement.rotation.T
            + placement.translation
        )
        heights.append(_surface_z(robot, surface, q, points).min())
    return np.array(heights)


@pytest.mark.parametrize("name", ["talos", "g1", "romeo"])
def test_catalog_faces_support_all_their_geometry(name):
    """No collision hull on a face's joint, and no visual geometry of its
    frame, lies below the face's plane at the reference posture."""
    robot = load_robot(name)
    q = robot.reference_posture()
    description = robot.description
    for face in description.palms + description.forearms + description.knees:
        surface = robot.surface(face.name)
        heights = _face_geometry_heights(
            robot, surface, face.frame, face.descendants, q
        )
        assert heights.min() >= -1e-9, face.name


def test_face_plane_supports_the_collision_hull_beside_a_visual_hand():
    """g1's rubber hand has visual geometry only; the wrist hull on its
    joint reaches 8.3 mm beyond it on the back of the hand (+y). A face
    there rests on the wrist: its plane supports the hull too (measured
    on the visual hand alone, the hull would be 8.3 mm below it)."""
    robot = load_robot("g1")
    q = robot.reference_posture()
    surface = planar_surface(
        robot.model,
        robot.collision_model,
        "left_back",
        "left_rubber_hand",
        (0.0, 1.0, 0.0),
        (1.0, 0.0, 0.0),
        (0.04, 0.03),
        q=q,
        fallback_model=robot.visual_model,
        max_gap=0.012,
    )
    heights = _face_geometry_heights(
        robot, surface, "left_rubber_hand", False, q
    )
    assert heights.min() >= -1e-9
    # The rubber hand is 8.3 mm above the plane the wrist supports: the
    # footprint (max_gap 12 mm) is on the hand, whose nearest point is
    # that far.
    assert heights.max() > 0.008


@pytest.mark.parametrize("robust", [False, True], ids=["static", "robust"])
def test_g1_palm_flat_on_a_table(robust):
    """g1's palm flat on a table top at 0.8 m, the table reaching under
    the wrist, solved and verified (coal on the meshes, separate SOCP)."""
    document = {
        "name": "g1_palm_table",
        "robot": "g1",
        "reference_posture": "half_sitting",
        "contacts": [
            {
                "surface": "left_foot",
                "position": [0, 0.12, 0],
                "friction": 0.7,
            },
            {
                "surface": "right_foot",
                "position": [0, -0.12, 0],
                "friction": 0.7,
            },
            {
                "surface": "right_palm",
                "position": [0.38, -0.2, 0.8],
                "rpy": [0, 0, 0],
                "friction": 0.6,
                "kind": "normal",
            },
        ],
        "environment": [
            FLOOR,
            _table(0.55, -0.2, 0.8, depth=0.6),
        ],
        "robust": {"lozenge": 1.0},
        "collisions": True,
    }
    solution = solve_posture(parse_scenario(document).build(robust=robust))
    report = verify_posture(solution)
    assert report.ok, report.summary()
    assert report["contact orientation"].value <= 1e-4
    assert _deepest(solution, "table") <= 1e-4


def test_with_parameters_detects_a_contact_moved_to_another_face():
    """A point hand on a table's top face: moving it along the top keeps
    the NLP (same touch rows); moving it onto the table's front face
    changes the face its touch rows keep the fingers above, which needs
    another NLP: a named error, not stale rows."""
    document = {
        "name": "hand_on_table",
        "robot": "talos",
        "contacts": [
            *FEET,
            {
                "surface": "right_hand",
                "position": [0.45, -0.25, 0.75],
                "friction": 0.6,
            },
        ],
        "environment": [
            FLOOR,
            _table(0.6, -0.25, 0.75, depth=0.3),
        ],
    }
    problem = parse_scenario(document).build(robust=False)
    *feet, hand = problem.targets
    along = dataclasses.replace(
        hand,
        placement=pin.SE3(
            hand.placement.rotation,
            hand.placement.translation + np.array([0.05, 0.0, 0.0]),
        ),
    )
    moved = problem.with_parameters(targets=[*feet, along])
    assert moved._functions is problem._functions
    # The front face x = 0.45 m, its normal -x: the surface z axis
    # (into the hand) along -x.
    front = dataclasses.replace(
        hand,
        placement=pin.SE3(
            pin.rpy.rpyToMatrix(0.0, -np.pi / 2, 0.0),
            np.array([0.45, -0.25, 0.5]),
        ),
    )
    assert front.normal == pytest.approx([-1.0, 0.0, 0.0], abs=1e-12)
    with pytest.raises(StructureMismatchError, match="another face"):
        problem.with_parameters(targets=[*feet, front])
