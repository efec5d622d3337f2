"""Solve many scenario files, in this process or on Dask, resumably.

:func:`solve_batch` solves every scenario file in the static and/or
robust mode and writes, in an output directory ``DIR``:

- one ``posegen/posture-v1`` document per solve, as ``posegen solve
  --out`` writes it: ``DIR/<name>.json``, or ``DIR/<name>.static.json``
  and ``DIR/<name>.robust.json`` when both modes are solved. ``<name>``
  is the scenario file stem; later files with an already used stem get
  ``-2``, ``-3``, ... in the order given;
- ``DIR/index.jsonl``: one JSON record (:class:`BatchRecord`) per solve,
  ``"status": "ok"`` or the class name of the error that stopped it;
- ``DIR/.index.lock``, locked (``flock``) while a batch writes ``DIR``
  (:class:`robust_region.store.ResultStore`).

By default everything stays in one process, so the robot models
(:func:`robots.load_robot`) and their symbolic kinematics are built once
for all scenarios; with ``workers`` / ``scheduler`` / ``client`` the
solves run on a Dask cluster (:mod:`robust_region.scale`), each worker
process building each robot once, and the driver writes the results as
they complete. Result files are replaced atomically (a temporary file in
``DIR``, fsync, :func:`os.replace`) before their record is appended, and
each record is flushed and fsynced as one line: a killed batch loses at
most the solves in progress. Rerunning the same batch resumes it: a
solve whose record matches (same scenario content, mode, formulation and
solver options) is skipped, if ``ok`` when its result file still parses,
and if failed unless failures are retried. A record is never duplicated,
and a torn last line (a kill during the write) is dropped.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal, get_args

from robots.exceptions import RobotsError
from robust_region.exceptions import InvalidInputError as RegionInputError
from robust_region.exceptions import RobustRegionError
from robust_region.files import read_json
from robust_region.scale import TaskLost, stream
from robust_region.store import (
    INDEX_NAME,
    LOCK_NAME,
    ResultStore,
    read_records,
)

from .exceptions import InvalidInputError, PosegenError, PostureSolveError
from .problem import Formulation
from .result import POSTURE_FORMAT, json_text, scenario_document
from .scenario import load_scenario
from .solve import solve_posture

__all__ = [
    "INDEX_NAME",
    "LOCK_NAME",
    "BatchRecord",
    "Mode",
    "read_index",
    "solve_batch",
]

logger = logging.getLogger(__name__)

#: Kind of posture of a solve.
Mode = Literal["static", "robust"]

#: Errors of one scenario that become a record instead of stopping the
#: batch (anything else is a bug and propagates).
_SCENARIO_ERRORS = (PosegenError, RobustRegionError, RobotsError)


@dataclass(frozen=True)
class BatchRecord:
    """The outcome of one solve of a batch: one line of ``index.jsonl``.

    Attributes:
        name: Name of the solve in the batch (scenario file stem, made
            unique).
        scenario: Path of the scenario file, as given.
        scenario_sha256: SHA-256 of the scenario file's bytes (hex).
        mode: ``"static"`` or ``"robust"``.
        formulation: ``"region"`` or ``"direct"``.
        solve_options: Options passed to
            :func:`~posegen.solve.solve_posture` (JSON values).
        status: ``"ok"``, or the class name of the error (e.g.
            ``"ScenarioError"``, ``"PostureSolveError"``).
        message: Error text (None when ok).
        output: Result file, relative to the output directory; it exists
            only when ``status`` is ``"ok"``.
        ipopt_status: IPOPT ``return_status`` (or our reason of a failed
            solve), None if IPOPT did not run.
        iterations: IPOPT iterations, None if IPOPT did not run.
        accepted_by: ``"status"`` or ``"residuals"``
            (:attr:`~posegen.solve.PostureSolution.accepted_by`), None on
            failure.
        solve_time_s: Wall time of the solve [s] (solver creation
            excluded), None on failure.
        wall_time_s: Wall time of the whole scenario [s]: loading,
            building, solving, margin and writing.
        margin: Robustness margin of the posture [m/s^2] against the
            scenario's G, None without G or on failure.
        resumed: True when the record comes from the index of an earlier
            run (not written to the index).
    """

    name: str
    scenario: str
    scenario_sha256: str
    mode: Mode
    formulation: Formulation
    solve_options: Mapping[str, Any]
    status: str
    message: str | None
    output: str
    ipopt_status: str | None
    iterations: int | None
    accepted_by: str | None
    solve_time_s: float | None
    wall_time_s: float
    margin: float | None
    resumed: bool = field(default=False, compare=False)

    @property
    def ok(self) -> bool:
        """Whether the solve succeeded (its result file was written)."""
        return self.status == "ok"

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of the record (without ``resumed``)."""
        data = asdict(self)
        del data["resumed"]
        data["solve_options"] = dict(self.solve_options)
        return data

    @classmethod
    def from_dict(cls, data: Any) -> BatchRecord:
        """Parse a record written by :meth:`to_dict`.

        Args:
            data: The decoded JSON object.

        Returns:
            The record, with ``resumed=True``.

        Raises:
            ValueError: If ``data`` is not a record object.
        """
        names = {f.name for f in fields(cls)} - {"resumed"}
        if not isinstance(data, dict) or set(data) != names:
            raise ValueError(f"not a batch record: {data!r}")
        if data["mode"] not in get_args(Mode) or not isinstance(
            data["solve_options"], dict
        ):
            raise ValueError(f"not a batch record: {data!r}")
        for key in ("name", "scenario", "scenario_sha256", "status", "output"):
            if not isinstance(data[key], str):
                raise ValueError(f"record key {key!r}: expected a string")
        return cls(**data, resumed=True)


