"""Batch solves: results, index, failures as records, resume and kills."""

from __future__ import annotations

import fcntl
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

import posegen.batch
from posegen.batch import (
    INDEX_NAME,
    LOCK_NAME,
    BatchRecord,
    _unique_names,
    read_index,
    solve_batch,
)
from posegen.cli import main
from posegen.exceptions import InvalidInputError, PostureSolveError

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "posegen" / "scenarios"


def _feet(path: Path, dx: float = 0.0, **changes) -> Path:
    """talos_feet without self-collisions (a fast static solve)."""
    data = json.loads((EXAMPLES / "talos_feet.json").read_text())
    data.pop("name")
    data["collisions"] = False
    data["contacts"][1]["position"][0] += dx
    data.update(changes)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(data))
    return path


def _lines(out: Path) -> list[dict]:
    text = (out / INDEX_NAME).read_text()
    assert text.endswith("\n")
    return [json.loads(line) for line in text.splitlines()]


def _untimed(document):
    """A document without its wall times (they differ between runs)."""
    if isinstance(document, dict):
        return {
            key: _untimed(value)
            for key, value in document.items()
            if key not in ("time_s", "timings", "build_time_s", "setup_time_s")
        }
    return document


class _Counter:
    """Counts the solves of posegen.batch (and still solves)."""

    def __init__(self, monkeypatch):
        self.calls = 0
        self._solve = posegen.batch.solve_posture
        monkeypatch.setattr(posegen.batch, "solve_posture", self)

    def __call__(self, problem, **options):
        self.calls += 1
        return self._solve(problem, **options)


@pytest.fixture(scope="module")
def scenarios(tmp_path_factory):
    """Two solvable scenarios, invalid JSON and an unreachable foot."""
    base = tmp_path_factory.mktemp("scenarios")
    bad = base / "bad.json"
    bad.write_text('{"robot": "talos",')
    return [
        _feet(base / "a.json"),
        bad,
        _feet(base / "far.json", dx=2.0),
        _feet(base / "b.json", dx=-0.05),
    ]


@pytest.fixture(scope="module")
def batch(scenarios, tmp_path_factory):
    """The batch of ``scenarios`` (static), its records and directory."""
    out = tmp_path_factory.mktemp("batch") / "out"
    records = solve_batch(scenarios, out, progress=False)
    return out, records


@pytest.fixture
def done(batch, tmp_path):
    """A copy of the finished batch directory, to resume."""
    out = tmp_path / "out"
    shutil.copytree(batch[0], out)
    return out


def test_index_and_results_written(batch, scenarios, tmp_path):
    out, records = batch
    assert [r.name for r in records] == ["a", "bad", "far", "b"]
    assert [r.status for r in records] == [
        "ok",
        "ScenarioError",
        "PostureSolveError",
        "ok",
    ]
    assert [r.to_dict() for r in records] == _lines(out)
    assert read_index(out) == records
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [INDEX_NAME, LOCK_NAME, "a.json", "b.json"]
    )
    a = records[0]
    assert a.ok and a.mode == "static" and a.formulation == "region"
    assert a.output == "a.json" and a.message is None
    assert a.ipopt_status == "Solve_Succeeded" and a.accepted_by == "status"
    assert a.iterations > 0 and 0 < a.solve_time_s <= a.wall_time_s
    assert a.margin > 0  # against the lozenge of the scenario
    assert len(a.scenario_sha256) == 64 and a.scenario == str(scenarios[0])
    assert (out / "a.json").stat().st_mode & 0o777 == 0o644
    # The same document as `posegen solve --out`, timings aside.
    single = tmp_path / "a.json"
    assert main(["solve", str(scenarios[0]), "--out", str(single)]) == 0
    expected = _untimed(json.loads(single.read_text()))
    assert _untimed(json.loads((out / "a.json").read_text())) == expected


def test_failures_are_one_record_each(batch):
    out, records = batch
    bad, far = records[1], records[2]
    assert "invalid JSON" in bad.message and bad.iterations is None
    assert bad.ipopt_status is None and bad.solve_time_s is None
    # The feet cannot both reach: the contact group is violated (which
    # foot ends off its target depends on IPOPT's path).
    assert "violated: contact" in far.message and "_foot" in far.message
    assert far.ipopt_status == "Infeasible_Problem_Detected"
    assert far.iterations > 0 and far.accepted_by is None
    assert not (out / bad.output).exists() and not (out / far.output).exists()
    outputs = [line["output"] for line in _lines(out)]
    assert outputs.count("bad.json") == outputs.count("far.json") == 1


