"""Solve many scenario files in one process, resumably.

:func:`solve_batch` solves every scenario file in the static and/or
robust mode and writes, in an output directory ``DIR``:

- one ``posegen/posture-v1`` document per solve, as ``posegen solve
  --out`` writes it: ``DIR/<name>.json``, or ``DIR/<name>.static.json``
  and ``DIR/<name>.robust.json`` when both modes are solved. ``<name>``
  is the scenario file stem; later files with an already used stem get
  ``-2``, ``-3``, ... in the order given;
- ``DIR/index.jsonl``: one JSON record (:class:`BatchRecord`) per solve,
  ``"status": "ok"`` or the class name of the error that stopped it;
- ``DIR/.index.lock``, locked (``flock``) while a batch writes ``DIR``.

Everything stays in one process, so the robot models
(:func:`robots.load_robot`) and their symbolic kinematics are built once
for all scenarios. Result files are replaced atomically (a temporary file
in ``DIR``, fsync, :func:`os.replace`) before their record is appended,
and each record is flushed and fsynced as one line: a killed batch loses
at most the solve in progress. Rerunning the same batch resumes it: a
solve whose record matches (same scenario content, mode, formulation and
solver options) is skipped, if ``ok`` when its result file still parses,
and if failed unless failures are retried. A record is never duplicated,
and a torn last line (a kill during the write) is dropped.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import logging
import math
import os
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import IO, Any, Literal, get_args

from robots.exceptions import RobotsError
from robust_region.exceptions import RobustRegionError

from .exceptions import InvalidInputError, PosegenError, PostureSolveError
from .problem import Formulation
from .result import POSTURE_FORMAT, save_json, scenario_document
from .scenario import load_scenario
from .solve import solve_posture

try:  # POSIX: guard the directory against a second batch.
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

logger = logging.getLogger(__name__)

#: Kind of posture of a solve.
Mode = Literal["static", "robust"]

#: File name of the index in the output directory.
INDEX_NAME: str = "index.jsonl"

#: Lock file held by a running batch in the output directory.
LOCK_NAME: str = ".index.lock"

#: Suffix of the temporary files of atomic writes (removed on resume).
_TEMPORARY_SUFFIX = ".posegen-tmp"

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
    out.mkdir(parents=True, exist_ok=True)
    with _locked(out):
        _remove_temporaries(out)
        kept = _prepare_index(
            out, jobs, formulation, options, resume, retry_failed
        )
        return _run(out, jobs, kept, formulation, options, progress)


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
    return list(_read_index(path)[0].values())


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


@contextlib.contextmanager
def _locked(out: Path) -> Iterator[None]:
    """Hold the batch lock of a directory (POSIX ``flock``)."""
    if fcntl is None:  # pragma: no cover - Windows
        yield
        return
    with open(out / LOCK_NAME, "a") as handle:
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exn:
            raise InvalidInputError(
                "out_dir", str(out), "another posegen batch is writing it"
            ) from exn
        try:
            yield
        finally:
            fcntl.flock(handle, fcntl.LOCK_UN)


def _remove_temporaries(out: Path) -> None:
    """Remove the temporary files of writes a killed batch left."""
    for temporary in out.glob(f".*{_TEMPORARY_SUFFIX}"):
        temporary.unlink(missing_ok=True)


def _read_index(path: Path) -> tuple[dict[str, BatchRecord], bool]:
    """Records of an index by output file, and whether it needs a repair.

    A repair (rewrite) is needed when a line is not a record (torn or
    corrupt), the file does not end with a newline, or an output file
    has several records.
    """
    try:
        # A torn line may end inside a UTF-8 sequence.
        text = path.read_bytes().decode("utf-8", errors="replace")
    except FileNotFoundError:
        return {}, False
    records: dict[str, BatchRecord] = {}
    repair = bool(text) and not text.endswith("\n")
    for number, line in enumerate(text.splitlines(), start=1):
        try:
            record = BatchRecord.from_dict(json.loads(line))
        except ValueError:  # json.JSONDecodeError is a ValueError
            logger.info("%s:%d: dropping a torn or bad line", path, number)
            repair = True
            continue
        if record.output in records:
            del records[record.output]  # keep the last, in file order
            repair = True
        records[record.output] = record
    return records, repair


def _result_parses(path: Path) -> bool:
    """Whether a result file is a readable posture document."""
    try:
        document = json.loads(path.read_text())
    except (OSError, ValueError):
        return False
    return isinstance(document, dict) and (
        document.get("format") == POSTURE_FORMAT
    )


def _prepare_index(
    out: Path,
    jobs: Sequence[_Job],
    formulation: str,
    options: Mapping[str, Any],
    resume: bool,
    retry_failed: bool,
) -> dict[str, BatchRecord]:
    """Decide which solves to skip; drop the records of the others.

    Returns:
        The kept records of this batch's solves, by output file. The
        index is rewritten (atomically) without the records of the solves
        to redo, torn lines and duplicates, so that appending their new
        records never duplicates one; records of other files are kept.
    """
    path = out / INDEX_NAME
    records, repair = _read_index(path)
    kept: dict[str, BatchRecord] = {}
    for job in jobs:
        record = records.get(job.output)
        if record is None:
            continue
        same = (
            record.scenario_sha256 == job.sha256
            and record.mode == job.mode
            and record.formulation == formulation
            and dict(record.solve_options) == dict(options)
        )
        if (
            resume
            and same
            and (
                _result_parses(out / job.output)
                if record.ok
                else not retry_failed
            )
        ):
            kept[job.output] = record
        else:
            del records[job.output]
            repair = True
    if repair:
        text = "".join(
            json.dumps(r.to_dict(), allow_nan=False) + "\n"
            for r in records.values()
        )
        _replace_atomic(path, lambda temporary: temporary.write_text(text))
    return kept


def _run(
    out: Path,
    jobs: Sequence[_Job],
    kept: Mapping[str, BatchRecord],
    formulation: Formulation,
    options: Mapping[str, Any],
    progress: bool,
) -> list[BatchRecord]:
    """Solve the jobs not kept, appending each record as it is done."""
    from tqdm import tqdm

    results: list[BatchRecord] = []
    counts = {"ok": 0, "failed": 0}
    for record in kept.values():
        counts["ok" if record.ok else "failed"] += 1
    with (
        open(out / INDEX_NAME, "a") as index,
        tqdm(
            total=len(jobs),
            initial=len(kept),
            desc="posegen batch",
            unit="solve",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
        ) as bar,
    ):
        for job in jobs:
            if job.output in kept:
                results.append(kept[job.output])
                continue
            bar.set_postfix(counts, current=f"{job.name} ({job.mode})")
            record = _solve_job(out, job, formulation, options)
            _append(index, record)
            counts["ok" if record.ok else "failed"] += 1
            results.append(record)
            bar.set_postfix(counts)
            bar.update()
    return results


def _solve_job(
    out: Path,
    job: _Job,
    formulation: Formulation,
    options: Mapping[str, Any],
) -> BatchRecord:
    """Solve one job and write its result file; failures are records."""
    start = time.perf_counter()
    common: dict[str, Any] = {
        "name": job.name,
        "scenario": str(job.path),
        "scenario_sha256": job.sha256,
        "mode": job.mode,
        "formulation": formulation,
        "solve_options": dict(options),
        "output": job.output,
    }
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
        # A stale result of an earlier content of the scenario would
        # contradict the record.
        (out / job.output).unlink(missing_ok=True)
        solve = exn if isinstance(exn, PostureSolveError) else None
        logger.info(
            "%s (%s): %s: %s", job.name, job.mode, type(exn).__name__, exn
        )
        return BatchRecord(
            **common,
            status=type(exn).__name__,
            message=str(exn),
            ipopt_status=None if solve is None else solve.status,
            iterations=None if solve is None else solve.iterations,
            accepted_by=None,
            solve_time_s=None,
            wall_time_s=time.perf_counter() - start,
            margin=None,
        )
    _replace_atomic(
        out / job.output, lambda temporary: save_json(document, temporary)
    )
    return BatchRecord(
        **common,
        status="ok",
        message=None,
        ipopt_status=solution.status,
        iterations=solution.iterations,
        accepted_by=solution.accepted_by,
        solve_time_s=solution.time_s,
        wall_time_s=time.perf_counter() - start,
        margin=margin,
    )


def _append(index: IO[str], record: BatchRecord) -> None:
    """Append one record line to the index, durably."""
    data = record.to_dict()
    index.write(json.dumps(data, allow_nan=False) + "\n")
    index.flush()
    os.fsync(index.fileno())


def _replace_atomic(path: Path, write: Callable[[Path], object]) -> None:
    """Replace a file atomically and durably.

    ``write`` fills a temporary file of the same directory, which is
    fsynced and renamed over ``path`` (:func:`os.replace`), and the
    directory is fsynced: a kill leaves the old file or the new one,
    never a torn one.

    Args:
        path: File to replace.
        write: Writes the content into the temporary file it is given.
    """
    handle, name = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=_TEMPORARY_SUFFIX
    )
    os.close(handle)
    temporary = Path(name)
    try:
        write(temporary)
        with open(temporary, "rb+") as stream:
            os.fsync(stream.fileno())
        os.chmod(temporary, 0o644)  # mkstemp makes it 0600
        os.replace(temporary, path)
    except BaseException:
        temporary.unlink(missing_ok=True)
        raise
    _fsync_directory(path.parent)


def _fsync_directory(path: Path) -> None:
    """Make a rename in a directory durable (no-op off POSIX)."""
    if os.name != "posix":  # pragma: no cover
        return
    handle = os.open(path, os.O_RDONLY)
    try:
        os.fsync(handle)
    finally:
        os.close(handle)
