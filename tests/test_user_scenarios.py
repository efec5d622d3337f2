"""The talos scenarios of the posture-fidelity issue, as users wrote them.

Staggered feet, a wide yawed stance, a 15 degree slope, a 20 cm step, a
palm on a table at 0.75 m, two palms on a table, a hand and a palm on a
side wall, pulling a handle, a foot on a wall, a point hand on a table
at 0.75 m and two point hands on a bar (``tests/data``; the box squeeze
is the shipped ``talos_squeeze_box``, the bar grasp ``talos_bar_grasp``).
Each is solved static and robust (lozenge 1.0) with self-collisions and
the default environment (or the scenario's), then checked by
:func:`posegen.verify.verify_posture` (Pinocchio, coal on the meshes, a
separate equilibrium SOCP), not by the NLP's own values. No hull ends
deeper in an obstacle than the touch allowance (links in contact touch
their supports; a point hand's fingertips used to end 35-47 mm inside
the table or the bar).

The palm on the side wall must turn outward: at the reference posture
it faces the thigh, half a turn from its target, where the contact rows
cannot turn it (:func:`posegen.solve.orienting_start`).
"""

import json
from pathlib import Path

import numpy as np
import pytest

from posegen import InvalidInputError, parse_scenario, solve_posture
from posegen.environment import TOUCH_ALLOWANCE
from posegen.solve import flipped_contacts, orienting_start
from posegen.verify import verify_posture
from robots import surface_placement

DOCUMENTS = json.loads(
    (Path(__file__).parent / "data" / "talos_user_scenarios.json").read_text()
)


@pytest.mark.parametrize("robust", [False, True], ids=["static", "robust"])
@pytest.mark.parametrize(
    "document", DOCUMENTS, ids=[d["name"] for d in DOCUMENTS]
)
def test_user_scenario_solves_and_verifies(document, robust):
    scenario = parse_scenario(document)
    solution = solve_posture(scenario.build(robust=robust))
    assert solution.iterations < 100
    report = verify_posture(solution)
    assert report.ok, report.summary()
    # coal on the hulls: touching, not sinking (0.2 mm for rounding).
    assert report["environment penetration"].value <= TOUCH_ALLOWANCE + 2e-4


def test_palm_facing_away_gets_an_orienting_start():
    (document,) = [d for d in DOCUMENTS if d["name"] == "side_wall_palm"]
    problem = parse_scenario(document).build(robust=False)
    assert flipped_contacts(problem) == ["right_palm normal sign"]
    q = orienting_start(problem)
    assert q is not None
    (palm,) = [t for t in problem.targets if t.surface.name == "right_palm"]
    robot = problem.robot
    start = surface_placement(robot, palm.surface, problem.reference)
    turned = surface_placement(robot, palm.surface, q)
    # Pinocchio, not the NLP: the palm faced the thigh, now the wall.
    assert start.rotation[:, 2] @ palm.normal < -0.9
    assert turned.rotation[:, 2] @ palm.normal > np.cos(np.radians(5.0))
    assert (
        np.linalg.norm(turned.translation - palm.placement.translation) < 0.01
    )
    assert flipped_contacts(problem, q) == []


def test_orienting_start_rejects_bad_input():
    problem = parse_scenario(DOCUMENTS[0]).build(robust=False)
    with pytest.raises(InvalidInputError, match="regularization.*>= 0"):
        orienting_start(problem, regularization=-1.0)
    with pytest.raises(InvalidInputError, match=f"{problem.nq} entries"):
        orienting_start(problem, np.zeros(3))
