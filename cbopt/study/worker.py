"""What runs in a worker process: one chunk of cases of one task.

Workers receive the `Task` (its function pickled by reference) and the cases'
resolved parameters, never a CasADi object: each process builds and caches
its own integrators (`cbopt.simulate.integrator_for` keeps one per thread).
A process-wide lock lets only one chunk run at a time, so even a worker with
several threads (a Dask worker joined with ``--nthreads > 1``) never calls one
CasADi Function from two threads at once. Results go back as JSON text, so
the parent process only writes them.
"""

from __future__ import annotations

import datetime
import os
import signal
import socket
import threading
import time
import traceback
from collections.abc import Mapping, Sequence

from ..pools import end_with_parent
from .records import dumps
from .registry import Task
from .store import CaseResult

__all__ = [
    "init_worker",
    "run_case",
    "run_chunk",
    "worker_name",
]

_CASADI_LOCK = threading.Lock()


def worker_name() -> str:
    """``host:pid`` of this process."""
    return f"{socket.gethostname()}:{os.getpid()}"


def run_case(task: Task, cid: str, params: Mapping[str, object]) -> CaseResult:
    """Run one case; an exception becomes a ``failed`` result with its traceback."""
    start = time.perf_counter()
    try:
        text, status, error, tb = dumps(task.fn(params)), "done", None, None
    except Exception as exc:
        text, status = None, "failed"
        error, tb = _error_line(exc), traceback.format_exc()
    finished = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    elapsed = time.perf_counter() - start
    return CaseResult(cid, status, text, error, tb, elapsed, worker_name(), finished)


def run_chunk(
    task: Task, cases: Sequence[tuple[str, dict]], engine: str = "auto"
) -> list[CaseResult]:
    """Run a chunk of ``(id, params)`` cases (one chunk per process at a time).

    A task with a ``batch`` function runs the whole chunk through it (with the
    simulation `engine`, see `cbopt.engines`); each case's elapsed time is then
    its share of the chunk's. Otherwise, and if the batch function itself fails,
    the cases run one by one.
    """
    with _CASADI_LOCK:
        if task.batch is not None:
            batched = _run_batched(task, cases, engine)
            if batched is not None:
                return batched
        return [run_case(task, cid, params) for cid, params in cases]


def _run_batched(task: Task, cases, engine: str) -> list[CaseResult] | None:
    start = time.perf_counter()
    try:
        outs = task.batch([params for _, params in cases], engine)
    except Exception:
        return None
    share = (time.perf_counter() - start) / len(cases)
    finished = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
    results = []
    for (cid, _), out in zip(cases, outs, strict=True):
        try:
            if isinstance(out, Exception):
                raise out
            text, status, error, tb = dumps(out), "done", None, None
        except Exception as exc:
            text, status = None, "failed"
            error, tb = _error_line(exc), "".join(traceback.format_exception(exc))
        results.append(CaseResult(cid, status, text, error, tb, share, worker_name(), finished))
    return results


def _error_line(exc: BaseException) -> str:
    lines = str(exc).strip().splitlines() or [""]
    return f"{type(exc).__name__}: {lines[0]}".rstrip(": ")


def init_worker() -> None:
    """Pool initializer: leave Ctrl-C to the parent, exit when the parent dies.

    The parent cancels and terminates workers itself on Ctrl-C. A parent that
    is killed outright (SIGKILL) cannot: `cbopt.pools.end_with_parent` ends
    this process then.
    """
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    end_with_parent()
