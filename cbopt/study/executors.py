"""Where chunks of cases run: any `concurrent.futures.Executor`.

The runner submits jobs ``run_chunk(task, [(id, params), ...])`` to an
executor and waits on the futures (`concurrent.futures.wait`), so it claims
cases just before they run (`cbopt.study.claims`). Only worker processes run
tasks (the serial executor excepted); CasADi objects are never shipped (see
`cbopt.study.worker`). `open_executor` gives the executor of a name, or takes
one the caller made and still owns:

- ``serial``: `InlineExecutor`, each chunk in this process as it is submitted.
- ``process``: a `cbopt.pools.process_pool` (workers end with this process, and
  at once when a run is stopped) with the forkserver start method where
  available (spawn otherwise; never fork, which would copy CasADi state), one
  worker per core by default.
- ``dask``: a Dask ``LocalCluster(processes=True, threads_per_worker=1)``, or an
  existing cluster when a scheduler address is given, through its
  `concurrent.futures` face (``Client.get_executor``). This module is the only
  one in cbopt that imports Dask.
- any other `concurrent.futures.Executor` (a `ProcessPoolExecutor`, a Dask
  ``Client.get_executor()``): used as it is and left running.
"""

from __future__ import annotations

import functools
import logging
import os
from collections.abc import Callable, Iterator
from concurrent.futures import BrokenExecutor, Executor, Future
from contextlib import contextmanager
from dataclasses import dataclass

from ..pools import process_pool
from .errors import StudyError
from .worker import init_worker

__all__ = ["EXECUTORS", "InlineExecutor", "Workers", "open_executor"]

EXECUTORS = ("serial", "process", "dask")


class InlineExecutor(Executor):
    """An executor that runs each call in this process, in `submit`.

    An exception of the call is the future's; a `KeyboardInterrupt` goes up
    to the caller at once.

    Examples
    --------
    >>> InlineExecutor().submit(pow, 2, 10).result()
    1024
    """

    def submit(self, fn, /, *args, **kwargs) -> Future:
        """Run ``fn(*args, **kwargs)`` now; its result or exception in a done future."""
        future: Future = Future()
        future.set_running_or_notify_cancel()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future


@dataclass(frozen=True)
class Workers:
    """An open executor and what the runner needs to know of it.

    Attributes
    ----------
    name : str
        ``serial``, ``process``, ``dask``, or the class name of an executor given.
    executor : concurrent.futures.Executor
    workers : int
        Chunks that run at once.
    lost : tuple of exception types
        What a future raises when a worker process died (the run is then stopped).
    stop : callable
        End the chunks that run now, where cbopt owns the workers (on Ctrl-C,
        after the runner cancelled its pending futures).
    """

    name: str
    executor: Executor
    workers: int
    lost: tuple[type[BaseException], ...] = (BrokenExecutor,)
    stop: Callable[[], None] = lambda: None


@contextmanager
def open_executor(
    executor: str | Executor, workers: int | None = None, scheduler: str | None = None
) -> Iterator[Workers]:
    """The executor named (``serial``, ``process``, ``dask``) or given, open for a run.

    An executor cbopt opens is shut down on exit (its workers ended at once if
    the run stopped on an error or Ctrl-C); one given is left to its owner.

    Parameters
    ----------
    executor : str or concurrent.futures.Executor
    workers : int, optional
        Worker processes (default: one per core); for an executor given, how many
        chunks it runs at once (default: one per core).
    scheduler : str, optional
        Address of a running Dask scheduler (``dask`` only).

    Examples
    --------
    >>> with open_executor("serial") as ex:
    ...     ex.name, ex.workers, ex.executor.submit(sum, [1, 2]).result()
    ('serial', 1, 3)
    """
    if workers is not None and workers < 1:
        raise StudyError(f"workers must be >= 1, got {workers}")
    if scheduler and executor != "dask":
        raise StudyError("--scheduler joins a Dask cluster: use it with --executor dask")
    if isinstance(executor, Executor):
        n = workers or os.cpu_count() or 1
        yield Workers(type(executor).__name__, executor, n)
    elif executor == "serial":
        yield Workers("serial", InlineExecutor(), 1)
    elif executor == "process":
        with _process(workers or os.cpu_count() or 1) as ex:
            yield ex
    elif executor == "dask":
        with _dask(workers or os.cpu_count() or 1, scheduler) as ex:
            yield ex
    else:
        raise StudyError(f"unknown executor {executor!r}; choose one of {', '.join(EXECUTORS)}")


@contextmanager
def _process(workers: int) -> Iterator[Workers]:
    preload = [f"{__package__}.worker", f"{__package__}.tasks"]
    pool = process_pool(workers, method="forkserver", preload=preload, initializer=init_worker)
    try:
        yield Workers("process", pool, workers, stop=pool.terminate_workers)
    except BaseException:
        pool.terminate_workers()
        raise
    finally:
        pool.shutdown(wait=True)


@contextmanager
def _dask(workers: int, scheduler: str | None) -> Iterator[Workers]:
    try:
        from dask.distributed import Client, LocalCluster
        from distributed.scheduler import KilledWorker
    except ImportError as exc:
        raise StudyError(f"the dask executor needs dask[distributed]: {exc}") from None
    cluster = None
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise StudyError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
        workers = max(1, len(client.nthreads()))
    else:
        cluster = LocalCluster(
            n_workers=workers,
            processes=True,
            threads_per_worker=1,
            dashboard_address=":0",
            silence_logs=logging.ERROR,
        )
        client = Client(cluster)
    executor = client.get_executor(pure=False)
    stop = functools.partial(executor.shutdown, wait=False)  # cancels its tasks
    try:
        yield Workers("dask", executor, workers, (BrokenExecutor, KilledWorker), stop)
    except BaseException:
        stop()
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
