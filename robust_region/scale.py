"""Run many independent tasks on Dask distributed, streaming the results.

The batch commands map one pure function over thousands to millions of
inputs (stances, scenarios). :func:`stream` submits them to a
:class:`dask.distributed.Client` with a bounded number of tasks in flight
and yields each result as it completes, so that neither the driver nor
the scheduler ever holds the whole batch: memory in the driver is
``O(window)``, whatever the batch size. Tasks are pure and idempotent: if
a worker dies, the scheduler reruns its tasks elsewhere (up to
``distributed.scheduler.allowed-failures`` times, 3 by default), and a
task that kills every worker it runs on comes back as
:class:`TaskLost` instead of stopping the batch.

:func:`dask_client` gives a client on a new :class:`~dask.distributed.
LocalCluster` (one single-threaded worker process per core: the solvers
hold the GIL) or on an existing cluster by its scheduler address.
``client=None`` in :func:`stream` runs the tasks in this process, in
order (a plain loop: the baseline, and no Dask import at all).

Dask is an optional dependency (``pip install robust-posegen[scale]``);
this module imports it only inside the functions that need it.
"""

from __future__ import annotations

import contextlib
import logging
import os
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from typing import Any, TypeVar

from .exceptions import InvalidInputError, RobustRegionError

logger = logging.getLogger(__name__)

Key = TypeVar("Key")

#: Tasks kept in flight per worker thread by :func:`stream`.
TASKS_PER_THREAD: int = 4


class ScaleError(RobustRegionError):
    """Dask is missing, or the cluster cannot be reached or started."""


@dataclass(frozen=True)
class TaskLost:
    """A task whose workers all died running it (the batch goes on).

    Attributes:
        error: Class name of the Dask error (e.g. ``"KilledWorker"``).
        message: Its message.
    """

    error: str
    message: str


def _distributed() -> Any:
    """The ``dask.distributed`` module, or a :class:`ScaleError`."""
    try:
        import distributed
    except ImportError as exn:
        raise ScaleError(
            "Dask distributed is not installed; install the extra with "
            "`pip install 'robust-posegen[scale]'`"
        ) from exn
    return distributed


@contextlib.contextmanager
def dask_client(
    workers: int | None = None, scheduler: str | None = None
) -> Iterator[Any]:
    """A Dask client on a new local cluster or on an existing one.

    Args:
        workers: Worker processes of a new
            :class:`~dask.distributed.LocalCluster` (one thread each);
            None: one per core (``os.cpu_count()``).
        scheduler: Address of a running scheduler (e.g.
            ``"tcp://10.0.0.1:8786"``); exclusive with ``workers``.

    Yields:
        The :class:`dask.distributed.Client`; the local cluster (if one
        was started) is closed on exit.

    Raises:
        InvalidInputError: Both or invalid arguments.
        ScaleError: Dask is missing or the scheduler is unreachable.
    """
    if workers is not None and scheduler is not None:
        raise InvalidInputError(
            "--workers", workers, "give --workers or --scheduler, not both"
        )
    if workers is not None and (
        isinstance(workers, bool) or int(workers) != workers or workers < 1
    ):
        raise InvalidInputError("--workers", workers, "expected N >= 1")
    distributed = _distributed()
    # Dask logs its cluster life at INFO; show it only when we are verbose.
    logging.getLogger("distributed").setLevel(
        max(logging.WARNING, logger.getEffectiveLevel())
    )
    if scheduler is not None:
        try:
            client = distributed.Client(scheduler, timeout="10s")
        except OSError as exn:  # includes TimeoutError
            raise ScaleError(
                f"cannot reach the Dask scheduler {scheduler!r}: {exn}"
            ) from exn
        with client:
            yield client
        return
    count = int(workers) if workers is not None else (os.cpu_count() or 1)
    with (
        distributed.LocalCluster(
            n_workers=count,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        yield client


def stream(
    function: Callable[..., Any],
    tasks: Iterable[tuple[Key, tuple[Any, ...]]],
    *,
    client: Any = None,
    window: int | None = None,
) -> Iterator[tuple[Key, Any]]:
    """Map ``function`` over tasks, yielding results as they complete.

    Args:
        function: A pure, module-level function (pickled by reference).
        tasks: ``(key, args)`` pairs, consumed lazily; ``key`` is
            returned with the result and never sent to the workers.
        client: A :class:`dask.distributed.Client`, or None to run the
            tasks in this process in order.
        window: Most tasks in flight (default
            :data:`TASKS_PER_THREAD` per worker thread of the cluster).

    Yields:
        ``(key, result)`` in completion order, where ``result`` is the
        function's return value or a :class:`TaskLost`. Exceptions raised
        by ``function`` propagate (tasks are expected to turn the errors
        of their input into results).
    """
    if client is None:
        for key, args in tasks:
            yield key, function(*args)
        return
    distributed = _distributed()
    if window is None:
        threads = sum(client.nthreads().values()) or 1
        window = TASKS_PER_THREAD * threads
    iterator = iter(tasks)
    keys: dict[str, Key] = {}
    pending = distributed.as_completed()

    def submit() -> bool:
        for key, args in iterator:
            future = client.submit(function, *args, pure=False)
            keys[future.key] = key
            pending.add(future)
            return True
        return False

    for _ in range(window):
        if not submit():
            break
    for future in pending:
        key = keys.pop(future.key)
        if future.status == "error":
            error = future.exception()
            if type(error).__name__ != "KilledWorker":
                future.result()  # a bug of the task: raise it here
            logger.warning("task %r lost: %s", key, error)
            result: Any = TaskLost(type(error).__name__, str(error))
        else:
            result = future.result()
        future.release()
        submit()
        yield key, result
