"""Tests of :mod:`posegen.demo` (one scenario, solved once)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from posegen import demo
from posegen.exceptions import DemoError


@pytest.fixture(scope="module")
def feet_case():
    """The ``talos_feet`` case, solved once for the whole module."""
    pytest.importorskip("posegen.compare")
    path = Path(demo.__file__).resolve().parent / "scenarios"
    return demo.compare_case(path / "talos_feet.json")


def test_compare_case_builds_posture_documents(feet_case):
    """S and R are posture-v1 documents; R is robust, S is static."""
    assert feet_case.static["format"] == "posegen/posture-v1"
    assert feet_case.static["mode"] == "static"
    assert feet_case.robust["mode"] == "robust"
    assert feet_case.static_polygon.dimension == 2
    assert feet_case.robust_polyhedron.dimension == 3


def test_run_demo_writes_report_plots_and_viewers(
    feet_case, tmp_path, monkeypatch, capsys
):
    """The report links existing plots, postures and an HTML viewer."""
    monkeypatch.setattr(demo, "compare_case", lambda path: feet_case)
    report = demo.run_demo(tmp_path, scenarios=["talos_feet"])
    text = report.read_text()
    assert "| quantity |" in text
    links = re.findall(r"\]\(([^)]+)\)", text)
    assert any(link.endswith("viewer.html") for link in links)
    for link in links:
        assert (tmp_path / link).is_file(), link
    html = tmp_path / "talos_feet" / "viewer.html"
    assert html.stat().st_size > 1_000_000
    assert "| quantity |" in capsys.readouterr().out


def test_run_demo_live_prints_url_and_stops(
    feet_case, tmp_path, monkeypatch, capsys
):
    """The live demo prints a loopback URL and leaves no server behind."""
    monkeypatch.setattr(demo, "compare_case", lambda path: feet_case)
    demo.run_demo(
        tmp_path, live=True, scenarios=["talos_feet"], live_timeout=0.2
    )
    out = capsys.readouterr().out
    match = re.search(r"Live viewer: (http://127\.0\.0\.1:\d+/static/)", out)
    assert match, out
    assert not (tmp_path / "talos_feet" / "viewer.html").exists()


def test_missing_scenario_raises(tmp_path):
    """An unknown scenario name raises DemoError naming the file."""
    with pytest.raises(DemoError, match="no shipped scenario .nope."):
        demo.run_demo(tmp_path, scenarios=["nope"])
