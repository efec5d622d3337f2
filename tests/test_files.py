"""Safe files (robust_region.files): atomic writes, one reading layer."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from robust_region.exceptions import FormatError, InvalidInputError
from robust_region.files import (
    TEMPORARY_SUFFIX,
    check_output,
    make_directory,
    parse_json,
    read_json,
    read_points,
    read_text,
    refuse_same_file,
    remove_temporaries,
    replace_atomic,
    write_json,
    write_npy,
    write_text,
)

OLD = "the old content\n"


def _temporaries(directory: Path) -> list[Path]:
    return sorted(directory.glob(f".*{TEMPORARY_SUFFIX}"))


@pytest.fixture
def old_file(tmp_path):
    path = tmp_path / "result.json"
    path.write_text(OLD)
    return path


# -- atomic writes -----------------------------------------------------------


def test_write_text_replaces_and_leaves_no_temporary(old_file):
    assert write_text(old_file, "new\n") == old_file
    assert old_file.read_text() == "new\n"
    assert _temporaries(old_file.parent) == []
    assert (old_file.stat().st_mode & 0o777) == 0o644


def test_writer_failing_midway_keeps_the_old_file(old_file):
    """The writer has written part of the content when it fails."""

    def torn(temporary: Path) -> None:
        with open(temporary, "w") as stream:
            stream.write('{"half": ')
            stream.flush()
            raise RuntimeError("disk gone")

    with pytest.raises(RuntimeError, match="disk gone"):
        replace_atomic(old_file, torn)
    assert old_file.read_text() == OLD
    assert _temporaries(old_file.parent) == []


def test_os_error_midway_is_one_input_error(old_file):
    def full(temporary: Path) -> None:
        temporary.write_text("partial")
        raise OSError(28, "No space left on device")

    with pytest.raises(InvalidInputError) as info:
        replace_atomic(old_file, full)
    message = str(info.value)
    assert "No space left on device" in message and str(old_file) in message
    assert "\n" not in message
    assert old_file.read_text() == OLD
    assert _temporaries(old_file.parent) == []


#: Child process: replace TARGET by 40 MB written in 1 MB chunks, saying
#: "started" after the first chunk, slowly enough to be killed mid-way.
_KILLED_WRITER = """
import sys, time
from robust_region.files import replace_atomic

target = sys.argv[1]

def write(temporary):
    with open(temporary, "w") as stream:
        for chunk in range(40):
            stream.write("x" * 2**20)
            stream.flush()
            if chunk == 0:
                print("started", flush=True)
            time.sleep(0.05)

