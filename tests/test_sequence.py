"""Contact sequences: the step-climbing example, verified independently."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import numpy as np
import pytest

from posegen.exceptions import InvalidInputError
from posegen.sequence import SequenceStep, solve_sequence
from posegen.verify import verify_posture
from robots import load_robot, surface_placement
from robust_region.accelerations import lozenge

EXAMPLE = Path(__file__).resolve().parents[1] / "examples"


def _example():
    spec = importlib.util.spec_from_file_location(
        "talos_step_sequence", EXAMPLE / "talos_step_sequence.py"
    )
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def climb():
    example = _example()
    robot = load_robot("talos")
    steps, environment = example.climbing_steps(robot)
    G = lozenge(example.G_RADIUS)
    results = solve_sequence(
        robot, steps, accelerations=G, environment=environment, collisions=True
    )
    return example, environment, results


def test_every_stance_is_robust(climb):
    """Each posture's margin, measured at its real contacts with the true
    friction by a separate SOCP, is at least G's radius; every posture
    passes the independent mesh/equilibrium verification."""
    example, environment, results = climb
    assert [r.step.name for r in results] == [
        "stand",
        "hand on rail",
        "lift left foot",
        "step up",
        "release hand",
    ]
    for result in results:
        assert result.margin is not None
        assert result.margin >= example.G_RADIUS - 1e-3, result.step.name
        report = verify_posture(result.solution, environment=environment)
        assert report.ok, (result.step.name, report.failed)


def test_warm_starts_follow_the_sequence(climb):
    """A step that releases a contact starts from the previous posture; a
    step that places a contact far from it (hand on the rail, foot on the
    step) starts from the reference posture."""
    _, _, results = climb
    assert [r.started_from for r in results] == [
        "reference",
        "reference",
        "previous",
        "reference",
        "previous",
    ]
    # The left foot ends on the step.
    last = results[-1].solution
    foot = surface_placement(last.problem.robot, "left_foot", last.q)
    assert np.allclose(foot.translation, [0.45, 0.1, 0.2], atol=1e-5)


def test_bad_sequences():
    robot = load_robot("talos")
    with pytest.raises(InvalidInputError, match="steps"):
        solve_sequence(robot, [])
    with pytest.raises(InvalidInputError, match="contact"):
        SequenceStep("empty", ())
