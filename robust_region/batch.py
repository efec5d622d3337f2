"""Robust regions of many stances, on a Dask cluster, resumably.

Two entry points:

- :func:`compute_regions` (library): yields one :class:`RegionResult` per
  stance as the regions complete on the workers of a Dask cluster (a new
  :class:`~dask.distributed.LocalCluster`, or an existing cluster through
  its client); nothing is gathered in the driver.
- :func:`run_batch` (``robust-region batch``): reads a JSON-lines file of
  stances and writes, in an output directory ``DIR`` (see
  :mod:`robust_region.store`), one ``robust_region/region-v1`` file per
  stance (``DIR/<name>.json``, atomically) and one record per stance in
  ``DIR/index.jsonl``. Running it again resumes: the stances whose record
  matches (same stance content, same G and options) are skipped — when
  ``ok``, only if their region file still parses — and no record is ever
  duplicated, even after a SIGKILL of the driver.

Stances file: one stance document (:func:`robust_region.io.
stance_from_dict`) per non-blank line, with an optional ``"name"``
(letters, digits, ``_ . -``; default ``stance-<line>``). A stance without
(robust) equilibrium, or malformed, is an error record — ``status`` is the
class name of our error (e.g. ``"NoEquilibriumError"``) and ``message``
its text — never a failure of the batch.

G is given per batch as an :class:`AccelerationSpec` (a lozenge, square or
ball around *each stance's* gravity, or explicit vectors), so that it is
recorded in the index and compared on resume.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import re
import sys
import time
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .accelerations import STANDARD_GRAVITY, AccelerationSet
from .exceptions import FormatError, InvalidInputError, RobustRegionError
from .files import parse_json, read_json, refuse_same_file
from .region import Region, as_acceleration_set
from .stance import Stance
from .store import ResultStore

logger = logging.getLogger(__name__)

#: Methods a batch computes (:func:`robust_region.region.
#: robust_polyhedron`'s, and the bounds formulation for a ball).
METHODS: tuple[str, ...] = ("recursive", "prisms", "bounds")

#: Fields of an index record, in file order.
RECORD_KEYS: tuple[str, ...] = (
    "name",
    "line",
    "status",
    "message",
    "output",
    "measure_inner",
    "measure_outer",
    "gap",
    "converged",
    "iterations",
    "solver_calls",
    "time_s",
    "stance_sha256",
    "options",
)

#: Stance names: file-name safe, no leading dot.
_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]{0,127}")


@dataclass(frozen=True)
class AccelerationSpec:
    """G of a batch, built around each stance's own gravity.

    Attributes:
        kind: ``"lozenge"``, ``"square"``, ``"ball"`` or ``"explicit"``.
        scale: ``gm`` of a lozenge or square, ``r`` of a ball [m/s^2]
            (unused for explicit vectors).
        vertices: Vertices of the ball polytope.
        accelerations: Absolute vectors :math:`g_k` (K, 3) [m/s^2] of an
            explicit G (the same for every stance).
    """

    kind: str
    scale: float = 0.0
    vertices: int = 8
    accelerations: tuple[tuple[float, float, float], ...] = field(default=())

    def __post_init__(self) -> None:
        """Validate the kind."""
        if self.kind not in ("lozenge", "square", "ball", "explicit"):
            raise InvalidInputError("kind", self.kind, "unknown kind of G")

    @classmethod
    def of(cls, accelerations: Any) -> AccelerationSpec:
        """A spec of explicit absolute vectors :math:`g_k` [m/s^2]."""
        vectors = as_acceleration_set(accelerations).accelerations
        return cls(
            "explicit",
            accelerations=tuple(
                (float(x), float(y), float(z)) for x, y, z in vectors
            ),
        )

    def build(self, gravity: np.ndarray) -> AccelerationSet:
        """The acceleration set for a stance of gravity ``gravity``."""
        from . import accelerations as acc

        if self.kind == "lozenge":
            return acc.lozenge(self.scale, gravity)
        if self.kind == "square":
            return acc.square(self.scale, gravity)
        if self.kind == "ball":
            return acc.ball(self.scale, self.vertices, gravity)
        return acc.explicit(self.accelerations)

    def to_dict(self) -> dict[str, Any]:
        """JSON form, recorded in the index."""
        if self.kind == "explicit":
            return {
                "kind": "explicit",
                "accelerations": [list(row) for row in self.accelerations],
            }
        out: dict[str, Any] = {"kind": self.kind, "scale": self.scale}
        if self.kind == "ball":
            out["vertices"] = self.vertices
        return out


@dataclass(frozen=True)
class RegionResult:
    """The outcome of one stance of :func:`compute_regions`.

    Attributes:
        name: The stance's name.
        status: ``"ok"``, or the class name of the error.
        message: Error text (None when ok).
        region: The region (None on error).
        time_s: Wall time of the computation on its worker [s].
    """

    name: str
    status: str
    message: str | None
    region: Region | None
    time_s: float

    @property
    def ok(self) -> bool:
        """Whether the region was computed."""
        return self.status == "ok"


@dataclass(frozen=True)
class _Options:
    """What a region depends on besides its stance (recorded)."""

    accelerations: AccelerationSpec
    method: str
    tol: float
    max_iter: int | None
    time_limit: float | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "accelerations": self.accelerations.to_dict(),
            "method": self.method,
            "tol": self.tol,
            "max_iter": self.max_iter,
            "time_limit": self.time_limit,
        }


def _check_options(options: _Options) -> None:
    if options.method not in METHODS:
        raise InvalidInputError(
            "--method", options.method, f"expected one of {METHODS}"
        )
    if options.method == "bounds" and options.accelerations.kind != "ball":
        raise InvalidInputError(
            "--method", "bounds", "the bounds formulation needs --ball R"
        )
    if not math.isfinite(options.tol) or options.tol < 0:
        raise InvalidInputError("--tol", options.tol, "expected tol >= 0")
    # Bad G parameters are the batch's error, not every stance's.
    options.accelerations.build(STANDARD_GRAVITY)


def _region(stance: Stance, options: _Options) -> Region:
    """The region of one stance (raises our errors)."""
    from .region import bounds_polyhedron, robust_polyhedron

    extra: dict[str, Any] = {}
    if options.max_iter is not None:
        extra["max_iter"] = options.max_iter
    if options.time_limit is not None:
        extra["time_limit"] = options.time_limit
    if options.method == "bounds":
        return bounds_polyhedron(
            stance, options.accelerations.scale, tol=options.tol, **extra
        )
    return robust_polyhedron(
        stance,
        options.accelerations.build(stance.gravity),
        method=options.method,
        tol=options.tol,
        **extra,
    )


def _stance_task(name: str, stance: Stance, options: _Options) -> RegionResult:
    """Worker task of :func:`compute_regions`."""
    start = time.perf_counter()
    try:
        region = _region(stance, options)
    except RobustRegionError as exn:
        return RegionResult(
            name,
            type(exn).__name__,
            str(exn),
            None,
            time.perf_counter() - start,
        )
    return RegionResult(name, "ok", None, region, time.perf_counter() - start)


def compute_regions(
    stances: Mapping[str, Stance] | Iterable[Stance],
    accelerations: Any,
    *,
    method: str = "recursive",
    tol: float = 1e-2,
    max_iter: int | None = None,
    time_limit: float | None = None,
    client: Any = None,
    workers: int | None = None,
) -> Iterator[RegionResult]:
    r"""Robust polyhedra of many stances, yielded as they complete.

    Each stance is one Dask task; at most a few tasks per worker thread
    are in flight (:func:`robust_region.scale.stream`), so that results
    stream through the driver whatever the number of stances.

    Args:
        stances: Stances by name, or an iterable of stances (named
            ``stance-<index>``, from 0); consumed lazily.
        accelerations: G: an :class:`AccelerationSpec` (built around each
            stance's gravity), an
            :class:`~robust_region.accelerations.AccelerationSet` or an
            array of absolute vectors :math:`g_k` (K, 3) [m/s^2].
        method: ``"recursive"``, ``"prisms"`` or ``"bounds"`` (the latter
            with a ball spec).
        tol: Relative volume gap :math:`(V_{out} - V_{in}) / V_{in}`.
        max_iter: Iteration budget (None: the library default).
        time_limit: Time budget per stance [s] (None: no limit).
        client: A :class:`dask.distributed.Client`; None starts a
            :class:`~dask.distributed.LocalCluster` of ``workers``
            processes for the duration of the iteration.
        workers: Worker processes of that local cluster (None: one per
            core; 0: compute in this process, without Dask).

    Yields:
        One :class:`RegionResult` per stance, in completion order; a
        stance without robust equilibrium is a result with its error's
        class name as ``status``.

    Raises:
        InvalidInputError: Bad options.
        ScaleError: Dask missing or the cluster unreachable.
    """
    from .scale import TaskLost, dask_client, stream

    spec = (
        accelerations
        if isinstance(accelerations, AccelerationSpec)
        else AccelerationSpec.of(accelerations)
    )
    options = _Options(spec, method, float(tol), max_iter, time_limit)
    _check_options(options)
    if isinstance(stances, Mapping):
        named: Iterable[tuple[str, Stance]] = stances.items()
    else:
        named = ((f"stance-{i}", s) for i, s in enumerate(stances))
    tasks = ((name, (name, stance, options)) for name, stance in named)

    def results(client: Any) -> Iterator[RegionResult]:
        for name, result in stream(_stance_task, tasks, client=client):
            if isinstance(result, TaskLost):
                yield RegionResult(
                    name, result.error, result.message, None, 0.0
                )
            else:
                yield result

    if client is not None or workers == 0:
        yield from results(client)
        return
    with dask_client(workers) as local:
        yield from results(local)


# --- the command: a stances file into a results directory ---------------


@dataclass(frozen=True)
class _Job:
    """One stance line of the stances file."""

    name: str
    line: int
    sha256: str


@dataclass
class BatchSummary:
    """Counts of a :func:`run_batch` (records of this batch's stances).

    Attributes:
        total: Stances in the file.
        ok: Stances whose region is in the directory.
        failed: Stances whose record is an error.
        resumed: Stances kept from an earlier run.
        computed: Stances computed by this run.
        time_s: Wall time of this run [s].
    """

    total: int = 0
    ok: int = 0
    failed: int = 0
    resumed: int = 0
    computed: int = 0
    time_s: float = 0.0
    errors: dict[str, int] = field(default_factory=dict)

    def line(self) -> str:
        """One-line summary for the command line."""
        errors = ", ".join(f"{n} {k}" for k, n in sorted(self.errors.items()))
        return (
            f"{self.total} stances: {self.ok} ok, {self.failed} errors"
            + (f" ({errors})" if errors else "")
            + f"; {self.computed} computed, {self.resumed} resumed, "
            f"{self.time_s:.1f} s"
        )


def _stance_lines(path: Path) -> Iterator[tuple[int, str]]:
    """``(line number, text)`` of the non-blank lines of a JSONL file."""
    try:
        handle = open(path, encoding="utf-8")
    except OSError as exn:
        raise FormatError(
            str(path), f"cannot read it: {exn.strerror or exn}"
        ) from exn
    with handle:
        try:
            for number, text in enumerate(handle, start=1):
                if text.strip():
                    yield number, text
        except UnicodeDecodeError as exn:
            raise FormatError(str(path), "not UTF-8 text") from exn


def _line_name(text: str, number: int) -> str:
    """The name of a stance line (its ``"name"``, or ``stance-<line>``)."""
    try:
        data = json.loads(text)
    except (ValueError, RecursionError):
        return f"stance-{number}"
    name = data.get("name") if isinstance(data, dict) else None
    return name if isinstance(name, str) else f"stance-{number}"


def _read_jobs(path: Path) -> list[_Job]:
    """First pass over the stances file: names and content hashes.

    Raises:
        FormatError: Unreadable file, a name that is not file-name safe,
            or a name given twice (both would own one result file).
    """
    if path.is_dir():
        raise FormatError(str(path), "is a directory, not a file")
    jobs = []
    seen: dict[str, int] = {}
    for number, text in _stance_lines(path):
        name = _line_name(text, number)
        if not _NAME.fullmatch(name):
            raise FormatError(
                f"{path}:{number}",
                f"stance name {name!r} is not file-name safe "
                "(letters, digits, _ . -)",
            )
        if name.casefold() in seen:
            raise FormatError(
                f"{path}:{number}",
                f"stance name {name!r} is also line {seen[name.casefold()]}",
            )
        seen[name.casefold()] = number
        digest = hashlib.sha256(text.strip().encode()).hexdigest()
        jobs.append(_Job(name, number, digest))
    if not jobs:
        raise FormatError(str(path), "no stance in the file")
    return jobs


def _line_task(
    name: str, number: int, text: str, options: _Options
) -> tuple[dict[str, Any], str | None]:
    """Worker task of :func:`run_batch`: a record and the region's text.

    The worker parses the stance line and serialises the region, so that
    the driver only writes bytes.
    """
    from .io import region_to_dict, stance_from_dict

    start = time.perf_counter()
    record: dict[str, Any] = {
        "name": name,
        "line": number,
        "output": None,
        "measure_inner": None,
        "measure_outer": None,
        "gap": None,
        "converged": None,
        "iterations": None,
        "solver_calls": None,
    }
    try:
        stance = stance_from_dict(parse_json(text, f"line {number}"))
        region = _region(stance, options)
    except RobustRegionError as exn:
        record.update(status=type(exn).__name__, message=str(exn))
        record["time_s"] = time.perf_counter() - start
        return record, None
    document = json.dumps(region_to_dict(region), indent=1, allow_nan=False)
    record.update(
        status="ok",
        message=None,
        output=f"{name}.json",
        measure_inner=region.measure_inner,
        measure_outer=region.measure_outer,
        gap=region.relative_gap,
        converged=bool(region.converged),
        iterations=region.iterations,
        solver_calls=region.solver_calls,
        time_s=time.perf_counter() - start,
    )
    return record, document + "\n"


def _region_file_parses(path: Path) -> bool:
    """Whether a result file is a region-v1 document."""
    from .io import REGION_FORMAT

    try:
        document = read_json(path)
    except FormatError:
        return False
    return isinstance(document, dict) and (
        document.get("format") == REGION_FORMAT
    )


def run_batch(
    stances_file: str | Path,
    accelerations: AccelerationSpec,
    out_dir: str | Path,
    *,
    method: str = "recursive",
    tol: float = 1e-2,
    max_iter: int | None = None,
    time_limit: float | None = None,
    workers: int | None = None,
    scheduler: str | None = None,
    client: Any = None,
    retry_failed: bool = False,
    progress: bool = False,
) -> BatchSummary:
    """Regions of a stances file into a results directory, resumably.

    See the module documentation for the files. Records
    (``index.jsonl``) hold ``name``, ``line``, ``stance_sha256``,
    ``options`` (G, method, tol, max_iter, time_limit), ``status``,
    ``message``, ``output``, ``measure_inner`` / ``measure_outer``
    [m^3], ``gap`` (relative), ``converged``, ``iterations``,
    ``solver_calls`` and ``time_s`` (on the worker) [s].

    Args:
        stances_file: JSON-lines file of stances.
        accelerations: G of every stance.
        out_dir: Results directory (created if missing).
        method: ``"recursive"``, ``"prisms"`` or ``"bounds"``.
        tol: Relative volume gap.
        max_iter: Iteration budget (None: the library default).
        time_limit: Time budget per stance [s].
        workers: Local cluster size (None: one per core; 0: in this
            process, without Dask).
        scheduler: Address of an existing Dask scheduler.
        client: An existing :class:`dask.distributed.Client` (overrides
            ``workers`` and ``scheduler``).
        retry_failed: Recompute the stances whose record is an error.
        progress: Show a progress bar (tqdm) on stderr.

    Returns:
        The counts of this batch's stances.

    Raises:
        FormatError: Unreadable stances file, unsafe or repeated names.
        InvalidInputError: Bad options, ``out_dir`` not a directory or
            locked by another batch.
        ScaleError: Dask missing or the cluster unreachable.
    """
    from tqdm import tqdm

    from .scale import TaskLost, dask_client, stream

    start = time.perf_counter()
    options = _Options(accelerations, method, float(tol), max_iter, time_limit)
    _check_options(options)
    source = Path(stances_file)
    refuse_same_file(Path(out_dir) / "index.jsonl", [source])
    jobs = _read_jobs(source)
    by_name = {job.name: job for job in jobs}
    recorded = options.to_dict()
    summary = BatchSummary(total=len(jobs))
    with ResultStore(out_dir, key="name", tool="robust-region batch") as store:

        def stands(record: dict[str, Any]) -> bool:
            job = by_name.get(record["name"])
            if job is None:
                return True  # another file's stance: not ours to drop
            if (
                record.get("stance_sha256") != job.sha256
                or record.get("options") != recorded
            ):
                return False
            if record.get("status") == "ok":
                output = record.get("output")
                return isinstance(output, str) and _region_file_parses(
                    store.directory / output
                )
            return not retry_failed

        store.keep(stands)
        done = {job.name for job in jobs if job.name in store.records}
        for name in done:
            _count(summary, store.records[name])
        summary.resumed = len(done)

        # The second pass reads the lines again (nothing is kept in
        # memory) and finds their jobs by line number, not by re-parsing.
        by_line = {job.line: job for job in jobs}

        def tasks() -> Iterator[tuple[_Job, tuple[Any, ...]]]:
            for number, text in _stance_lines(source):
                job = by_line.get(number)
                if job is not None and job.name not in done:
                    yield job, (job.name, number, text, options)

        with tqdm(
            total=len(jobs),
            initial=len(done),
            desc="robust-region batch",
            unit="stance",
            file=sys.stderr,
            disable=not progress,
            dynamic_ncols=True,
        ) as bar:

            def consume(client: Any) -> None:
                for job, result in stream(_line_task, tasks(), client=client):
                    if isinstance(result, TaskLost):
                        record: dict[str, Any] = {
                            "name": job.name,
                            "line": job.line,
                            "status": result.error,
                            "message": result.message,
                            "output": None,
                        }
                        text = None
                    else:
                        record, text = result
                    record["stance_sha256"] = job.sha256
                    record["options"] = recorded
                    record = {key: record.get(key) for key in RECORD_KEYS}
                    if text is None:
                        store.remove_result(f"{job.name}.json")
                    else:
                        store.write_result_text(record["output"], text)
                    store.append(record)
                    _count(summary, record)
                    summary.computed += 1
                    bar.set_postfix(ok=summary.ok, errors=summary.failed)
                    bar.update()

            if client is not None or workers == 0:
                consume(client)
            elif len(done) < len(jobs):
                with dask_client(workers, scheduler) as cluster:
                    consume(cluster)
    summary.time_s = time.perf_counter() - start
    return summary


def _count(summary: BatchSummary, record: Mapping[str, Any]) -> None:
    status = str(record.get("status"))
    if status == "ok":
        summary.ok += 1
    else:
        summary.failed += 1
        summary.errors[status] = summary.errors.get(status, 0) + 1


def read_index(out_dir: str | Path) -> list[dict[str, Any]]:
    """The records of a results directory's index, in file order."""
    from .store import INDEX_NAME, read_records

    return list(read_records(Path(out_dir) / INDEX_NAME, "name")[0].values())


def spec_from_options(
    *,
    lozenge: float | None = None,
    square: float | None = None,
    ball: float | None = None,
    vertices: int = 8,
    accelerations: Sequence[Sequence[float]] | None = None,
) -> AccelerationSpec:
    """The spec of the command line's G options (exactly one given)."""
    given = [
        v is not None for v in (lozenge, square, ball, accelerations)
    ].count(True)
    if given != 1:
        raise InvalidInputError(
            "G", given, "give exactly one of lozenge, square, ball, vectors"
        )
    if lozenge is not None:
        return AccelerationSpec("lozenge", float(lozenge))
    if square is not None:
        return AccelerationSpec("square", float(square))
    if ball is not None:
        return AccelerationSpec("ball", float(ball), int(vertices))
    return AccelerationSpec.of(accelerations)