replace_atomic(target, write)
"""


def test_sigkill_midway_keeps_the_old_file(old_file):
    """A write killed mid-way leaves the old file whole; the temporary it
    leaves is found and removed by remove_temporaries."""
    child = subprocess.Popen(
        [sys.executable, "-c", _KILLED_WRITER, str(old_file)],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert child.stdout is not None
        assert child.stdout.readline().strip() == "started"
        time.sleep(0.1)
        child.send_signal(signal.SIGKILL)
    finally:
        child.wait(10)
    assert child.returncode == -signal.SIGKILL
    assert old_file.read_text() == OLD
    leftovers = _temporaries(old_file.parent)
    assert len(leftovers) == 1 and leftovers[0].stat().st_size >= 2**20
    assert leftovers[0].name.startswith(f".{old_file.name}.")
    assert remove_temporaries(old_file.parent) == 1
    assert _temporaries(old_file.parent) == []
    assert old_file.read_text() == OLD


def test_write_json_is_strict_and_keeps_the_old_file(old_file):
    with pytest.raises(InvalidInputError, match="not strict JSON"):
        write_json(old_file, {"margin": float("-inf")})
    assert old_file.read_text() == OLD
    write_json(old_file, {"margin": None})
    assert json.loads(old_file.read_text()) == {"margin": None}


@pytest.mark.parametrize("check", [check_output, write_text])
def test_unwritable_outputs(tmp_path, check):
    def call(path):
        return check(path) if check is check_output else check(path, "x")

    with pytest.raises(InvalidInputError, match="is a directory"):
        call(tmp_path)
    missing = tmp_path / "missing" / "out.json"
    with pytest.raises(InvalidInputError, match="does not exist"):
        call(missing)
    assert not missing.parent.exists()
    if Path("/sys").is_dir():  # not writable, even by root
        with pytest.raises(InvalidInputError, match="cannot write there"):
            call(Path("/sys/robust_region_test.json"))
    assert _temporaries(tmp_path) == []


def test_check_output_writes_nothing(tmp_path):
    out = tmp_path / "new.json"
    assert check_output(out) == out
    assert list(tmp_path.iterdir()) == []


def test_write_npy_writes_exactly_the_path(tmp_path):
    mask = np.array([True, False, True])
    out = tmp_path / "mask"
    assert write_npy(out, mask) == out
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mask"]
    assert np.array_equal(np.load(out), mask)


def test_make_directory(tmp_path):
    nested = tmp_path / "a" / "b"
    assert make_directory(nested) == nested and nested.is_dir()
    (tmp_path / "file").write_text("x")
    with pytest.raises(InvalidInputError, match="is a file, not a dir"):
        make_directory(tmp_path / "file")
    with pytest.raises(InvalidInputError, match="cannot create"):
        make_directory(tmp_path / "file" / "sub")


# -- same file ---------------------------------------------------------------


def test_refuse_same_file(tmp_path, monkeypatch):
    stance = tmp_path / "stance.json"
    stance.write_text("{}")
    other = tmp_path / "other.json"
    refuse_same_file(other, [stance, None])  # different files: fine
    with pytest.raises(InvalidInputError, match="is the input file"):
        refuse_same_file(stance, [None, stance])
    # Another spelling of the same path.
    (tmp_path / "sub").mkdir()
    with pytest.raises(InvalidInputError, match="would be overwritten"):
        refuse_same_file(tmp_path / "sub" / ".." / "stance.json", [stance])
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InvalidInputError):
        refuse_same_file(Path("stance.json"), [stance])
    # A hard link: another path, the same file.
    link = tmp_path / "link.json"
    os.link(stance, link)
    with pytest.raises(InvalidInputError) as info:
        refuse_same_file(link, [stance])
    assert str(link) in str(info.value) and str(stance) in str(info.value)
    symlink = tmp_path / "symlink.json"
    symlink.symlink_to(stance)
    with pytest.raises(InvalidInputError):
        refuse_same_file(symlink, [stance])


# -- reading -----------------------------------------------------------------


@pytest.mark.parametrize(
    "data, problem",
    [
        (b"\xff\xfe{}", "not UTF-8"),
        (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
        (b'{"mass": 1' + b"0" * 400 + b"}", "beyond the double range"),
        (b'{"mass": 1' + b"0" * 5000 + b"}", "invalid JSON"),
        (b'{"mass": 1e999}', "beyond the double range"),
        (b'{"mass": NaN}', "NaN is not a JSON number"),
        (b'{"mass": -Infinity}', "-Infinity is not a JSON number"),
        (b'{"mass": }', "invalid JSON"),
    ],
)
def test_read_json_failures_are_one_format_error(tmp_path, data, problem):
    path = tmp_path / "bad.json"
    path.write_bytes(data)
    with pytest.raises(FormatError) as info:
        read_json(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and problem in message
    assert "\n" not in message and info.value.key == str(path)


def test_read_missing_and_directory(tmp_path):
    with pytest.raises(FormatError, match="cannot read it: No such file"):
        read_text(tmp_path / "missing.json")
    with pytest.raises(FormatError, match="is a directory"):
        read_json(tmp_path)


def test_parse_json_keeps_good_numbers():
    assert parse_json('{"a": 1e308, "b": -2, "c": [0.5]}') == {
        "a": 1e308,
        "b": -2,
        "c": [0.5],
    }


def _npy(tmp_path, array, name="p.npy", **kwargs):
    path = tmp_path / name
    with open(path, "wb") as stream:
        np.save(stream, array, **kwargs)
    return path


@pytest.mark.parametrize(
    "make, problem",
    [
        (lambda d: _npz(d), "is an .npz archive"),
        (lambda d: _npy(d, np.zeros((0, 3))), "holds no points"),
        (lambda d: _npy(d, np.ones((2, 3)) + 1j), "complex values"),
        (
            lambda d: _npy(
                d, np.array([[1, 2, 3]], dtype=object), allow_pickle=True
            ),
            "object dtype",
        ),
        (lambda d: _npy(d, np.ones((2, 3), bool)), "dtype bool"),
        (lambda d: _npy(d, np.array([["a", "b", "c"]])), "dtype <U1"),
        (lambda d: _npy(d, np.ones((2, 2))), "expected shape (N, 3)"),
        (lambda d: _npy(d, np.ones(3)), "got (3,)"),
        (
            lambda d: _npy(d, np.array([[0, 0, 0], [0, np.nan, 0.0]])),
            "1 points with non-finite coordinates (the first is row 1)",
        ),
        (lambda d: _text(d, "1 2 3\n"), "not a .npy file"),
        (lambda d: _truncated(d), "not a valid .npy file"),
        (lambda d: d, "is a directory"),
        (lambda d: d / "missing.npy", "cannot read it"),
    ],
)
def test_read_points_refuses(tmp_path, make, problem):
    path = make(tmp_path)
    with pytest.raises(FormatError) as info:
        read_points(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and problem in message


def _npz(directory: Path) -> Path:
    path = directory / "p.npz"
    np.savez(path, points=np.zeros((3, 3)))
    return path


def _text(directory: Path, text: str) -> Path:
    path = directory / "p.npy"
    path.write_text(text)
    return path


def _truncated(directory: Path) -> Path:
    path = _npy(directory, np.ones((100, 3)))
    path.write_bytes(path.read_bytes()[:200])
    return path


def test_read_points_converts_real_numbers(tmp_path):
    points = read_points(
        _npy(tmp_path, np.arange(6, dtype=np.float32).reshape(2, 3))
    )
    assert points.dtype == np.float64
    assert np.array_equal(points, [[0, 1, 2], [3, 4, 5]])
    ints = read_points(_npy(tmp_path, np.arange(6).reshape(2, 3)))
    assert ints.dtype == np.float64 and ints[1, 2] == 5.0