def test_resume_skips_recorded_solves(done, scenarios, monkeypatch):
    before = (done / INDEX_NAME).read_bytes()
    counter = _Counter(monkeypatch)
    records = solve_batch(scenarios, done, progress=False)
    assert counter.calls == 0 and all(r.resumed for r in records)
    assert (done / INDEX_NAME).read_bytes() == before
    # A result that no longer parses, and one that is gone, are redone;
    # so is an edited scenario.
    (done / "a.json").write_text('{"format": "posegen/pos')
    (done / "b.json").unlink()
    changed = _feet(done.parent / "b.json", dx=-0.04)
    records = solve_batch(scenarios[:3] + [changed], done, progress=False)
    assert counter.calls == 2
    assert [r.resumed for r in records] == [False, True, True, False]
    lines = _lines(done)
    assert sorted(line["output"] for line in lines) == [
        "a.json",
        "b.json",
        "bad.json",
        "far.json",
    ]
    (b,) = (line for line in lines if line["name"] == "b")
    assert b["scenario"] == str(changed) and b["status"] == "ok"
    assert json.loads((done / "a.json").read_text())["status"]
    # Failures are kept unless retried (far reaches IPOPT, bad does not).
    records = solve_batch(
        scenarios[:3] + [changed], done, progress=False, retry_failed=True
    )
    assert counter.calls == 3
    assert [r.resumed for r in records] == [True, False, False, True]
    assert len(_lines(done)) == 4


def test_torn_and_duplicate_lines_repaired(done, scenarios, monkeypatch):
    lines = (done / INDEX_NAME).read_text().splitlines(keepends=True)
    torn = lines[1] + lines[0] + lines[2] + lines[3] + lines[1][:40]
    (done / INDEX_NAME).write_text(torn)
    temporary = done / ".a.json.k1ll3d.partial"  # killed mid-write
    temporary.write_text('{"format"')
    counter = _Counter(monkeypatch)
    records = solve_batch(scenarios, done, progress=False)
    assert counter.calls == 0 and all(r.resumed for r in records)
    repaired = _lines(done)
    assert len(repaired) == 4
    assert {line["name"] for line in repaired} == {"a", "b", "bad", "far"}
    assert not temporary.exists()


def test_other_options_are_other_solves(done, scenarios, monkeypatch):
    counter = _Counter(monkeypatch)
    records = solve_batch(
        scenarios[:1], done, progress=False, max_iter=300, resume=True
    )
    assert counter.calls == 1 and records[0].solve_options == {"max_iter": 300}
    records = solve_batch(scenarios[:1], done, progress=False, resume=False)
    assert counter.calls == 2 and records[0].solve_options == {}
    assert len(_lines(done)) == 4


def test_both_modes(tmp_path, monkeypatch):
    out = tmp_path / "out"
    counter = _Counter(monkeypatch)
    plain = _feet(tmp_path / "plain.json", robust=None)
    records = solve_batch(
        [_feet(tmp_path / "a.json"), plain],
        out,
        modes=("static", "robust"),
        progress=False,
    )
    assert [(r.name, r.mode, r.status) for r in records] == [
        ("a", "static", "ok"),
        ("a", "robust", "ok"),
        ("plain", "static", "ok"),
        ("plain", "robust", "ScenarioError"),
    ]
    assert counter.calls == 3 and records[2].margin is None
    assert "missing" in records[3].message
    robust = json.loads((out / "a.robust.json").read_text())
    assert robust["mode"] == "robust" and robust["margin"] >= 1.5 - 1e-3
    assert json.loads((out / "a.static.json").read_text())["mode"] == "static"


def _fail(problem, **options):
    raise PostureSolveError("Mock_Failure", 0, None, {})


def test_names_unique_and_paths_once(tmp_path, monkeypatch):
    assert _unique_names(["x", "y", "x", "x-2", "X"]) == [
        "x",
        "y",
        "x-3",
        "x-2",
        "X-4",
    ]
    monkeypatch.setattr(posegen.batch, "solve_posture", _fail)
    first = _feet(tmp_path / "one" / "x.json")
    second = _feet(tmp_path / "two" / "x.json")
    records = solve_batch(
        [first, second, first], tmp_path / "out", progress=False
    )
    assert [r.output for r in records] == ["x.json", "x-2.json"]
    assert records[0].status == "PostureSolveError"
    assert records[0].ipopt_status == "Mock_Failure"


def test_usage_errors(tmp_path):
    scenario = _feet(tmp_path / "a.json")
    cases = [
        ([], tmp_path / "o", {}, "scenarios: no scenario file given"),
        ([tmp_path / "x.json"], tmp_path / "o", {}, "scenarios[0]: no such"),
        ([scenario], scenario, {}, "out_dir: is not a directory"),
        ([scenario], tmp_path / "o", {"modes": ()}, "modes: expected"),
        ([scenario], tmp_path / "o", {"modes": ("up",)}, "modes: expected"),
        (
            [scenario],
            tmp_path / "o",
            {"modes": ("static", "static")},
            "modes: a mode is given twice",
        ),
        ([scenario], tmp_path / "o", {"formulation": "x"}, "formulation"),
        ([scenario], tmp_path / "o", {"tol": {1, 2}}, "solve_options: not"),
    ]
    for paths, out, kwargs, message in cases:
        with pytest.raises(InvalidInputError, match=re.escape(message)):
            solve_batch(paths, out, progress=False, **kwargs)
    out = tmp_path / "busy"
    out.mkdir()
    with open(out / LOCK_NAME, "a") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        with pytest.raises(InvalidInputError, match="another posegen batch"):
            solve_batch([scenario], out, progress=False)


