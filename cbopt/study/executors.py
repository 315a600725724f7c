"""Where chunks of cases run: in this process, a process pool, or on Dask.

Every executor takes jobs ``(task, [(id, params), ...])`` one at a time
(`submit`) and hands back the results of the jobs that finished (`wait`), so
the runner claims cases just before they run (`cbopt.study.claims`). Only
worker processes run tasks (the serial executor excepted); CasADi objects are
never shipped (see `cbopt.study.worker`).

- ``serial``: one chunk after another in this process.
- ``process``: a `cbopt.pools.process_pool` (workers end with this process)
  with the forkserver start method where available (spawn otherwise; never
  fork, which would copy CasADi state), one worker per core by default.
- ``dask``: a Dask ``LocalCluster(processes=True, threads_per_worker=1)``, or an
  existing cluster when a scheduler address is given. This module is the only
  one in cbopt that imports Dask.
"""

from __future__ import annotations

import logging
import os
from collections import deque
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, wait

from ..pools import process_pool
from .errors import StudyError
from .registry import Task
from .store import CaseResult
from .worker import init_worker, run_chunk

EXECUTORS = ("serial", "process", "dask")
Job = tuple[Task, list[tuple[str, dict]]]


class SerialExecutor:
    """Run chunks in this process, in order."""

    name = "serial"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = 1
        self._queue: deque[Job] = deque()

    def __enter__(self) -> SerialExecutor:
        return self

    def __exit__(self, *exc) -> None:
        self._queue.clear()

    @property
    def in_flight(self) -> int:
        """Jobs submitted and not handed back yet."""
        return len(self._queue)

    def submit(self, job: Job) -> None:
        """Queue one job (it runs in `wait`)."""
        self._queue.append(job)

    def wait(self, timeout: float | None = None) -> Iterator[list[CaseResult]]:
        """Run the oldest queued job; its results (none if nothing is queued)."""
        if self._queue:
            task, cases = self._queue.popleft()
            yield run_chunk(task, cases)

    def stop(self) -> None:
        """Drop what is queued."""
        self._queue.clear()


class ProcessExecutor:
    """A pool of worker processes (forkserver or spawn)."""

    name = "process"

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self._pool = None
        self._futures: set = set()

    def __enter__(self) -> ProcessExecutor:
        preload = [f"{__package__}.worker", f"{__package__}.tasks"]
        self._pool = process_pool(
            self.workers, method="forkserver", preload=preload, initializer=init_worker
        )
        return self

    @property
    def in_flight(self) -> int:
        """Jobs submitted and not handed back yet."""
        return len(self._futures)

    def submit(self, job: Job) -> None:
        """Send one job to the pool."""
        if self._pool is None:
            raise RuntimeError("use the executor as a context manager")
        self._futures.add(self._pool.submit(run_chunk, *job))

    def wait(self, timeout: float | None = None) -> Iterator[list[CaseResult]]:
        """Results of the jobs that finish within `timeout` seconds (at least one if any).

        A job that raised is raised last, after every good result is handed back.
        """
        if not self._futures:
            return
        done, self._futures = wait(self._futures, timeout, FIRST_COMPLETED)
        for future in sorted(done, key=lambda f: f.exception() is not None):
            yield future.result()

    def stop(self) -> None:
        """Cancel pending chunks and end the workers now (running chunks are lost)."""
        if self._pool is None:
            return
        for f in self._futures:
            f.cancel()
        processes = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in processes:
            p.terminate()
        for p in processes:
            p.join(timeout=5)
        self._pool = None

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None:
            self.stop()
        elif self._pool is not None:
            self._pool.shutdown(wait=True)
            self._pool = None


class DaskExecutor:
    """Chunks as Dask futures on a local or remote cluster."""

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None) -> None:
        self.workers = workers or os.cpu_count() or 1
        self.scheduler = scheduler
        self._client = None
        self._cluster = None
        self._futures: set = set()

    def __enter__(self) -> DaskExecutor:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:
            raise StudyError(f"the dask executor needs dask[distributed]: {exc}") from None
        if self.scheduler:
            try:
                self._client = Client(self.scheduler, timeout="20s")
            except OSError as exc:
                raise StudyError(
                    f"cannot reach the Dask scheduler {self.scheduler}: {exc}"
                ) from None
            self.workers = max(1, len(self._client.nthreads()))
        else:
            self._cluster = LocalCluster(
                n_workers=self.workers,
                processes=True,
                threads_per_worker=1,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client = Client(self._cluster)
        return self

    @property
    def in_flight(self) -> int:
        """Jobs submitted and not handed back yet."""
        return len(self._futures)

    def submit(self, job: Job) -> None:
        """Send one job to the cluster."""
        self._futures.add(self._client.submit(run_chunk, *job, pure=False))

    def wait(self, timeout: float | None = None) -> Iterator[list[CaseResult]]:
        """Results of the jobs that finish within `timeout` seconds (at least one if any).

        A job that raised is raised last, after every good result is handed back.
        """
        from dask.distributed import wait as dask_wait

        if not self._futures:
            return
        try:
            done, rest = dask_wait(
                list(self._futures), timeout=timeout, return_when="FIRST_COMPLETED"
            )
        except TimeoutError:
            return
        self._futures = set(rest)
        for future in sorted(done, key=lambda f: f.status == "error"):
            yield future.result()

    def stop(self) -> None:
        """Cancel pending chunks."""
        if self._client is not None and self._futures:
            self._client.cancel(list(self._futures))
            self._futures = set()

    def __exit__(self, exc_type, *exc) -> None:
        if exc_type is not None:
            self.stop()
        if self._client is not None:
            self._client.close()
        if self._cluster is not None:
            self._cluster.close()
        self._client = self._cluster = None


def make_executor(name: str, workers: int | None = None, scheduler: str | None = None):
    """An executor by name (``serial``, ``process``, ``dask``)."""
    if workers is not None and workers < 1:
        raise StudyError(f"workers must be >= 1, got {workers}")
    if scheduler and name != "dask":
        raise StudyError("--scheduler joins a Dask cluster: use it with --executor dask")
    if name == "serial":
        return SerialExecutor()
    if name == "process":
        return ProcessExecutor(workers)
    if name == "dask":
        return DaskExecutor(workers, scheduler)
    raise StudyError(f"unknown executor {name!r}; choose one of {', '.join(EXECUTORS)}")
