"""robust_region.batch on a 2-worker Dask LocalCluster, and its resume."""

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

from robust_region import accelerations as acc
from robust_region.batch import (
    AccelerationSpec,
    compute_regions,
    read_index,
    run_batch,
)
from robust_region.examples import random_stance
from robust_region.exceptions import FormatError, InvalidInputError
from robust_region.io import load_region, stance_to_dict
from robust_region.region import robust_polyhedron
from robust_region.scale import dask_client
from robust_region.stance import Stance

pytest.importorskip("distributed")

SPEC = AccelerationSpec("lozenge", 0.5)
TOL = 3e-2


def _stances(count: int, seed: int = 0) -> dict[str, Stance]:
    rng = np.random.default_rng(seed)
    return {f"s{i:03d}": random_stance(rng) for i in range(count)}


def _impossible() -> Stance:
    """Point contacts on a 45 degree slope with friction 0.1: no
    equilibrium at all."""
    normal = (np.sqrt(0.5), 0.0, np.sqrt(0.5))
    return Stance.from_arrays(
        50.0,
        (0, 0, -9.81),
        [(0, 0, 0), (0.2, 0, 0), (0, 0.2, 0), (0.2, 0.2, 0.05)],
        [normal] * 4,
        0.1,
        com_ball=((0, 0, 0.5), 1.0),
    )


def _reference(stance: Stance):
    """The single-process route: the library's own function, directly."""
    try:
        return robust_polyhedron(
            stance, acc.lozenge(0.5, stance.gravity), tol=TOL
        )
    except Exception as exn:  # noqa: BLE001 - compared by class name
        return type(exn).__name__


@pytest.fixture(scope="module")
def client():
    with dask_client(workers=2) as client:
        yield client


def _write_stances(path: Path, stances: dict[str, Stance], extra=()) -> None:
    lines = [
        json.dumps({"name": name, **stance_to_dict(stance)})
        for name, stance in stances.items()
    ]
    path.write_text("\n".join([*lines, *extra]) + "\n")


def test_results_equal_single_process(client):
    stances = _stances(10)
    stances["impossible"] = _impossible()
    results = {
        r.name: r
        for r in compute_regions(stances, SPEC, tol=TOL, client=client)
    }
    assert set(results) == set(stances)
    for name, stance in stances.items():
        expected = _reference(stance)
        result = results[name]
        if isinstance(expected, str):
            assert result.status == expected
            assert result.region is None and result.message
        else:
            assert result.ok, result.message
            np.testing.assert_allclose(
                result.region.inner.vertices, expected.inner.vertices
            )
            assert result.region.measure_outer == pytest.approx(
                expected.measure_outer
            )
    assert results["impossible"].status == "NoEquilibriumError"


def test_worker_killed_mid_run_loses_no_stance(client):
    stances = _stances(30, seed=1)
    pids = list(client.run(os.getpid).values())
    seen = []
    for result in compute_regions(stances, SPEC, tol=TOL, client=client):
        if not seen:  # both workers are busy: kill one of them
            os.kill(pids[0], signal.SIGKILL)
        seen.append(result)
    names = [r.name for r in seen]
    assert sorted(names) == sorted(stances)  # none lost, none twice
    assert all(r.status != "KilledWorker" for r in seen)
    for result in seen[::7]:
        expected = _reference(stances[result.name])
        if result.ok:
            assert result.region.measure_inner == pytest.approx(
                expected.measure_inner
            )
    client.wait_for_workers(2, timeout=60)  # the nanny restarted it