@dataclass(frozen=True)
class _Job:
    """One solve to do: a scenario file in one mode."""

    name: str
    path: Path
    sha256: str
    mode: Mode
    output: str


def solve_batch(
    scenarios: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    modes: Sequence[Mode] = ("static",),
    formulation: Formulation = "region",
    resume: bool = True,
    retry_failed: bool = False,
    progress: bool = True,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    **solve_options: Any,
) -> list[BatchRecord]:
    """Solve scenario files into a directory of results and an index.

    See the module documentation for the directory layout. Solves run in
    the order given (both modes of a scenario in a row), each as
    ``posegen solve`` would: :meth:`~posegen.scenario.Scenario.build`,
    :func:`~posegen.solve.solve_posture`, then the robustness margin when
    the scenario has a G.

    Args:
        scenarios: Scenario JSON files. A path given twice is solved once.
        out_dir: Output directory (created if missing).
        modes: Postures to solve per scenario, ``"static"`` and/or
            ``"robust"`` (the latter needs the scenario's ``robust``
            key).
        formulation: ``"region"`` or ``"direct"`` (robust posture).
        resume: Skip the solves already in the index with the same
            scenario content (SHA-256), mode, formulation and
            ``solve_options``: those ``ok`` whose result file parses, and
            the failed ones unless ``retry_failed``. False re-solves them
            all (replacing their records).
        retry_failed: Re-solve the solves whose record is a failure.
        progress: Show a progress bar (tqdm) on stderr.
        workers: Solve on a new local Dask cluster of this many worker
            processes (each loads a robot once); None with no
            ``scheduler`` or ``client``: in this process, in order.
        scheduler: Address of a running Dask scheduler to solve on.
            Scenario files (and the robot description files they name)
            must be readable at the same paths on the workers.
        client: An existing :class:`dask.distributed.Client`.
        **solve_options: More :func:`~posegen.solve.solve_posture`
            arguments (e.g. ``max_iter=100``); JSON values, since they
            are recorded.

    Returns:
        One record per solve, in the order of the solves; the ones kept
        from an earlier run have ``resumed=True``.

    Raises:
        InvalidInputError: If there is no scenario, a scenario file does
            not exist, ``out_dir`` is not a directory, a mode, the
            formulation or an option is invalid, or another batch is
            writing ``out_dir``.
        ScaleError: Dask is missing or the cluster unreachable.
    """
    paths = [Path(p) for p in scenarios]
    if not paths:
        raise InvalidInputError("scenarios", paths, "no scenario file given")
    modes = tuple(modes)
    if not modes or any(m not in get_args(Mode) for m in modes):
        raise InvalidInputError(
            "modes", modes, "expected 'static' and/or 'robust'"
        )
    if len(set(modes)) != len(modes):
        raise InvalidInputError("modes", modes, "a mode is given twice")
    if formulation not in get_args(Formulation):
        raise InvalidInputError(
            "formulation", formulation, "expected 'region' or 'direct'"
        )
    options = _json_options(solve_options)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise InvalidInputError("out_dir", str(out), "is not a directory")
    jobs = _jobs(paths, modes)
    store = ResultStore(out, key="output", tool="posegen batch")
    try:
        store.__enter__()
    except RegionInputError as exn:  # ours, rooted in PosegenError
        raise InvalidInputError(exn.field, exn.value, exn.reason) from exn
    try:
        if resume:
            store.keep(
                _stands(
                    store,
                    {job.output: job for job in jobs},
                    formulation,
                    options,
                    retry_failed,
                )
            )
        else:
            outputs = {job.output for job in jobs}
            store.keep(lambda record: record["output"] not in outputs)
        if client is not None or (workers is None and scheduler is None):
            return _run(store, jobs, formulation, options, progress, client)
        from robust_region.scale import dask_client

        with dask_client(workers, scheduler) as cluster:
            return _run(store, jobs, formulation, options, progress, cluster)
    finally:
        store.__exit__(None, None, None)


