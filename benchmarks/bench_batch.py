"""Scale-out of robust regions: throughput on Dask versus a plain loop.

For ``N`` random stances (:func:`robust_region.examples.random_stance`,
seed 0; 1000 by default, 40 with ``--quick``) and a lozenge of 0.5 m/s^2,
all in one run:

* **plain loop**: :func:`robust_region.region.robust_polyhedron` on each
  stance in this process (the baseline);
* **batch, in process** (``workers=0``): :func:`robust_region.batch.
  run_batch` without Dask: the same regions plus parsing, serialising and
  the atomic, fsynced result files and index records;
* **Dask, 1 and 2 workers**: the same batch on a
  :class:`~dask.distributed.LocalCluster` of 1 and 2 single-threaded
  worker processes (cluster start-up timed apart).

Reported: stances per second, the scaling efficiency from 1 to 2 workers
(throughput ratio / 2), the overhead per task of the batch and of Dask
over the plain loop, the scheduler's cost per (empty) task, the peak
memory of a worker, the size of a region file and of an index record, and
from these a plan for 10^5 - 10^6 stances (written to ``SCALE.md`` beside
the JSON).

Run: ``.venv/bin/python benchmarks/bench_batch.py [--quick]``.
"""

from __future__ import annotations

import json
import os
import resource
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from common import (
    output_dir,
    print_rows,
    quick_flag,
    row,
    write_json,
    write_text_atomic,
)

from robust_region import accelerations as acc
from robust_region.batch import AccelerationSpec, read_index, run_batch
from robust_region.examples import random_stance
from robust_region.io import stance_to_dict
from robust_region.region import robust_polyhedron
from robust_region.scale import dask_client, stream

GM = 0.5  # lozenge half-width [m/s^2]
TOL = 1e-2  # relative volume gap [-]


def _stances(count: int, path: Path) -> list[Any]:
    rng = np.random.default_rng(0)
    stances = [random_stance(rng) for _ in range(count)]
    path.write_text(
        "".join(
            json.dumps({"name": f"s{i:06d}", **stance_to_dict(s)}) + "\n"
            for i, s in enumerate(stances)
        )
    )
    return stances


def _plain(stances: list[Any]) -> dict[str, Any]:
    times, errors = [], 0
    start = time.perf_counter()
    for stance in stances:
        begin = time.perf_counter()
        try:
            robust_polyhedron(stance, acc.lozenge(GM, stance.gravity), tol=TOL)
        except Exception:  # noqa: BLE001 - counted, as the batch records
            errors += 1
        times.append(time.perf_counter() - begin)
    wall = time.perf_counter() - start
    return {
        "wall_s": wall,
        "per_stance_median_s": statistics.median(times),
        "per_stance_mean_s": wall / len(stances),
        "errors": errors,
    }


def _noop(value: int) -> int:
    return value


def _worker_memory() -> int:
    """Peak resident memory of this process [bytes] (Linux: KiB units)."""
    return int(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss) * 1024


def _batch(source: Path, out: Path, workers: int) -> dict[str, Any]:
    spec = AccelerationSpec("lozenge", GM)
    if workers == 0:
        summary = run_batch(source, spec, out, tol=TOL, workers=0)
        return {"wall_s": summary.time_s, "ok": summary.ok}
    start = time.perf_counter()
    with dask_client(workers) as client:
        startup = time.perf_counter() - start
        summary = run_batch(source, spec, out, tol=TOL, client=client)
        memory = max(client.run(_worker_memory).values())
        count = 2000
        begin = time.perf_counter()
        for _ in stream(
            _noop, ((i, (i,)) for i in range(count)), client=client
        ):
            pass
        per_task = (time.perf_counter() - begin) / count
    return {
        "wall_s": summary.time_s,
        "startup_s": startup,
        "ok": summary.ok,
        "worker_peak_memory_bytes": memory,
        "empty_task_s": per_task,
    }


def _sizes(out: Path) -> dict[str, float]:
    records = read_index(out)
    files = [out / r["output"] for r in records if r["status"] == "ok"]
    index_bytes = (out / "index.jsonl").stat().st_size
    return {
        "region_file_mean_bytes": statistics.mean(
            f.stat().st_size for f in files
        ),
        "record_mean_bytes": index_bytes / len(records),
    }


