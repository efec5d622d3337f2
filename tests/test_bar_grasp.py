"""Bilateral bar grasps: the grasp surface, its stance and a solved posture.

talos's ``left_grasp`` / ``right_grasp`` (:func:`robots.grasp_surface`)
put the contact points where the gripper's hulls touch a 4.5 cm bar, each
with the bar's radial normal there. The checks here are independent of
the builder and of the NLP: coal distances from spheres at the points
and from the bar to every hull, the stance handed to
:mod:`robust_region` compared with the geometry of the bar, and the
shipped ``talos_bar_grasp`` scenario solved static and robust, then
checked by :func:`posegen.verify.verify_posture` (Pinocchio, coal on the
meshes, a separate equilibrium SOCP with the same radial normals).
"""

import json

import coal
import numpy as np
import pinocchio as pin
import pytest

from posegen import (
    ContactTarget,
    InvalidInputError,
    ScenarioError,
    load_scenario,
    parse_scenario,
    solve_posture,
)
from posegen.contacts import contact_stance
from posegen.environment import Bar
from posegen.meshes import geometry_placements, obstacle_distance
from posegen.scenarios import scenario_path
from posegen.verify import verify_posture
from robots import (
    InvalidSurfaceError,
    custom_surface,
    grasp_surface,
    load_robot,
    surface_placement,
)
from robots.surfaces import GRASP_TOUCH_TOLERANCE

RADIUS = 0.045  # [m], talos's catalog grasp


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def _hand_hulls(robot, frame):
    """Indices of the collision hulls on the hand joint and below it."""
    model = robot.model
    root = model.frames[model.getFrameId(frame)].parentJoint
    indices = []
    for k, geometry in enumerate(robot.collision_model.geometryObjects):
        joint = geometry.parentJoint
        while joint > 0 and joint != root:
            joint = model.parents[joint]
        if joint == root:
            indices.append(k)
    return indices


def _bar_of(placement, half_length=0.2):
    """The bar along the surface x axis of a grasp placement."""
    axis = placement.rotation[:, 0]
    return Bar(
        "bar",
        placement.translation - half_length * axis,
        placement.translation + half_length * axis,
        RADIUS,
    )


@pytest.mark.parametrize("side", ["left", "right"])
def test_grasp_points_lie_where_the_hand_touches_the_bar(talos, side):
    surface = talos.surface(f"{side}_grasp")
    assert surface.kind == "grasp"
    q = talos.reference_posture()
    placement = surface_placement(talos, surface, q)
    points = surface.world_points(placement)
    normals = surface.world_normals(placement)
    bar = _bar_of(placement)
    # On the bar's surface, with the outward radial normal there.
    np.testing.assert_allclose(bar.signed_distance(points), 0.0, atol=1e-9)
    axis = placement.rotation[:, 0]
    offsets = points - placement.translation
    radial = offsets - np.outer(offsets @ axis, axis)
    np.testing.assert_allclose(
        normals, radial / np.linalg.norm(radial, axis=1)[:, None], atol=1e-9
    )
    # Opposite sides of the bar: the grasp is bilateral.
    assert (normals @ normals.T).min() < -0.95
    # Every point within the touch tolerance of a hand hull (coal, a
    # sphere at the point), and no hull of the hand inside the bar.
    placements = geometry_placements(talos, q)
    hulls = _hand_hulls(talos, surface.frame)
    sphere = coal.Sphere(1e-6)
    for point in points:
        gaps = [
            coal.distance(
                talos.hulls[k],
                coal.Transform3s(
                    placements[k].rotation, placements[k].translation
                ),
                sphere,
                coal.Transform3s(np.eye(3), point),
                coal.DistanceRequest(),
                coal.DistanceResult(),
            )
            for k in hulls
        ]
        assert 0.0 <= min(gaps) <= GRASP_TOUCH_TOLERANCE + 1e-6
    clearance = min(
        obstacle_distance(talos.hulls[k], placements[k], bar) for k in hulls
    )
    assert 0.0 <= clearance <= GRASP_TOUCH_TOLERANCE


