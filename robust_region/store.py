"""A results directory: one file per task and an append-only index.

The batch commands (``robust-region batch``, ``posegen batch``) write into
a directory ``DIR``:

- one result file per task, replaced atomically
  (:func:`~robust_region.files.replace_atomic`) *before* its record is
  appended;
- ``DIR/index.jsonl``: one JSON object per line and per task, appended
  and flushed as one line; a kill of the process loses at most the tasks
  in flight, and a torn last line (a kill during the write) is dropped on
  the next open;
- ``DIR/.index.lock``, locked (``flock``) while a batch writes ``DIR``,
  so that two batches never interleave their records.

Kills of the process are covered by the atomic renames and the flushed
lines alone. Against a power loss, the index is fsynced at most every
:data:`SYNC_INTERVAL_S` seconds and when the store closes, and the result
files are not fsynced one by one (two fsyncs per file cost about 9 ms
here, more than the computation of many regions): a resume re-checks
every recorded result file and drops the records whose file is missing
or does not parse, so what a power loss tears is recomputed, never
trusted.

:class:`ResultStore` holds that logic for any record type: records are
JSON objects with a unique key (``"name"`` for regions, ``"output"`` for
postures). On open, :meth:`ResultStore.keep` decides with a caller's
predicate which old records still stand and rewrites the index without
the others (atomically), so that appending the new records never
duplicates one.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import time
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import IO, Any

from .exceptions import InvalidInputError
from .files import remove_temporaries, replace_atomic

try:  # POSIX: guard the directory against a second batch.
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

logger = logging.getLogger(__name__)

#: File name of the index in the output directory.
INDEX_NAME: str = "index.jsonl"

#: Lock file held by a running batch in the output directory.
LOCK_NAME: str = ".index.lock"

#: Most seconds between two fsyncs of the index while a batch runs.
SYNC_INTERVAL_S: float = 1.0


def read_records(
    path: str | os.PathLike[str], key: str
) -> tuple[dict[str, dict[str, Any]], bool]:
    """Records of an index file by key, and whether it needs a repair.

    Lines that are not JSON objects with a string ``key`` (a torn last
    line, a corrupt line) are dropped; of several records with one key,
    the last (in file order) is kept.

    Args:
        path: The ``index.jsonl`` file (missing: no records).
        key: The record field that identifies a task.

    Returns:
        The records by key, in file order, and True when the file should
        be rewritten (a line was dropped, a key repeated, or the file does
        not end with a newline).
    """
    try:
        # A torn line may end inside a UTF-8 sequence.
        text = Path(path).read_bytes().decode("utf-8", errors="replace")
    except FileNotFoundError:
        return {}, False
    records: dict[str, dict[str, Any]] = {}
    repair = bool(text) and not text.endswith("\n")
    for number, line in enumerate(text.splitlines(), start=1):
        try:
            record = json.loads(line)
        except ValueError:  # json.JSONDecodeError is a ValueError
            record = None
        if not isinstance(record, dict) or not isinstance(
            record.get(key), str
        ):
            logger.info("%s:%d: dropping a torn or bad line", path, number)
            repair = True
            continue
        if record[key] in records:
            del records[record[key]]  # keep the last, in file order
            repair = True
        records[record[key]] = record
    return records, repair


class ResultStore:
    """A locked results directory with its append-only index.

    Use as a context manager: entering creates ``DIR`` if needed, takes
    the lock, removes the temporaries of killed writes and reads the
    index; leaving closes the index and releases the lock.

    Attributes:
        directory: The results directory.
        key: Record field identifying a task.
        tool: Command name used in the "another batch" error.
        records: Records of the index by key (after :meth:`keep`, only
            the kept ones plus those appended since).
    """

    def __init__(
        self,
        directory: str | os.PathLike[str],
        *,
        key: str,
        tool: str,
    ) -> None:
        self.directory = Path(directory)
        self.key = key
        self.tool = tool
        self.records: dict[str, dict[str, Any]] = {}
        self._repair = False
        self._index: IO[str] | None = None
        self._synced = time.monotonic()
        self._stack = contextlib.ExitStack()

    @property
    def index_path(self) -> Path:
        """Path of ``index.jsonl``."""
        return self.directory / INDEX_NAME

    def __enter__(self) -> ResultStore:
        if self.directory.exists() and not self.directory.is_dir():
            raise InvalidInputError(
                "--out", str(self.directory), "is not a directory"
            )
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
        except OSError as exn:
            raise InvalidInputError(
                "--out", str(self.directory), f"cannot create it: {exn}"
            ) from exn
        try:
            self._stack.enter_context(self._locked())
            remove_temporaries(self.directory)
            self.records, self._repair = read_records(
                self.index_path, self.key
            )
        except BaseException:
            self._stack.close()
            raise
        return self

    def __exit__(self, *exc_info: object) -> None:
        self._stack.close()
        self._index = None

    @contextlib.contextmanager
    def _locked(self) -> Iterator[None]:
        """Hold the batch lock of the directory (POSIX ``flock``)."""
        if fcntl is None:  # pragma: no cover - Windows
            yield
            return
        with open(self.directory / LOCK_NAME, "a") as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError as exn:
                raise InvalidInputError(
                    "--out",
                    str(self.directory),
                    f"another {self.tool} is writing it",
                ) from exn
            try:
                yield
            finally:
                fcntl.flock(handle, fcntl.LOCK_UN)

    def keep(self, stands: Callable[[dict[str, Any]], bool]) -> None:
        """Drop the records that no longer stand; rewrite the index.

        Args:
            stands: Whether an old record is still valid (same inputs and
                options, result file present and readable...). Records
                for which it is False are removed from the index, so that
                their tasks can be run again without duplicating a
                record.
        """
        for name in list(self.records):
            if not stands(self.records[name]):
                del self.records[name]
                self._repair = True
        if self._repair:
            text = "".join(
                json.dumps(record, allow_nan=False) + "\n"
                for record in self.records.values()
            )
            replace_atomic(
                self.index_path,
                lambda temporary: temporary.write_text(text, encoding="utf-8"),
            )
            self._repair = False

    def write_result(self, name: str, write: Callable[[Path], object]) -> Path:
        """Replace the result file ``DIR/name`` atomically (no fsync)."""
        return replace_atomic(self.directory / name, write, durable=False)

    def write_result_text(self, name: str, text: str) -> Path:
        """Replace the result file ``DIR/name`` by ``text`` (UTF-8)."""
        return self.write_result(
            name,
            lambda temporary: temporary.write_text(text, encoding="utf-8"),
        )

    def remove_result(self, name: str) -> None:
        """Remove ``DIR/name`` if present (a stale result of a failure)."""
        (self.directory / name).unlink(missing_ok=True)

    def append(self, record: Mapping[str, Any]) -> None:
        """Append one record to the index (one flushed line).

        Raises:
            InvalidInputError: If the record holds NaN or infinities
                (the index is strict JSON).
        """
        try:
            line = json.dumps(dict(record), allow_nan=False) + "\n"
        except ValueError as exn:
            raise InvalidInputError(
                "record", dict(record), f"not strict JSON ({exn})"
            ) from exn
        if self._index is None:
            index = open(self.index_path, "a", encoding="utf-8")
            self._stack.callback(_close_synced, index)
            self._index = index
        self._index.write(line)
        self._index.flush()
        now = time.monotonic()
        if now - self._synced >= SYNC_INTERVAL_S:
            os.fsync(self._index.fileno())
            self._synced = now
        self.records[str(record[self.key])] = dict(record)


def _close_synced(handle: IO[str]) -> None:
    """Flush, fsync and close an index file."""
    try:
        handle.flush()
        os.fsync(handle.fileno())
    finally:
        handle.close()