def _plan(result: dict[str, Any]) -> str:
    """The 10^5 - 10^6 stances plan, from the measured numbers."""
    cpu = result["plain"]["per_stance_mean_s"]
    size = result["sizes"]["region_file_mean_bytes"]
    record = result["sizes"]["record_mean_bytes"]
    driver = result["batch_overhead_per_task_s"]
    memory = result["dask_2"]["worker_peak_memory_bytes"]
    empty = result["dask_2"]["empty_task_s"]
    lines = [
        "# Scale-out plan: 10^5 - 10^6 stances on a Dask cluster",
        "",
        "Derived by `benchmarks/bench_batch.py` from its measurements on "
        "this machine "
        f"({result['count']} random stances, lozenge {GM} m/s^2, tol "
        f"{TOL:g}).",
        "",
        "| stances | CPU-hours | region files | index | driver busy "
        "| scheduler busy |",
        "|---|---|---|---|---|---|",
    ]
    for count in (10**5, 10**6):
        lines.append(
            f"| {count:.0e} | {count * cpu / 3600:.1f} | "
            f"{count * size / 1e9:.1f} GB | {count * record / 1e6:.0f} MB "
            f"| {count * driver / 3600:.2f} h | "
            f"{count * empty / 3600:.2f} h |"
        )
    workers_needed = cpu / max(driver, empty)
    lines += [
        "",
        f"- Per stance: {cpu * 1e3:.0f} ms of one core (mean), a "
        f"{size / 1e3:.0f} kB region file, a {record:.0f} B record.",
        f"- A worker peaks at {memory / 1e6:.0f} MB resident (one thread: "
        "the SOCP solver and the geometry hold the GIL), so a 4 GB/core "
        "node runs one worker per core.",
        f"- The driver spends {driver * 1e3:.2f} ms per stance (receiving "
        "the serialised region, the atomic fsynced file and the index "
        f"line), the scheduler {empty * 1e3:.2f} ms per task: one driver "
        f"keeps about {workers_needed:.0f} workers busy. Beyond that, "
        "split the stances file and run one batch (one output directory) "
        "per driver, or write results on the workers to a shared file "
        "system.",
        "- The driver holds one small record per stance (name, hash) and "
        "at most 4 tasks per worker thread in flight: its memory does not "
        "grow with the results.",
        "- Resume reads the index and parses each recorded region file "
        "once: about the cost of reading the results, a few minutes at "
        "10^6 stances.",
    ]
    return "\n".join(lines) + "\n"


def main(quick: bool = False) -> dict[str, Any]:
    """Run the measurements, write ``bench_batch.json`` and ``SCALE.md``."""
    count = 40 if quick else 1000
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        source = base / "stances.jsonl"
        stances = _stances(count, source)
        plain = _plain(stances)
        inline = _batch(source, base / "inline", 0)
        one = _batch(source, base / "one", 1)
        two = _batch(source, base / "two", 2)
        sizes = _sizes(base / "two")
    throughput = {
        "plain": count / plain["wall_s"],
        "inline": count / inline["wall_s"],
        "dask_1": count / one["wall_s"],
        "dask_2": count / two["wall_s"],
    }
    efficiency = throughput["dask_2"] / (2 * throughput["dask_1"])
    result: dict[str, Any] = {
        "quick": quick,
        "count": count,
        "cores": os.cpu_count(),
        "plain": plain,
        "inline": inline,
        "dask_1": one,
        "dask_2": two,
        "throughput_per_s": throughput,
        "scaling_efficiency": efficiency,
        "batch_overhead_per_task_s": (inline["wall_s"] - plain["wall_s"])
        / count,
        "dask_overhead_per_task_s": (one["wall_s"] - plain["wall_s"]) / count,
        "sizes": sizes,
    }
    plan = _plan(result)
    write_text_atomic(output_dir() / "SCALE.md", plan)
    rows = [
        row(
            f"plain loop, {count} stances",
            throughput["plain"],
            "stances/s",
            lower_is_better=False,
            note=f"{plain['per_stance_median_s'] * 1e3:.0f} ms median",
        ),
        row(
            "batch in process (files, index)",
            throughput["inline"],
            "stances/s",
            lower_is_better=False,
            note=f"+{result['batch_overhead_per_task_s'] * 1e3:.2f} ms/task",
        ),
        row(
            "Dask, 1 worker",
            throughput["dask_1"],
            "stances/s",
            lower_is_better=False,
            note=f"+{result['dask_overhead_per_task_s'] * 1e3:.2f} ms/task "
            f"vs plain; start-up {one['startup_s']:.1f} s",
        ),
        row(
            "Dask, 2 workers",
            throughput["dask_2"],
            "stances/s",
            lower_is_better=False,
            note=f"start-up {two['startup_s']:.1f} s",
        ),
        row(
            "scaling efficiency 1 -> 2 workers",
            efficiency,
            "-",
            lower_is_better=False,
            note=f"{os.cpu_count()} cores; empty task "
            f"{two['empty_task_s'] * 1e3:.2f} ms",
        ),
    ]
    print_rows("Scale-out: regions of random stances", rows)
    result["rows"] = rows
    write_json("bench_batch", result)
    return result


if __name__ == "__main__":
    main(quick_flag(__doc__ or ""))
