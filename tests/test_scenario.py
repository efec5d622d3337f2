"""Scenario parsing and its errors."""

from __future__ import annotations

import copy
from pathlib import Path

import pytest

from posegen.exceptions import ScenarioError
from posegen.scenario import load_scenario, parse_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "posegen" / "scenarios"
VALID = {
    "robot": "talos",
    "contacts": [
        {
            "surface": "left_foot",
            "position": [0.0, 0.1, 0.0],
            "rpy": [0, 0, 0],
            "friction": 0.7,
        }
    ],
    "robust": {"lozenge": 1.5},
}


@pytest.mark.parametrize("path", sorted(EXAMPLES.glob("*.json")))
def test_examples_parse(path):
    scenario = load_scenario(path)
    assert scenario.robot == path.stem.split("_")[0]
    assert scenario.accelerations() is not None
    assert scenario.collisions


def test_every_catalog_robot_has_a_shipped_scenario():
    from posegen.scenarios import shipped_scenarios
    from robots import list_robots

    robots = {load_scenario(name).robot for name in shipped_scenarios()}
    assert set(list_robots()) <= robots


def _with(**changes):
    data = copy.deepcopy(VALID)
    for key, value in changes.items():
        if value is None:
            data.pop(key)
        else:
            data[key] = value
    return data


@pytest.mark.parametrize(
    ("data", "key", "text"),
    [
        (_with(robot=None), "robot", "missing"),
        (_with(robot="nao"), "robot", "unknown robot 'nao'"),
        (_with(contacts=[]), "contacts", "non-empty"),
        (_with(extra=1), "extra", "unknown key"),
        (_with(com_ball={"center": [0, 0, 1]}), "com_ball.radius", "missing"),
        (
            _with(com_ball={"center": [0, 0], "radius": 1.0}),
            "com_ball.center",
            "3",
        ),
        (
            _with(com_ball={"center": [0, 0, 1], "radius": -1}),
            "com_ball.radius",
            "> 0",
        ),
        (_with(force_limit=0.0), "force_limit", "> 0"),
        (_with(robust={"lozenge": 1, "square": 1}), "robust", "exactly one"),
        (_with(robust={"lozenge": -1}), "robust.lozenge", "> 0"),
        (_with(robust={"ball": 1, "vertices": 2}), "robust.vertices", ">= 4"),
        (
            _with(robust={"accelerations": [[0, 0]]}),
            "robust.accelerations[0]",
            "3 numbers",
        ),
        (_with(collisions="yes"), "collisions", "true or false"),
    ],
)
def test_document_errors(data, key, text):
    with pytest.raises(ScenarioError, match=text) as info:
        parse_scenario(data)
    assert info.value.key == key
    assert repr(key) in str(info.value)


def test_contact_errors():
    data = copy.deepcopy(VALID)
    data["contacts"][0]["position"] = [0, 0]
    with pytest.raises(ScenarioError, match="3 numbers") as info:
        parse_scenario(data)
    assert info.value.key == "contacts[0].position"
    data = copy.deepcopy(VALID)
    data["contacts"][0]["friction"] = 0
    with pytest.raises(ScenarioError, match="> 0") as info:
        parse_scenario(data)
    assert info.value.key == "contacts[0].friction"
    data = copy.deepcopy(VALID)
    del data["contacts"][0]["surface"]
    with pytest.raises(ScenarioError, match="missing") as info:
        parse_scenario(data)
    assert info.value.key == "contacts[0].surface"
    data = copy.deepcopy(VALID)
    data["contacts"].append(dict(data["contacts"][0]))
    with pytest.raises(ScenarioError, match="used twice"):
        parse_scenario(data)


def test_unknown_surface():
    data = copy.deepcopy(VALID)
    data["contacts"][0]["surface"] = "left_elbow"
    scenario = parse_scenario(data)
    with pytest.raises(ScenarioError, match="unknown surface 'left_elbow'"):
        scenario.targets()


def test_robust_required():
    scenario = parse_scenario(_with(robust=None))
    with pytest.raises(ScenarioError, match="needed for a robust posture"):
        scenario.build(robust=True)


def test_file_errors(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{not json")
    with pytest.raises(ScenarioError, match="invalid JSON") as info:
        load_scenario(path)
    assert info.value.key == "<file>"
    with pytest.raises(ScenarioError, match="cannot read"):
        load_scenario(tmp_path / "missing.json")
