import json
import subprocess
import sys

import numpy as np
import pytest

from robust_region.cli import main
from robust_region.io import load_region, save_stance


@pytest.fixture
def stance_file(tmp_path, paper):
    path = tmp_path / "stance.json"
    save_stance(paper, path)
    return path


def test_static(tmp_path, stance_file, capsys):
    out = tmp_path / "out.json"
    assert (
        main(["static", str(stance_file), "--tol", "1e-3", "--out", str(out)])
        == 0
    )
    doc = json.loads(out.read_text())
    assert doc["format"] == "robust_region/region-v1" and doc["dimension"] == 2
    assert doc["measure_inner"] == pytest.approx(0.2906, rel=2e-3)
    assert "SOCPs" in capsys.readouterr().out


@pytest.mark.parametrize(
    "g_args",
    [
        ["--lozenge", "0.55"],
        ["--square", "0.4"],
        ["--ball", "0.5", "--vertices", "6"],
        ["--ball", "0.1", "--bounds"],
    ],
)
def test_robust(tmp_path, stance_file, g_args):
    out = tmp_path / "r.json"
    code = main(
        [
            "robust",
            str(stance_file),
            *g_args,
            "--tol",
            "0.05",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    region = load_region(out)
    assert region.dimension == 3
    assert region.method == ("bounds" if "--bounds" in g_args else "recursive")


def test_robust_prisms_and_file(tmp_path, stance_file):
    gfile = tmp_path / "g.json"
    gfile.write_text(
        json.dumps(
            {
                "accelerations": [
                    [0.5, 0, -9.81],
                    [-0.5, 0, -9.81],
                    [0, 0.5, -9.81],
                ]
            }
        )
    )
    out = tmp_path / "r.json"
    assert (
        main(
            [
                "robust",
                str(stance_file),
                "--accelerations",
                str(gfile),
                "--method",
                "prisms",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    assert load_region(out).method == "prisms"
    out2 = tmp_path / "r2.json"
    assert (
        main(
            [
                "robust2d",
                str(stance_file),
                "--lozenge",
                "0.55",
                "--height",
                "0.1",
                "--out",
                str(out2),
            ]
        )
        == 0
    )
    assert load_region(out2).height == pytest.approx(0.1)


def test_test_and_margin(tmp_path, stance_file, capsys):
    pts = np.random.default_rng(0).uniform(-0.5, 0.5, (200, 3))
    np.save(tmp_path / "p.npy", pts)
    out = tmp_path / "m.npy"
    assert (
        main(
            [
                "test",
                str(stance_file),
                "--lozenge",
                "0.55",
                "--points",
                str(tmp_path / "p.npy"),
                "--out",
                str(out),
            ]
        )
        == 0
    )
    mask = np.load(out)
    assert mask.dtype == bool and mask.shape == (200,)
    capsys.readouterr()
    assert (
        main(
            [
                "margin",
                str(stance_file),
                "--lozenge",
                "0.55",
                "--com",
                "0",
                "0",
                "0",
                "--json",
            ]
        )
        == 0
    )
    doc = json.loads(capsys.readouterr().out)
    assert doc["margin"] > 0.55 and doc["status"] == "ok"


@pytest.mark.parametrize(
    "content, key",
    [
        ('{"gravity": [0, 0, -9.81], "contacts": []}', "mass"),
        ('{"mass": 1, "gravity": [0, 0, "x"], "contacts": []}', "gravity[2]"),
        (
            '{"mass": 1, "gravity": [0, 0, -9.81], "contacts": '
            '[{"position": [0,0,0], "normal": [0,0,1]}]}',
            "contacts[0].friction",
        ),
        ("not json", "invalid JSON"),
        (
            '{"mass": 1e999, "gravity": [0, 0, -9.81], "contacts": []}',
            "1e999 is beyond the double range",
        ),
    ],
)
def test_bad_files_exit_2_and_write_nothing(tmp_path, content, key):
    bad = tmp_path / "bad.json"
    bad.write_text(content)
    out = tmp_path / "never.json"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "robust_region.cli",
            "static",
            str(bad),
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0]
    assert lines[0].startswith(f"robust-region: error: {bad}: ")
    assert not out.exists()


def test_negative_numbers_in_exponent_notation_are_arguments(capsys):
    """``--com 0 -1e-3 0.9`` is three numbers (argparse 3.11 took -1e-3
    for an option); the margin equals the one for ``-0.001``."""
    common = ["margin", "paper_stance", "--lozenge", "0.5", "--json"]
    outputs = []
    for y in ("-1e-3", "-0.001", "-1E-3"):
        assert main([*common, "--com", "0", y, "0.9"]) == 0
        outputs.append(json.loads(capsys.readouterr().out))
    assert outputs[0] == outputs[1] == outputs[2]
    assert outputs[0]["status"] == "ok"
