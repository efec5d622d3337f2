"""Bad inputs and outputs of both command lines (issue 11).

Each case runs ``main([...])`` in-process with an existing output file and
checks: the exit code, exactly one line on stderr in the tool's format
naming the file at fault and the problem, and that the existing output
is unchanged. The posegen cases fail while parsing the scenario, before
any robot is loaded (except the reference posture, which needs the
robot's postures).
"""

from __future__ import annotations

import io
import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from posegen import cli as posegen_cli
from robust_region import cli as region_cli
from robust_region.io import save_stance

OLD = "the existing output\n"

EXAMPLES = Path(__file__).resolve().parents[1] / "posegen" / "scenarios"

#: A directory nobody, not even root, can create files in.
UNWRITABLE = Path("/sys")


def _strict_json(text: str):
    """Decode JSON, refusing NaN and infinities."""

    def refuse(name: str):
        raise ValueError(f"{name} is not JSON")

    return json.loads(text, parse_constant=refuse)


def _one_error_line(capsys, prog: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1, captured.err
    assert lines[0].startswith(f"{prog}: error: "), lines[0]
    return lines[0]


# -- robust-region -----------------------------------------------------------


@pytest.fixture
def files(tmp_path, paper):
    """A directory with a good stance, points, G file and an old output."""
    save_stance(paper, tmp_path / "stance.json")
    rng = np.random.default_rng(0)
    np.save(tmp_path / "points.npy", rng.uniform(-0.5, 0.5, (50, 3)))
    (tmp_path / "g.json").write_text(
        json.dumps({"accelerations": [[0.5, 0, -9.81], [-0.5, 0, -9.81]]})
    )
    (tmp_path / "out").write_text(OLD)
    return tmp_path


def _write(name: str, data: bytes) -> Callable[[Path], Path]:
    def make(directory: Path) -> Path:
        path = directory / name
        path.write_bytes(data)
        return path

    return make


def _npy(name: str, array: np.ndarray, **kwargs) -> Callable[[Path], Path]:
    def make(directory: Path) -> Path:
        path = directory / name
        with open(path, "wb") as stream:
            np.save(stream, array, **kwargs)
        return path

    return make


def _npz(directory: Path) -> Path:
    path = directory / "bad.npz"
    np.savez(path, points=np.zeros((4, 3)))
    return path


STANCE_CASES = {
    "missing": (lambda d: d / "missing.json", "No such file"),
    "directory": (lambda d: d, "is a directory"),
    "not utf-8": (_write("bad.json", b'{"mass": "\xe9"}'), "not UTF-8"),
    "nested": (
        _write("bad.json", b"[" * 100_000 + b"]" * 100_000),
        "nested too deeply",
    ),
    "huge int": (
        _write("bad.json", b'{"mass": 1' + b"0" * 400 + b"}"),
        "beyond the double range",
    ),
    "NaN": (_write("bad.json", b'{"mass": NaN}'), "NaN is not a JSON"),
    "missing key": (
        _write("bad.json", b'{"gravity": [0, 0, -9.81], "contacts": []}'),
        "mass: missing key",
    ),
    "bad value": (
        _write(
            "bad.json",
            b'{"mass": 38, "gravity": [0, 0, -9.81], "contacts": '
            b'[{"position": [0, 0, 0], "normal": [0, 0, 1], '
            b'"friction": -1}]}',
        ),
        "contacts[0].friction",
    ),
}


@pytest.mark.parametrize("case", sorted(STANCE_CASES))
@pytest.mark.parametrize("command", ["static", "robust", "test", "margin"])
def test_unreadable_stance(files, capsys, case, command):
    make, problem = STANCE_CASES[case]
    stance = make(files)
    extra = {
        "static": ["--out", str(files / "out")],
        "robust": ["--lozenge", "0.5", "--out", str(files / "out")],
        "test": [
            "--lozenge",
            "0.5",
            "--points",
            str(files / "points.npy"),
            "--out",
            str(files / "out"),
        ],
        "margin": ["--lozenge", "0.5", "--com", "0", "0", "0"],
    }[command]
    assert region_cli.main([command, str(stance), *extra]) == 2
    line = _one_error_line(capsys, "robust-region")
    assert str(stance) in line and problem in line
    assert (files / "out").read_text() == OLD


POINTS_CASES = {
    "npz": (_npz, "is an .npz archive"),
    "empty": (_npy("p.npy", np.zeros((0, 3))), "holds no points"),
    "complex": (_npy("p.npy", np.ones((5, 3)) + 0.5j), "complex values"),
    "object": (
        _npy("p.npy", np.array([[1, 2, 3]], dtype=object), allow_pickle=True),
        "object dtype",
    ),
    "shape": (_npy("p.npy", np.ones((5, 2))), "expected shape (N, 3)"),
    "nan": (_npy("p.npy", np.full((2, 3), np.nan)), "non-finite"),
    "text": (_write("p.npy", b"0 0 0\n"), "not a .npy file"),
    "missing": (lambda d: d / "missing.npy", "No such file"),
}


@pytest.mark.parametrize("case", sorted(POINTS_CASES))
def test_unreadable_points(files, capsys, case):
    make, problem = POINTS_CASES[case]
    points = make(files)
    code = region_cli.main(
        [
            "test",
            str(files / "stance.json"),
            "--lozenge",
            "0.5",
            "--points",
            str(points),
            "--out",
            str(files / "out"),
        ]
    )
    assert code == 2
    line = _one_error_line(capsys, "robust-region")
    assert str(points) in line and problem in line
    assert (files / "out").read_text() == OLD


ACCELERATION_CASES = {
    "huge int": (
        b'{"accelerations": [[1' + b"0" * 400 + b", 0, -9.81]]}",
        "beyond the double range",
    ),
    "missing key": (b'{"g": []}', "accelerations: missing key"),
    "not a vector": (
        b'{"accelerations": [[0, -9.81]]}',
        "accelerations[0]: expected 3 numbers",
    ),
    "NaN": (b'{"accelerations": [[0, 0, NaN]]}', "NaN is not a JSON"),
}


@pytest.mark.parametrize("case", sorted(ACCELERATION_CASES))
def test_unreadable_accelerations(files, capsys, case):
    data, problem = ACCELERATION_CASES[case]
    bad = files / "bad_g.json"
    bad.write_bytes(data)
    code = region_cli.main(
        [
            "robust",
            str(files / "stance.json"),
            "--accelerations",
            str(bad),
            "--out",
            str(files / "out"),
        ]
    )
    assert code == 2
    line = _one_error_line(capsys, "robust-region")
    assert str(bad) in line and problem in line
    assert (files / "out").read_text() == OLD


def _region_args(files: Path, command: str, out: str) -> list[str]:
    stance = str(files / "stance.json")
    return {
        "static": ["static", stance, "--out", out],
        "robust": [
            "robust",
            stance,
            "--accelerations",
            str(files / "g.json"),
            "--out",
            out,
        ],
        "robust2d": [
            "robust2d",
            stance,
            "--lozenge",
            "0.5",
            "--height",
            "0.1",
            "--out",
            out,
        ],
        "test": [
            "test",
            stance,
            "--lozenge",
            "0.5",
            "--points",
            str(files / "points.npy"),
            "--out",
            out,
        ],
    }[command]


@pytest.mark.parametrize("command", ["static", "robust", "robust2d", "test"])
def test_bad_outputs(files, capsys, command):
    """Refused before any work: the output folder is missing, the output
    is a directory or cannot be written."""
    outputs = [
        (files / "missing" / "r.json", "does not exist"),
        (files, "is a directory"),
    ]
    if UNWRITABLE.is_dir():
        outputs.append((UNWRITABLE / "r.json", "cannot write there"))
    for out, problem in outputs:
        assert region_cli.main(_region_args(files, command, str(out))) == 2
        line = _one_error_line(capsys, "robust-region")
        assert str(out) in line and problem in line
    assert not (files / "missing").exists()


@pytest.mark.parametrize(
    "command, input_name",
    [
        ("static", "stance.json"),
        ("robust", "stance.json"),
        ("robust", "g.json"),
        ("robust2d", "stance.json"),
        ("test", "stance.json"),
        ("test", "points.npy"),
    ],
)
def test_output_that_is_an_input_is_refused(
    files, capsys, command, input_name
):
    source = files / input_name
    before = source.read_bytes()
    assert region_cli.main(_region_args(files, command, str(source))) == 2
    line = _one_error_line(capsys, "robust-region")
    assert "is the input file" in line and input_name in line
    assert source.read_bytes() == before
    # The same file under another name: a hard link.
    link = files / "link"
    os.link(source, link)
    assert region_cli.main(_region_args(files, command, str(link))) == 2
    assert "is the input file" in _one_error_line(capsys, "robust-region")
    assert source.read_bytes() == before


@pytest.mark.parametrize(
    "args, problem",
    [
        (["--ball", "0.5", "--vertices", "5000"], "--vertices"),
        (["--ball", "0.5", "--vertices", "3"], "--vertices"),
        (["--lozenge", "0.5", "--time-limit", "-1"], "--time-limit"),
        (["--lozenge", "0.5", "--time-limit", "nan"], "--time-limit"),
        (["--lozenge", "0.5", "--bounds"], "requires --ball"),
        (["--lozenge", "0.5", "--tol", "-1"], "tol"),
    ],
)
def test_bad_options(files, capsys, args, problem):
    code = region_cli.main(
        ["robust", str(files / "stance.json"), *args]
        + ["--out", str(files / "out")]
    )
    assert code == 2
    assert problem in _one_error_line(capsys, "robust-region")
    assert (files / "out").read_text() == OLD


def test_failed_computation_exits_1_and_keeps_the_output(files, capsys):
    """No robust equilibrium for |G| = 30 m/s^2: one line, exit 1."""
    out = files / "out"
    code = region_cli.main(
        ["robust", str(files / "stance.json"), "--lozenge", "30"]
        + ["--out", str(out)]
    )
    assert code == 1
    line = _one_error_line(capsys, "robust-region")
    assert "Error: " in line and "equilibrium" in line
    assert out.read_text() == OLD


def test_interrupt_exits_130_in_one_line(files, capsys, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr("robust_region.region.static_polygon", interrupted)
    out = files / "out"
    assert region_cli.main(_region_args(files, "static", str(out))) == 130
    assert _one_error_line(capsys, "robust-region").endswith("interrupted")
    assert out.read_text() == OLD


def test_test_writes_exactly_the_path_given(files, capsys):
    out = files / "mask"
    assert region_cli.main(_region_args(files, "test", str(out))) == 0
    assert not (files / "mask.npy").exists()
    mask = np.load(out)
    assert mask.dtype == bool and mask.shape == (50,)
    assert str(out) in capsys.readouterr().out


def test_margin_json_is_strict(files, capsys):
    """Outside the static region the margin is -inf: null plus a status."""
    stance = str(files / "stance.json")
    for com, status in (
        (["0.45", "0", "0"], "outside_static_region"),
        (["0", "0", "5"], "outside_com_ball"),
        (["0", "0", "0"], "ok"),
    ):
        code = region_cli.main(
            ["margin", stance, "--lozenge", "0.5", "--com", *com, "--json"]
        )
        assert code == 0
        document = _strict_json(capsys.readouterr().out)
        assert document["status"] == status
        if status == "ok":
            assert document["margin"] > 0.5
        else:
            assert document["margin"] is None
        assert isinstance(document["static_margin"], float)
    assert (
        region_cli.main(
            ["margin", stance, "--lozenge", "0.5", "--com", "0.45", "0", "0"]
        )
        == 0
    )
    assert "outside the static region" in capsys.readouterr().out


class _Terminal(io.StringIO):
    """A captured stderr that says it is a terminal."""

    def isatty(self) -> bool:
        return True


@pytest.mark.parametrize("quiet", [False, True])
def test_progress_only_on_a_terminal_and_not_quiet(files, monkeypatch, quiet):
    terminal = _Terminal()
    monkeypatch.setattr("sys.stderr", terminal)
    args = _region_args(files, "test", str(files / "mask"))
    assert region_cli.main((["--quiet"] if quiet else []) + args) == 0
    assert ("incremental test" in terminal.getvalue()) is not quiet
    # -q after the sub-command too.
    terminal.truncate(0)
    assert region_cli.main([*args, "-q"]) == 0
    assert "incremental test" not in terminal.getvalue()


def test_no_progress_when_stderr_is_not_a_terminal(files, capsys):
    assert (
        region_cli.main(_region_args(files, "static", str(files / "r"))) == 0
    )
    assert capsys.readouterr().err == ""


def test_region_options_reach_the_library(files, capsys, monkeypatch):
    """--time-limit and the progress flag are passed on; the summary says
    whether the region met its tolerance, with units."""
    from robust_region import region

    seen = {}
    real = region.static_polygon

    def spy(stance, **kwargs):
        seen.update(kwargs)
        return real(stance, **kwargs)

    monkeypatch.setattr(region, "static_polygon", spy)
    monkeypatch.setattr("sys.stderr", _Terminal())
    out = files / "r.json"
    args = ["static", str(files / "stance.json"), "--out", str(out)]
    assert region_cli.main([*args, "--time-limit", "30"]) == 0
    assert seen["time_limit"] == 30.0 and seen["progress"] is True
    summary = capsys.readouterr().out
    assert " m^2, outer " in summary and "converged (gap" in summary
    assert "NOT" not in summary
    assert json.loads(out.read_text())["converged"] is True
    # A zero tolerance cannot be met in 5 iterations: exit 0, but said.
    assert region_cli.main([*args, "--tol", "0", "--max-iter", "5"]) == 0
    summary = capsys.readouterr().out
    assert "NOT converged (gap " in summary and "> tol 0 %" in summary
    assert json.loads(out.read_text())["converged"] is False


# -- posegen -----------------------------------------------------------------


@pytest.fixture
def scenario_files(tmp_path):
    data = json.loads((EXAMPLES / "talos_feet_hand.json").read_text())
    data["collisions"] = False
    (tmp_path / "scenario.json").write_text(json.dumps(data))
    (tmp_path / "out.json").write_text(OLD)
    (tmp_path / "a_file").write_text(OLD)
    return tmp_path, data


def _scenario(key: str, value) -> Callable[[Path, dict], Path]:
    def make(directory: Path, data: dict) -> Path:
        path = directory / "bad.json"
        path.write_text(json.dumps(dict(data, **{key: value})))
        return path

    return make


def _raw(data: bytes) -> Callable[[Path, dict], Path]:
    def make(directory: Path, _: dict) -> Path:
        path = directory / "bad.json"
        path.write_bytes(data)
        return path

    return make


SCENARIO_CASES = {
    "missing": (lambda d, _: d / "missing.json", "No such file"),
    "directory": (lambda d, _: d, "is a directory"),
    "not utf-8": (_raw(b'{"name": "caf\xe9"}'), "not UTF-8"),
    "nested": (_raw(b"[" * 100_000 + b"]" * 100_000), "nested too deeply"),
    "huge int": (
        _raw(b'{"collision_margin": 1' + b"0" * 400 + b"}"),
        "beyond the double range",
    ),
    "NaN": (_raw(b'{"collision_margin": NaN}'), "NaN is not a JSON"),
    "negative collision_margin": (
        _scenario("collision_margin", -0.01),
        "'collision_margin': expected a number >= 0",
    ),
    "unknown key": (_scenario("colisions", True), "'colisions'"),
}


@pytest.mark.parametrize("case", sorted(SCENARIO_CASES))
@pytest.mark.parametrize("command", ["solve", "compare"])
def test_unreadable_scenario(scenario_files, capsys, case, command):
    directory, data = scenario_files
    make, problem = SCENARIO_CASES[case]
    path = make(directory, data)
    out = directory / ("out.json" if command == "solve" else "cmp")
    assert posegen_cli.main([command, str(path), "--out", str(out)]) == 2
    line = _one_error_line(capsys, "posegen")
    assert str(path) in line and problem in line
    assert (directory / "out.json").read_text() == OLD
    assert command == "solve" or not out.exists()


def test_unknown_reference_posture_exits_2(scenario_files, capsys):
    """Known only from the loaded robot, still before any solve."""
    directory, data = scenario_files
    path = _scenario("reference_posture", "crouching")(directory, data)
    out = directory / "out.json"
    assert posegen_cli.main(["solve", str(path), "--out", str(out)]) == 2
    line = _one_error_line(capsys, "posegen")
    assert str(path) in line and "unknown posture 'crouching'" in line
    assert "half_sitting" in line  # the valid names
    assert out.read_text() == OLD


def test_posegen_bad_outputs(scenario_files, capsys):
    directory, _ = scenario_files
    scenario = directory / "scenario.json"
    before = scenario.read_bytes()
    cases = [
        (["solve", str(scenario), "--out", str(scenario)], "is the input"),
        (
            ["solve", str(scenario), "--out", str(directory / "no" / "R")],
            "does not exist",
        ),
        (["solve", str(scenario), "--out", str(directory)], "is a directory"),
        (
            ["compare", str(scenario), "--out", str(directory / "a_file")],
            "is a file, not a directory",
        ),
        (
            ["demo", "--out", str(directory / "a_file")],
            "is a file, not a directory",
        ),
    ]
    if UNWRITABLE.is_dir():
        cases.append(
            (
                ["solve", str(scenario), "--out", str(UNWRITABLE / "R")],
                "cannot write there",
            )
        )
    link = directory / "link.json"
    os.link(scenario, link)
    cases.append((["solve", str(scenario), "--out", str(link)], "input file"))
    for args, problem in cases:
        assert posegen_cli.main(args) == 2, args
        line = _one_error_line(capsys, "posegen")
        assert args[-1] in line and problem in line
    assert scenario.read_bytes() == before
    assert (directory / "a_file").read_text() == OLD
    assert not (directory / "no").exists()


def test_compare_refuses_to_overwrite_its_scenario(scenario_files, capsys):
    """``compare X/static.json --out X`` would replace the scenario."""
    directory, _ = scenario_files
    scenario = directory / "static.json"
    (directory / "scenario.json").rename(scenario)
    before = scenario.read_bytes()
    code = posegen_cli.main(
        ["compare", str(scenario), "--out", str(directory)]
    )
    assert code == 2
    assert "is the input file" in _one_error_line(capsys, "posegen")
    assert scenario.read_bytes() == before


def test_demo_live_interrupted_exits_130_quietly(
    tmp_path, capsys, monkeypatch
):
    """Ctrl-C in ``posegen demo --live``: one line, code 130."""

    def interrupted(path):
        raise KeyboardInterrupt

    monkeypatch.setattr("posegen.demo.compare_case", interrupted)
    code = posegen_cli.main(["demo", "--live", "--out", str(tmp_path)])
    assert code == 130
    assert _one_error_line(capsys, "posegen") == "posegen: error: interrupted"
