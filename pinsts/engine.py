"""Where many independent solves run (``pinsts demos``, ``pinsts experiment``): local processes (the
default, a ``ProcessPoolExecutor`` forked from this one) or a running Dask scheduler (``scheduler``:
its address, e.g. ``tcp://10.0.0.5:8786``; ``pip install 'pinsts[cluster]'``).

Both are a ``concurrent.futures.Executor``: the callers submit their jobs, take the results as they
finish (``concurrent.futures.as_completed``) and put them in order themselves, so what they write does
not depend on where or in which order the jobs ran. Dask (``distributed``) is imported only when a
scheduler is given.
"""

from __future__ import annotations

from concurrent.futures import Executor, ProcessPoolExecutor
from contextlib import contextmanager
from multiprocessing import get_context

from .errors import PinstsError

CONNECT_TIMEOUT_S = 10.0  # how long a scheduler is waited for before a one-line refusal [s]
WORKER_TIMEOUT_S = 30.0  # how long a scheduler's first worker is waited for (--scheduler-timeout) [s]


def _client(scheduler: str):
    """A ``distributed.Client`` of the scheduler at ``scheduler``, or a one-line PinstsError."""
    try:
        from distributed import Client
    except ImportError:
        raise PinstsError("--scheduler needs Dask: pip install 'pinsts[cluster]'") from None
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError, TypeError) as e:
        raise PinstsError(f"cannot reach the Dask scheduler at {scheduler} ({type(e).__name__})") from None


def _wait_for_a_worker(client, scheduler: str, timeout: float) -> None:
    """Return once the scheduler has a worker, or close the client and raise a one-line PinstsError
    after ``timeout`` seconds (a run exits rather than waits for a cluster that is not there)."""
    try:
        client.wait_for_workers(n_workers=1, timeout=timeout)
    except (TimeoutError, OSError):
        client.close()
        raise PinstsError(
            f"the Dask scheduler at {scheduler} has no worker after {timeout:g} s; start one "
            f"(dask worker {scheduler}) or raise --scheduler-timeout"
        ) from None


@contextmanager
def executor(workers: int, scheduler: str | None = None, worker_timeout: float = WORKER_TIMEOUT_S):
    """An Executor for the duration of the ``with``: ``workers`` local processes, or the workers of
    the Dask ``scheduler`` (then ``workers`` is not used: the cluster has its own; a scheduler without
    a worker after ``worker_timeout`` seconds is a one-line PinstsError). On leaving, the jobs not yet
    started are cancelled (an interrupted run leaves no work running for it)."""
    if scheduler is None:
        pool: Executor = ProcessPoolExecutor(max_workers=workers, mp_context=get_context("fork"))
        try:
            yield pool
        finally:
            pool.shutdown(wait=True, cancel_futures=True)
        return
    client = _client(scheduler)
    _wait_for_a_worker(client, scheduler, worker_timeout)
    try:
        # pure=False: no hashing of the (large) arguments for a key; every job is a new task
        yield client.get_executor(pure=False)
    finally:
        client.close()
