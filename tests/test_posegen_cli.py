"""The ``posegen`` command line."""

from __future__ import annotations

import json
from pathlib import Path

from posegen.cli import main

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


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


def test_errors_exit_1(tmp_path):
    path = tmp_path / "bad.json"
    path.write_text("{}")
    assert main(["solve", str(path), "--out", str(tmp_path / "x.json")]) == 1