def test_batch_directory_and_resume(client, tmp_path):
    stances = _stances(6, seed=2)
    stances["impossible"] = _impossible()
    source = tmp_path / "stances.jsonl"
    _write_stances(source, stances, extra=['{"name": "broken", "mass": 1}'])
    out = tmp_path / "out"
    summary = run_batch(source, SPEC, out, tol=TOL, client=client)
    assert summary.total == 8 and summary.computed == 8
    records = read_index(out)
    assert sorted(r["name"] for r in records) == sorted([*stances, "broken"])
    by_name = {r["name"]: r for r in records}
    assert by_name["impossible"]["status"] == "NoEquilibriumError"
    assert by_name["broken"]["status"] == "FormatError"
    assert "missing key" in by_name["broken"]["message"]
    for name in stances:
        record = by_name[name]
        if record["status"] != "ok":
            continue
        region = load_region(out / record["output"])
        expected = _reference(stances[name])
        assert region.measure_inner == pytest.approx(expected.measure_inner)
        assert record["measure_outer"] == pytest.approx(region.measure_outer)
        assert record["gap"] == pytest.approx(region.relative_gap)
        assert record["converged"] == (region.relative_gap <= TOL)
    assert not (out / "impossible.json").exists()
    # Resume: nothing recomputed, nothing duplicated.
    again = run_batch(source, SPEC, out, tol=TOL, workers=0)
    assert again.computed == 0 and again.resumed == 8
    assert len((out / "index.jsonl").read_text().splitlines()) == 8
    # A corrupted result is recomputed; other options recompute all.
    first_ok = next(r for r in records if r["status"] == "ok")
    (out / first_ok["output"]).write_text("{")
    third = run_batch(source, SPEC, out, tol=TOL, workers=0)
    assert third.computed == 1
    assert load_region(out / first_ok["output"]).measure_inner > 0
    lines = (out / "index.jsonl").read_text().splitlines()
    assert len(lines) == 8
    assert len({json.loads(line)["name"] for line in lines}) == 8


def test_bad_batch_inputs(tmp_path):
    source = tmp_path / "stances.jsonl"
    one = stance_to_dict(_stances(1)["s000"])
    source.write_text(
        json.dumps({"name": "a", **one})
        + "\n"
        + json.dumps({"name": "a", **one})
    )
    with pytest.raises(FormatError, match="also line 1"):
        run_batch(source, SPEC, tmp_path / "out", workers=0)
    source.write_text(json.dumps({"name": "../up", **one}))
    with pytest.raises(FormatError, match="file-name safe"):
        run_batch(source, SPEC, tmp_path / "out", workers=0)
    source.write_text("\n\n")
    with pytest.raises(FormatError, match="no stance"):
        run_batch(source, SPEC, tmp_path / "out", workers=0)
    with pytest.raises(InvalidInputError, match="--ball"):
        run_batch(source, SPEC, tmp_path / "out", method="bounds", workers=0)
    with pytest.raises(InvalidInputError):
        run_batch(
            source, AccelerationSpec("lozenge", -1.0), tmp_path, workers=0
        )


def test_no_dask_import_unless_batch_is_used():
    code = (
        "import sys, robust_region, robust_region.cli, robust_region.batch, "
        "posegen.cli, posegen.batch\n"
        "assert 'distributed' not in sys.modules, 'distributed imported'\n"
        "assert 'dask' not in sys.modules, 'dask imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_driver_killed_and_restarted_resumes(tmp_path):
    """SIGKILL of the driver (and its local cluster) mid-batch, rerun."""
    stances = _stances(16, seed=3)
    source = tmp_path / "stances.jsonl"
    _write_stances(source, stances)
    out = tmp_path / "out"
    command = [
        sys.executable,
        "-m",
        "robust_region",
        "batch",
        str(source),
        "--lozenge",
        "0.5",
        "--tol",
        str(TOL),
        "--workers",
        "2",
        "--out",
        str(out),
    ]
    process = subprocess.Popen(
        command,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    index = out / "index.jsonl"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if index.exists() and len(index.read_text().splitlines()) >= 4:
            break
        time.sleep(0.05)
    os.killpg(process.pid, signal.SIGKILL)
    process.wait(timeout=30)
    done_before = len(read_index(out))
    assert 4 <= done_before < len(stances)
    finished = subprocess.run(
        [*command, "--quiet"], capture_output=True, text=True, timeout=300
    )
    assert finished.returncode == 0, finished.stderr
    assert "resumed" in finished.stdout
    lines = index.read_text().splitlines()
    names = [json.loads(line)["name"] for line in lines]
    assert sorted(names) == sorted(stances)  # no loss, no duplicate
    for record in map(json.loads, lines):
        if record["status"] == "ok":
            assert load_region(out / record["output"]).measure_inner > 0
    assert not list(out.glob(".*.partial"))
