"""Where a sweep runs: in this process, on a local Dask cluster of one worker process a
core, or on an existing cluster (`_dask`, imported only when a sweep needs a cluster);
and its tasks run there, counted as they finish."""

from __future__ import annotations

import contextlib
import re

import jax

from ..runtime._errors import ParameterError
from ._workers import usable_cores

# Below this many points a sweep stays in-process by default: starting a local cluster
# (importing JAX in each worker and loading its compiled programs) costs seconds.
WORKER_MIN_POINTS = 1 << 20


def default_workers(total: int) -> int:
    """Local worker processes for a sweep of `total` points: one per usable core on a CPU
    host from `WORKER_MIN_POINTS` points, else 0 (in-process)."""
    cores = usable_cores()
    if len(cores) < 2 or total < WORKER_MIN_POINTS or jax.default_backend() != "cpu":
        return 0
    return len(cores)


# A Dask address: an optional protocol (tcp, tls, ucx, ws, wss), a host name or an IPv4
# or bracketed IPv6 address and a port (which Dask requires); or inproc://NAME. No spaces.
_SCHEDULER_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}/?"
                                r"|inproc://\S+", re.ASCII)


def check_workers(workers, scheduler) -> None:
    """Raise `ParameterError` unless `workers` (None or 0..cores) and `scheduler` (None, an
    address, or a `distributed.Client`) are a valid choice of where a sweep runs."""
    cores = len(usable_cores())
    if workers is not None and not (isinstance(workers, int) and 0 <= workers <= cores):
        raise ParameterError(f"workers must be a whole number in [0, {cores}] (one per usable core), got {workers!r}")
    if workers is not None and scheduler is not None:
        raise ParameterError("give workers or scheduler, not both (a scheduler's cluster has its own workers)")
    if isinstance(scheduler, str) and not _SCHEDULER_ADDRESS.fullmatch(scheduler):
        # Checked here: distributed takes any text, then waits out its timeout on it and
        # leaves a client behind whose cleanup fails as the process exits.
        raise ParameterError(f"scheduler must be the address of a Dask scheduler, [PROTOCOL://]HOST:PORT "
                             f"(e.g. tcp://host:8786), got {scheduler!r}")


@contextlib.contextmanager
def sweep_client(total: int, workers: int | None = None, scheduler=None):
    """Where a sweep of `total` points runs, for the `with` block: a `distributed.Client`,
    or None for this process.

    **Arguments:** `total` points; `workers`, `scheduler` as in `sweep`.

    **Returns:** (yields) None in-process (`workers` 0, or by default a sweep below
    `WORKER_MIN_POINTS` or on one core); else a client of the cluster at `scheduler`, or
    of a local cluster of `workers` (default one per core) worker processes, started for
    the block and stopped after it.
    """
    check_workers(workers, scheduler)
    workers = default_workers(total) if workers is None and scheduler is None else workers
    if scheduler is None and not workers:
        yield None
        return
    from . import _dask  # only here: distributed is slow to import, and small sweeps never need it

    with _dask.client(workers, scheduler) as client:
        yield client


def sweep_devices(client) -> int:
    """Evaluations a sweep runs at once on `client` (`sweep_client`): this process's JAX
    devices, or the threads of the cluster's workers."""
    if client is None:
        return jax.local_device_count()
    from . import _dask

    return _dask.worker_threads(client)


def _run(tasks: list, client):
    """`(task, task())` for each of `tasks`: here in order (`client` None), or on the Dask
    cluster of `client` as they finish."""
    if client is None:
        return ((task, task()) for task in tasks)
    from . import _dask

    return _dask.run(client, tasks)


def _progress(pairs, done: int, total: int, on_chunk):
    """The `(task, value)` pairs of `_run`, calling `on_chunk(points done, total)` after the
    consumer has taken each (`done` points were done before the first). Closes `pairs` on
    leaving, so that a cluster's unfinished tasks are cancelled while its client is open."""
    with contextlib.closing(pairs):
        for task, value in pairs:
            done += task.stop - task.start
            yield task, value
            if on_chunk is not None:
                on_chunk(done, total)
