"""The example scripts run (headless) and print what they promise."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def run(script, *args, cwd):
    return subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=600,
        check=True,
    ).stdout


def test_paper_regions(tmp_path):
    out = run("paper_regions.py", cwd=tmp_path)
    assert "robust polyhedron (prisms)" in out
    assert (tmp_path / "out/examples/paper_robust.png").stat().st_size > 10_000


def test_talos_robust_posture(tmp_path):
    out = run("talos_robust_posture.py", cwd=tmp_path)
    assert "robustness margin" in out and "margin" in out.splitlines()[-1]


def test_robot_postures_g1_and_romeo(tmp_path):
    """S and R for g1 and romeo, each verified on the meshes by the
    script (it exits non-zero when a verification fails)."""
    out = run("robot_postures.py", cwd=tmp_path)
    assert "g1_feet_palm: robust margin" in out
    assert "romeo_step_hand: robust margin" in out
    assert "FAIL" not in out


def test_talos_step_sequence_script(tmp_path):
    """The step-climbing example end to end, with its animated viewer."""
    out = run("talos_step_sequence.py", str(tmp_path / "seq"), cwd=tmp_path)
    assert "viewer:" in out
    page = tmp_path / "seq" / "talos_step_sequence.html"
    assert page.stat().st_size > 100_000


def test_cli_on_paper_stance(tmp_path):
    out = tmp_path / "p.json"
    subprocess.run(
        [
            sys.executable,
            "-m",
            "robust_region.cli",
            "static",
            "paper_stance",
            "--out",
            str(out),
        ],
        check=True,
        capture_output=True,
    )
    assert out.exists()