def read_index(path: str | os.PathLike[str]) -> list[BatchRecord]:
    """The records of an index file, in file order.

    Lines that are not records (a torn last line of a killed batch) are
    skipped; of several records of one output file, the last is kept.

    Args:
        path: The ``index.jsonl`` file (or its directory).

    Returns:
        The records, with ``resumed=True`` (empty if the file is
        missing).
    """
    path = Path(path)
    if path.is_dir():
        path = path / INDEX_NAME
    records = []
    for data in read_records(path, "output")[0].values():
        try:
            records.append(BatchRecord.from_dict(data))
        except (TypeError, ValueError):
            logger.info("%s: dropping a record of another kind", path)
    return records


def _json_options(options: Mapping[str, Any]) -> dict[str, Any]:
    """The solver options, checked to round-trip through JSON."""
    try:
        text = json.dumps(options, sort_keys=True, allow_nan=False)
    except (TypeError, ValueError) as exn:
        raise InvalidInputError(
            "solve_options", dict(options), f"not JSON values ({exn})"
        ) from exn
    decoded: dict[str, Any] = json.loads(text)
    return decoded


def _jobs(paths: Sequence[Path], modes: Sequence[Mode]) -> list[_Job]:
    """The solves of a batch, with unique names and hashed scenarios."""
    unique: list[tuple[Path, str]] = []
    seen: set[Path] = set()
    for index, path in enumerate(paths):
        key = f"scenarios[{index}]"
        if not path.is_file():
            raise InvalidInputError(key, str(path), "no such file")
        resolved = path.resolve()
        if resolved in seen:
            continue
        try:
            content = path.read_bytes()
        except OSError as exn:
            raise InvalidInputError(
                key, str(path), f"cannot read it: {exn}"
            ) from exn
        seen.add(resolved)
        unique.append((path, hashlib.sha256(content).hexdigest()))
    names = _unique_names([path.stem for path, _ in unique])
    jobs = []
    for (path, sha256), name in zip(unique, names, strict=True):
        for mode in modes:
            output = (
                f"{name}.json" if len(modes) == 1 else f"{name}.{mode}.json"
            )
            jobs.append(_Job(name, path, sha256, mode, output))
    return jobs


def _unique_names(stems: Sequence[str]) -> list[str]:
    """File stems made unique (case-insensitively) by ``-2``, ``-3``...

    The first file of a stem keeps it; the next ones take the first free
    suffix that is no other file's stem, so that names depend only on the
    order of the files.
    """
    taken = {stem.casefold() for stem in stems}
    used: set[str] = set()
    names = []
    for stem in stems:
        name = stem
        if stem.casefold() in used:
            suffix = 2
            while f"{stem}-{suffix}".casefold() in taken:
                suffix += 1
            name = f"{stem}-{suffix}"
            taken.add(name.casefold())
        used.add(name.casefold())
        names.append(name)
    return names


def _stands(
    store: ResultStore,
    jobs: Mapping[str, _Job],
    formulation: str,
    options: Mapping[str, Any],
    retry_failed: bool,
) -> Callable[[dict[str, Any]], bool]:
    """Whether an old record of the index still stands (resume)."""

    def stands(data: dict[str, Any]) -> bool:
        try:
            record = BatchRecord.from_dict(data)
        except (TypeError, ValueError):
            return False
        job = jobs.get(record.output)
        if job is None:
            return True  # another batch's solve: not ours to drop
        same = (
            record.scenario_sha256 == job.sha256
            and record.mode == job.mode
            and record.formulation == formulation
            and dict(record.solve_options) == dict(options)
        )
        if not same:
            return False
        if record.ok:
            return _result_parses(store.directory / job.output)
        return not retry_failed

    return stands