def test_cli_exit_codes(done, scenarios, capsys, caplog):
    assert main(["batch", *map(str, scenarios[:1]), "--out", str(done)]) == 0
    output = capsys.readouterr()
    assert "1 solves: 1 ok, 0 failed" in output.out
    assert "posegen batch: 100%" in output.err  # the progress bar
    argv = ["batch", *map(str, scenarios), "--out", str(done)]
    assert main([*argv, "--no-progress"]) == 1
    output = capsys.readouterr()
    summary = output.out
    assert "posegen batch" not in output.err
    assert "2 ok, 2 failed, 4 of them from an earlier run" in summary
    assert "--retry-failed" in summary
    warnings = [r.getMessage() for r in caplog.records]
    assert any(m.startswith("bad (static): ScenarioError") for m in warnings)
    caplog.clear()
    missing = done / "missing.json"
    assert main(["batch", str(missing), "--out", str(done)]) == 2
    (message,) = [r.getMessage() for r in caplog.records]
    assert message.startswith("scenarios[0]: no such file")
    index = str(done / INDEX_NAME)
    assert main(["batch", str(scenarios[0]), "--out", index]) == 2
    with pytest.raises(SystemExit) as exit_info:
        main(["batch", "--out", str(done)])
    assert exit_info.value.code == 2


def test_record_round_trip_rejects_other_objects(batch):
    record = batch[1][0]
    assert BatchRecord.from_dict(record.to_dict()) == record
    for data in ({}, [], {**record.to_dict(), "mode": "fast"}):
        with pytest.raises(ValueError, match="not a batch record"):
            BatchRecord.from_dict(data)


def test_killed_batch_resumes(tmp_path):
    """SIGKILL after the first record; the rerun completes the batch."""
    paths = [_feet(tmp_path / f"s{i}.json", dx=-0.01 * i) for i in range(5)]
    out = tmp_path / "out"
    index = out / INDEX_NAME
    command = [sys.executable, "-m", "posegen.cli", "batch"]
    process = subprocess.Popen(
        [*command, *map(str, paths), "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=tmp_path,
    )
    deadline = time.monotonic() + 60.0
    try:
        while not (index.exists() and index.read_bytes().count(b"\n")):
            assert process.poll() is None, "the batch ended before a record"
            assert time.monotonic() < deadline, "no record within 60 s"
            time.sleep(0.01)
        os.kill(process.pid, signal.SIGKILL)
    finally:
        process.kill()
        process.wait()
    assert process.returncode == -signal.SIGKILL
    killed = [record.to_dict() for record in read_index(out)]
    assert 1 <= len(killed) < len(paths), "killed after the batch ended"
    assert main(["batch", *map(str, paths), "--out", str(out)]) == 0
    lines = _lines(out)
    assert sorted(line["name"] for line in lines) == [
        f"s{i}" for i in range(5)
    ]
    assert lines[: len(killed)] == killed  # the first ones were kept
    for line in lines:
        assert line["status"] == "ok"
        document = json.loads((out / line["output"]).read_text())
        assert document["format"] == "posegen/posture-v1"
    assert not list(out.glob(".*.partial"))


def test_dask_workers_equal_in_process(tmp_path):
    """posegen batch on a 2-worker LocalCluster: same postures, each
    worker loads the robot once."""
    pytest.importorskip("distributed")
    from robust_region.scale import dask_client

    paths = [_feet(tmp_path / f"d{i}.json", dx=-0.02 * i) for i in range(4)]
    paths.append(_feet(tmp_path / "far.json", dx=2.0))
    local = solve_batch(paths, tmp_path / "local", progress=False)
    with dask_client(workers=2) as client:
        remote = solve_batch(
            paths, tmp_path / "remote", progress=False, client=client
        )

        def robots_loaded():
            import robots.loader

            return len(robots.loader._ROBOTS)

        loaded = client.run(robots_loaded)
    assert [r.name for r in remote] == [r.name for r in local]
    assert [r.status for r in remote] == [r.status for r in local]
    assert remote[-1].status != "ok"
    for a, b in zip(local, remote, strict=True):
        if a.ok:
            left = json.loads((tmp_path / "local" / a.output).read_text())
            right = json.loads((tmp_path / "remote" / b.output).read_text())
            assert _untimed(left) == _untimed(right)
    assert sorted(loaded.values()) in ([1, 1], [0, 1])
    assert len(_lines(tmp_path / "remote")) == 5
