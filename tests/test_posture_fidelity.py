"""Postures on scenarios written from scratch, verified independently.

The issue's talos targets (feet flat, 15 degree slope, one foot on a
20 cm step; static and robust with lozenge 1.0): under 60 IPOPT
iterations, torso within 0.1 rad of upright, and every check of
:func:`posegen.verify.verify_posture` (Pinocchio + coal on the meshes, a
separate equilibrium SOCP) passing. Plus scenario documents with contact
kinds, an explicit environment and an inline surface.
"""

import numpy as np
import pinocchio as pin
import pytest

from posegen import (
    ContactTarget,
    ScenarioError,
    build_posture_problem,
    parse_scenario,
    solve_posture,
)
from posegen.verify import verify_posture
from robots import load_robot, surface_placement
from robust_region.accelerations import lozenge

SLOPE = -np.radians(15.0)
CASES = {
    "flat": [
        ("left_foot", [0, 0.1, 0], [0, 0, 0]),
        ("right_foot", [0, -0.1, 0], [0, 0, 0]),
    ],
    "slope": [
        ("left_foot", [0, 0.1, 0], [0, SLOPE, 0]),
        ("right_foot", [0, -0.1, 0], [0, SLOPE, 0]),
    ],
    "step": [
        ("left_foot", [0.0, 0.1, 0.2], [0, 0, 0]),
        ("right_foot", [0, -0.1, 0], [0, 0, 0]),
    ],
}


@pytest.fixture(scope="module")
def talos():
    return load_robot("talos")


def _torso_tilt(robot, q):
    model = robot.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    z = data.oMf[model.getFrameId("torso_2_link")].rotation[:, 2]
    return float(np.arccos(np.clip(z[2], -1, 1)))


