"""The talos scenarios of the posture-fidelity issue, as users wrote them.

Staggered feet, a wide yawed stance, a 15 degree slope, a 20 cm step, a
palm on a table at 0.75 m, two palms on a table, a hand on a side wall,
pulling a handle and a foot on a wall (``tests/data``; the box squeeze
is the shipped ``talos_squeeze_box``). Each is solved static and robust
(lozenge 1.0) with self-collisions and the default environment, then
checked by :func:`posegen.verify.verify_posture` (Pinocchio, coal on the
meshes, a separate equilibrium SOCP), not by the NLP's own values.
"""

import json
from pathlib import Path

import pytest

from posegen import parse_scenario, solve_posture
from posegen.verify import verify_posture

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
