"""Work that runs beside the caller: one forked child process, or inline.

`side_executor` gives a ``concurrent.futures`` executor whose tasks run in one
forked child while the caller goes on (a stability or study report draws one set
of figures there while it draws the others), when forking is safe; otherwise (or
with one CPU) the tasks run inline, in `InlineExecutor.submit`. Forking is safe
here when the process is on Linux, has no other thread (a thread holding a lock at
the fork leaves the child's copy of that lock held for ever) and has not loaded
heyoka (its LLVM runtime keeps threads and state a child must not inherit). The
worker ends with its parent (`cbopt.pools.ProcessPool`) and is terminated when the
block is left by an exception. A worker that dies is not fatal: `side_result`
runs its task again inline.
"""

from __future__ import annotations

import multiprocessing
import os
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager

__all__ = ["InlineExecutor", "discard", "fork_is_safe", "side_executor", "side_result"]


class InlineExecutor(Executor):
    """An executor that runs each task at once, in the caller (the fallback of forking)."""

    def submit(self, fn: Callable, /, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # delivered by result(), as a process pool would
            future.set_exception(exc)
        return future


def fork_is_safe() -> bool:
    """Whether this process may fork a worker now (module docstring).

    Examples
    --------
    >>> isinstance(fork_is_safe(), bool)
    True
    """
    return (
        sys.platform.startswith("linux")
        and (os.cpu_count() or 1) > 1
        and threading.active_count() == 1
        and "heyoka" not in sys.modules
    )


@contextmanager
def side_executor() -> Iterator[Executor]:
    """One forked worker while the block runs (or an `InlineExecutor`); joined on leaving.

    The worker is forked at the first ``submit``, so it inherits the process as it
    is then; tasks and results are pickled as in any process pool.
    """
    if not fork_is_safe():
        yield InlineExecutor()
        return
    from .pools import ProcessPool

    pool = ProcessPool(1, multiprocessing.get_context("fork"))
    try:
        yield pool
    except BaseException:  # Ctrl-C, or the caller failed: its side work is not wanted
        pool.terminate_workers()
        raise
    finally:
        pool.shutdown(wait=True)


def discard(executor: Executor) -> None:
    """Stop what `executor` (from `side_executor`) runs; its results are not wanted."""
    terminate = getattr(executor, "terminate_workers", None)
    if terminate is not None:
        terminate()


def side_result(future: Future, fn: Callable, /, *args, **kwargs):
    """``future.result()``, or ``fn(*args, **kwargs)`` inline if the worker died under it."""
    try:
        return future.result()
    except BrokenProcessPool:
        return fn(*args, **kwargs)