@pytest.mark.parametrize("robust", [False, True], ids=["static", "robust"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_talos_stances_solve_upright(talos, case, robust):
    targets = [
        ContactTarget(
            talos.surfaces[name],
            pin.SE3(
                pin.rpy.rpyToMatrix(np.array(rpy, float)), np.array(pos, float)
            ),
            0.7,
        )
        for name, pos, rpy in CASES[case]
    ]
    problem = build_posture_problem(
        talos, targets, accelerations=lozenge(1.0) if robust else None
    )
    solution = solve_posture(problem)
    assert solution.iterations < 60
    assert _torso_tilt(talos, solution.q) < 0.1
    report = verify_posture(solution)
    assert report.ok, report.summary()
    # The floor and the support patches exist: nothing below them.
    assert report["environment penetration"].value <= 0.005


@pytest.mark.parametrize("height", [0.6, 0.8, 1.0])
@pytest.mark.parametrize("name", ["talos", "romeo"])
def test_palm_down_on_a_table(name, height):
    """A palm flat on a table top at 0.6-1.0 m: solved, and no hull of
    the hand or its fingers below the top (the whole table is an
    obstacle, checked on the meshes)."""
    from posegen.environment import Box, Environment, HalfSpace

    robot = load_robot(name)
    q = robot.reference_posture()
    targets = [
        ContactTarget(
            robot.surfaces[foot], surface_placement(robot, foot, q), 0.7
        )
        for foot in ("left_foot", "right_foot")
    ]
    reach = 0.45 if name == "talos" else 0.35
    palm = pin.SE3(np.eye(3), np.array([reach, -0.25, height]))
    targets.append(
        ContactTarget(robot.surfaces["right_palm"], palm, 0.6, "normal")
    )
    table = Box(
        "table",
        [reach + 0.15, -0.25, 0.5 * height],
        np.eye(3),
        [0.5, 0.6, height],
    )
    floor = HalfSpace("floor", [0, 0, 0], [0, 0, 1])
    solution = solve_posture(
        build_posture_problem(
            robot,
            targets,
            collisions=True,
            environment=Environment((floor, table)),
        )
    )
    report = verify_posture(solution)
    assert report.ok, report.summary()
    # The palm normal is the table's; nothing of the robot in the table.
    assert report["contact orientation"].value <= 1e-4
    assert report["environment penetration"].value <= 0.005


def _document(**extra):
    doc = {
        "robot": "talos",
        "contacts": [
            {
                "surface": "left_foot",
                "position": [0, 0.1, 0],
                "friction": 0.7,
                "kind": "normal",
            },
            {
                "surface": "right_foot",
                "position": [0, -0.1, 0],
                "friction": 0.7,
            },
        ],
    }
    doc.update(extra)
    return doc


def test_scenario_kinds_environment_and_inline_surface():
    pad = {
        "name": "pad",
        "frame": "gripper_right_base_link",
        "offset": {"position": [0, 0, -0.1], "rpy": [np.pi, 0, 0]},
        "points": [
            [-0.01, -0.01, 0],
            [0.01, -0.01, 0],
            [0.01, 0.01, 0],
            [-0.01, 0.01, 0],
        ],
    }
    doc = _document(
        environment=[
            {
                "type": "plane",
                "name": "ground",
                "point": [0, 0, 0],
                "normal": [0, 0, 1],
            },
            {
                "type": "box",
                "name": "table",
                "center": [0.6, 0, 0.35],
                "size": [0.4, 1.0, 0.7],
            },
        ]
    )
    doc["contacts"].append(
        {
            "surface": pad,
            "position": [0.45, -0.3, 0.9],
            "friction": 0.5,
            "kind": "point",
        }
    )
    scenario = parse_scenario(doc)
    targets = scenario.targets()
    assert [t.kind for t in targets] == ["normal", "fixed", "point"]
    assert targets[2].surface.frame == "gripper_right_base_link"
    problem = scenario.build(robust=False)
    assert problem.environment.names() == ("ground", "table")
    assert "environment" in {name for name, _, _ in problem.groups}


@pytest.mark.parametrize(
    ("change", "key"),
    [
        ({"kind": "sliding"}, "contacts[0].kind"),
        (
            {"surface": {"name": "x", "frame": "f"}},
            "contacts[0].surface.points",
        ),
    ],
)
def test_bad_contact_keys(change, key):
    doc = _document()
    doc["contacts"][0].update(change)
    with pytest.raises(ScenarioError, match=key.replace("[", r"\[")):
        parse_scenario(doc)


def test_bad_environment_names_the_obstacle():
    doc = _document(
        environment=[
            {"type": "box", "name": "t", "center": [0, 0], "size": [1, 1, 1]}
        ]
    )
    with pytest.raises(ScenarioError, match=r"environment\[0\]\.center"):
        parse_scenario(doc)


def test_bilateral_box_squeeze_with_safeguards():
    """Two palms squeezing a box (shipped: talos_squeeze_box).

    Bilateral: the palms push on opposite faces, so the region needs the
    CoM-ball and force-limit safeguards of section II-B.
    """
    from pathlib import Path

    from posegen import load_scenario

    path = Path(__file__).resolve().parents[1] / "posegen" / "scenarios"
    scenario = load_scenario(path / "talos_squeeze_box.json")
    assert scenario.com_ball is not None and scenario.force_limit == 300
    solution = solve_posture(scenario.build(robust=True))
    report = verify_posture(solution)
    assert report.ok, report.summary()
    # Both palms push inwards, each with a real share of the squeeze.
    forces = solution.forces.reshape(-1, 3)
    palms = [
        k
        for k, (frame, _) in enumerate(solution.problem.point_frames)
        if "gripper" in frame
    ]
    lateral = forces[palms, 1]
    assert lateral.min() < -1.0 and lateral.max() > 1.0  # [N]


@pytest.mark.parametrize("geometry", ["polytopes", "capsules"])
@pytest.mark.parametrize("name", ["talos", "g1", "romeo"])
def test_reference_posture_leaves_every_body_constraint_slack(name, geometry):
    """At the robot's own reference posture (feet where it has them),
    no collision or environment row is violated or active (1 mm slack)."""
    robot = load_robot(name)
    q = robot.reference_posture()
    targets = [
        ContactTarget(
            robot.surfaces[foot], surface_placement(robot, foot, q), 0.7
        )
        for foot in ("left_foot", "right_foot")
    ]
    problem = build_posture_problem(
        robot,
        targets,
        collisions=True,
        collision_geometry=geometry,
        collision_activation=None,  # every pair, not only close ones
        environment_activation=None,
    )
    x0 = problem.initial_guess(q)
    values = problem.constraint_values(x0)
    for group, start, stop in problem.groups:
        if group not in ("collision", "environment"):
            continue
        # The norm row of a separating plane is a normalisation (|w| = 1
        # at the start), not a distance: leave it out.
        rows = [
            i
            for i in range(start, stop)
            if not problem.labels[i].endswith("plane norm")
        ]
        slack = values[rows] - problem.lbg[rows]
        worst = int(np.argmin(slack))
        assert slack[worst] > 1e-3, problem.labels[rows[worst]]