def _result_parses(path: Path) -> bool:
    """Whether a result file is a readable posture document."""
    try:
        document = read_json(path)
    except RobustRegionError:
        return False
    return isinstance(document, dict) and (
        document.get("format") == POSTURE_FORMAT
    )


def _run(
    store: ResultStore,
    jobs: Sequence[_Job],
    formulation: Formulation,
    options: Mapping[str, Any],
    progress: bool,
    client: Any,
) -> list[BatchRecord]:
    """Solve the jobs without a standing record, recording each."""
    from tqdm import tqdm

    kept = {
        job.output: BatchRecord.from_dict(store.records[job.output])
        for job in jobs
        if job.output in store.records
    }
    finished: dict[str, BatchRecord] = dict(kept)
    counts = {"ok": 0, "failed": 0}
    for record in kept.values():
        counts["ok" if record.ok else "failed"] += 1
    tasks = (
        (job, (job, formulation, dict(options)))
        for job in jobs
        if job.output not in kept
    )
    with tqdm(
        total=len(jobs),
        initial=len(kept),
        desc="posegen batch",
        unit="solve",
        file=sys.stderr,
        disable=not progress,
        dynamic_ncols=True,
    ) as bar:
        for job, result in stream(_solve_task, tasks, client=client):
            if isinstance(result, TaskLost):
                record, text = (
                    _failure(job, formulation, options, result, 0.0),
                    None,
                )
            else:
                record, text = result
            if text is None:
                # A stale result of an earlier content of the scenario
                # would contradict the record.
                store.remove_result(job.output)
            else:
                store.write_result_text(job.output, text)
            store.append(record.to_dict())
            finished[job.output] = record
            counts["ok" if record.ok else "failed"] += 1
            bar.set_postfix(counts, last=f"{job.name} ({job.mode})")
            bar.update()
    return [finished[job.output] for job in jobs]


def _failure(
    job: _Job,
    formulation: Formulation,
    options: Mapping[str, Any],
    error: BaseException | TaskLost,
    wall_time_s: float,
) -> BatchRecord:
    """The record of a failed solve."""
    solve = error if isinstance(error, PostureSolveError) else None
    if isinstance(error, TaskLost):
        status, message = error.error, error.message
    else:
        status, message = type(error).__name__, str(error)
    logger.info("%s (%s): %s: %s", job.name, job.mode, status, message)
    return BatchRecord(
        **_common(job, formulation, options),
        status=status,
        message=message,
        ipopt_status=None if solve is None else solve.status,
        iterations=None if solve is None else solve.iterations,
        accepted_by=None,
        solve_time_s=None,
        wall_time_s=wall_time_s,
        margin=None,
    )


def _common(
    job: _Job, formulation: Formulation, options: Mapping[str, Any]
) -> dict[str, Any]:
    return {
        "name": job.name,
        "scenario": str(job.path),
        "scenario_sha256": job.sha256,
        "mode": job.mode,
        "formulation": formulation,
        "solve_options": dict(options),
        "output": job.output,
    }


def _solve_task(
    job: _Job, formulation: Formulation, options: Mapping[str, Any]
) -> tuple[BatchRecord, str | None]:
    """Solve one job (in this process or on a worker).

    Returns:
        Its record and the text of its posture document (None on
        failure). The robot of the scenario is loaded once per process
        (:func:`robots.load_robot` caches it).
    """
    start = time.perf_counter()
    try:
        scenario = load_scenario(job.path)
        problem = scenario.build(
            robust=job.mode == "robust", formulation=formulation
        )
        solution = solve_posture(problem, **options)
        margin, document = scenario_document(scenario, solution)
        if margin is not None and not math.isfinite(margin):
            # -inf: not even in static equilibrium; null as in the
            # document (the index is strict JSON).
            margin = None
    except _SCENARIO_ERRORS as exn:
        return (
            _failure(
                job, formulation, options, exn, time.perf_counter() - start
            ),
            None,
        )
    text = json_text(document)
    record = BatchRecord(
        **_common(job, formulation, options),
        status="ok",
        message=None,
        ipopt_status=solution.status,
        iterations=solution.iterations,
        accepted_by=solution.accepted_by,
        solve_time_s=solution.time_s,
        wall_time_s=time.perf_counter() - start,
        margin=margin,
    )
    return record, text