def test_grasp_surface_rejects_bars_the_hand_does_not_hold(talos):
    q = talos.reference_posture()
    frame = "gripper_right_base_link"
    args = (talos.model, talos.collision_model, "g", frame)
    with pytest.raises(InvalidSurfaceError, match="enters it by"):
        grasp_surface(*args, (0, 0, -0.1375), (1, 0, 0), (0, 0, 1), 0.05, q=q)
    with pytest.raises(InvalidSurfaceError, match="at least 2 hulls"):
        grasp_surface(*args, (0, 0, -0.4), (1, 0, 0), (0, 0, 1), 0.02, q=q)
    with pytest.raises(InvalidSurfaceError, match="not parallel to axis"):
        grasp_surface(*args, (0, 0, -0.14), (1, 0, 0), (2, 0, 0), 0.04, q=q)
    with pytest.raises(InvalidSurfaceError, match="invalid radius -0.01"):
        grasp_surface(*args, (0, 0, -0.14), (1, 0, 0), (0, 0, 1), -0.01)


def test_grasp_needs_normals_and_a_fixed_placement(talos):
    frame = "gripper_right_base_link"
    points = [[0, 0.03, 0], [0, -0.03, 0]]
    with pytest.raises(InvalidSurfaceError, match="invalid normals None"):
        custom_surface(
            talos, "g", frame, [0, 0, 0], [0, 0, 0], points, "grasp"
        )
    with pytest.raises(InvalidSurfaceError, match="non-zero"):
        custom_surface(
            talos,
            "g",
            frame,
            [0, 0, 0],
            [0, 0, 0],
            points,
            "grasp",
            normals=[[0, 1, 0], [0, 0, 0]],
        )
    with pytest.raises(InvalidInputError, match="expected 'fixed'"):
        ContactTarget(
            talos.surface("right_grasp"), pin.SE3.Identity(), 0.5, "normal"
        )
    document = json.loads(scenario_path("talos_bar_grasp").read_text())
    document["contacts"][3]["surface"] = {
        "name": "inline_grasp",
        "frame": frame,
        "points": points,
        "kind": "grasp",
    }
    with pytest.raises(ScenarioError, match="normals"):
        parse_scenario(document)
    document["contacts"][3]["surface"]["normals"] = [[0, 1, 0], [0, -1, 0]]
    document["contacts"][3]["kind"] = "point"
    with pytest.raises(ScenarioError, match=r"contacts\[3\].kind.*'fixed'"):
        parse_scenario(document).targets()


def test_the_region_gets_the_radial_normals():
    scenario = load_scenario("talos_bar_grasp")
    targets = scenario.targets()
    stance = contact_stance(targets, 90.0)
    contacts = {c.name: c for c in stance.contacts}
    bar = scenario.environment.obstacles[
        scenario.environment.names().index("bar")
    ]
    axis = (bar.b - bar.a) / np.linalg.norm(bar.b - bar.a)
    for target in targets:
        if target.surface.kind != "grasp":
            continue
        for k, point in enumerate(target.world_points):
            contact = contacts[f"{target.surface.name}_{k}"]
            np.testing.assert_allclose(contact.position, point, atol=1e-12)
            assert abs(bar.signed_distance(point)[0]) < 1e-9
            radial = point - bar.a - ((point - bar.a) @ axis) * axis
            np.testing.assert_allclose(
                contact.normal, radial / np.linalg.norm(radial), atol=1e-9
            )


@pytest.mark.parametrize("robust", [False, True], ids=["static", "robust"])
def test_shipped_bar_grasp_solves_and_verifies(talos, robust):
    scenario = load_scenario("talos_bar_grasp")
    solution = solve_posture(scenario.build(robust=robust))
    report = verify_posture(solution)
    assert report.ok, report.summary()
    # The hands hold the bar without entering it (hulls, coal), and every
    # grasp point stays within the touch tolerance of the hand.
    bar = scenario.environment.obstacles[
        scenario.environment.names().index("bar")
    ]
    placements = geometry_placements(talos, solution.q)
    for side in ("left", "right"):
        frame = talos.surface(f"{side}_grasp").frame
        distances = [
            obstacle_distance(talos.hulls[k], placements[k], bar)
            for k in _hand_hulls(talos, frame)
        ]
        assert -1e-5 <= min(distances) <= GRASP_TOUCH_TOLERANCE
