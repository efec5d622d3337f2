"""The ``posegen`` command line."""

from __future__ import annotations

import json
from pathlib import Path

from posegen.cli import main
from posegen.scenario import load_scenario

EXAMPLES = Path(__file__).resolve().parents[1] / "posegen" / "scenarios"


def _scenario(tmp_path):
    data = json.loads((EXAMPLES / "talos_feet_hand.json").read_text())
    data["collisions"] = False
    path = tmp_path / "scenario.json"
    path.write_text(json.dumps(data))
    return path


def test_solve_writes_posture(tmp_path):
    out = tmp_path / "R.json"
    assert (
        main(
            ["solve", str(_scenario(tmp_path)), "--robust", "--out", str(out)]
        )
        == 0
    )
    document = json.loads(out.read_text())
    assert document["format"] == "posegen/posture-v1"
    assert document["mode"] == "robust"
    assert document["status"] == "Solve_Succeeded"
    assert len(document["q"]) == 39
    assert document["region"]["format"] == "robust_region/region-v1"
    assert document["margin"] >= 1.5 - 1e-3
    assert [c["surface"] for c in document["contacts"]] == [
        "left_foot",
        "right_foot",
        "right_hand",
    ]
    point = document["contacts"][0]["points"][0]
    assert set(point) == {
        "local",
        "surface",
        "world",
        "normal",
        "friction",
        "force",
    }


def test_compare_writes_table(tmp_path):
    out = tmp_path / "cmp"
    assert main(["compare", str(_scenario(tmp_path)), "--out", str(out)]) == 0
    assert "robustness margin" in (out / "comparison.md").read_text()
    table = json.loads((out / "comparison.json").read_text())
    assert table["static"]["margin"] < table["robust_posture"]["margin"]
    assert (out / "static.json").exists() and (out / "robust.json").exists()


def test_bad_scenario_exits_2(tmp_path, capsys):
    path = tmp_path / "bad.json"
    path.write_text("{}")
    assert main(["solve", str(path), "--out", str(tmp_path / "x.json")]) == 2
    assert _error_line(capsys) == (
        f"posegen: error: {path}: scenario key 'robot': missing"
    )
    assert not (tmp_path / "x.json").exists()


def test_unreachable_contact_is_one_error_line(tmp_path, capsys):
    """A hand target 10 m away: exit 1, one line naming the contact, and
    an existing output left as it was."""
    path = tmp_path / "far.json"
    path.write_text(
        json.dumps(
            {
                "robot": "talos",
                "ground": False,
                "contacts": [
                    {
                        "surface": "left_foot",
                        "position": [0, 0, 0],
                        "friction": 0.7,
                    },
                    {
                        "surface": "right_hand",
                        "position": [10.0, 0, 1.0],
                        "friction": 0.5,
                    },
                ],
            }
        )
    )
    out = tmp_path / "R.json"
    out.write_text("old\n")
    assert main(["solve", str(path), "--out", str(out)]) == 1
    line = _error_line(capsys)
    assert "PostureSolveError" in line and "right_hand position" in line
    assert out.read_text() == "old\n"


#: Both hands squeezing a box from its sides: opposite normals.
GRASP = {
    "robot": "talos",
    "contacts": [
        {
            "surface": "left_foot",
            "position": [0.0, 0.1, 0.0],
            "rpy": [0, 0, 0],
            "friction": 0.7,
        },
        {
            "surface": "right_foot",
            "position": [0.0, -0.1, 0.0],
            "rpy": [0, 0, 0],
            "friction": 0.7,
        },
        {
            "surface": "left_hand",
            "position": [0.35, 0.25, 1.0],
            "rpy": [-1.5708, 0, 0],
            "friction": 0.6,
        },
        {
            "surface": "right_hand",
            "position": [0.35, -0.25, 1.0],
            "rpy": [1.5708, 0, 0],
            "friction": 0.6,
        },
    ],
}


def _error_line(capsys) -> str:
    """The only line on stderr, in the ``posegen: error:`` format."""
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("posegen: error: ")
    return lines[0]


def test_bilateral_grasp_needs_safeguards(tmp_path, capsys):
    """Without a CoM ball or force limit the region is unbounded.

    The CLI says so on one line (exit 1) and names the safeguards, which
    the scenario accepts.
    """
    path = tmp_path / "grasp.json"
    path.write_text(json.dumps(GRASP))
    out = tmp_path / "x.json"
    assert main(["solve", str(path), "--static", "--out", str(out)]) == 1
    message = _error_line(capsys)
    assert "UnboundedRegionError" in message and "com_ball" in message
    assert not out.exists()
    guarded = dict(
        GRASP,
        com_ball={"center": [0.1, 0.0, 0.8], "radius": 0.8},
        force_limit=1000.0,
    )
    path.write_text(json.dumps(guarded))
    problem = load_scenario(path).build(robust=False)
    assert problem.stance.com_ball.radius == 0.8
    assert problem.stance.force_limit == 1000.0
