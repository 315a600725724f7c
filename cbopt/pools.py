"""Process pools whose workers end with the process that started them.

A `concurrent.futures.ProcessPoolExecutor` worker whose parent is killed
outright (SIGKILL, the out-of-memory killer) is not told: it waits on its task
queue, or finishes a long task, for ever. Every pool cbopt starts comes from
`process_pool`, whose workers first run `end_with_parent`: a daemon thread
waits on the parent's sentinel (`multiprocessing.parent_process`, a pipe the
operating system closes when the parent dies, under spawn and forkserver
alike) and ends the worker at once. Where no sentinel exists (a process not
started by `multiprocessing`) the thread polls the parent pid instead. The
worker's exit takes effect as soon as the Python interpreter gets control
back (CasADi calls return within their output step). The same thread ends the
workers when their pool's `ProcessPool.terminate_workers` is called (a run
stopped by Ctrl-C), so no pool is ever stopped through its private parts.

`process_pool` workers never fork: the start method is ``spawn`` or
``forkserver``, since a run's process may hold threads (progress bars, Dask,
CasADi thread maps) whose locks a forked copy would inherit held. The one forked
pool, `cbopt._side.side_executor`, forks only a process that has no other thread.
"""

from __future__ import annotations

import functools
import multiprocessing as mp
import os
import threading
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor

__all__ = [
    "POLL",
    "ProcessPool",
    "end_with_parent",
    "process_pool",
]

POLL = 0.5
"""Seconds between parent-pid checks where the parent has no sentinel."""


def end_with_parent() -> None:
    """Exit this process (status 1) as soon as its parent process is gone.

    Idempotent: a second call in the same process does nothing.
    """
    if any(t.name == "cbopt-parent-watch" for t in threading.enumerate()):
        return
    parent = mp.parent_process()
    if parent is not None:

        def watch() -> None:
            parent.join()
            os._exit(1)

    else:
        ppid = os.getppid()

        def watch() -> None:
            while os.getppid() == ppid:
                time.sleep(POLL)
            os._exit(1)

    threading.Thread(target=watch, name="cbopt-parent-watch", daemon=True).start()


def _end_on(event) -> None:
    """Exit this process (status 1) as soon as `event` is set."""

    def watch() -> None:
        event.wait()
        os._exit(1)

    threading.Thread(target=watch, name="cbopt-stop-watch", daemon=True).start()


def _initialise(initializer: Callable[[], None] | None, end_now) -> None:
    end_with_parent()
    _end_on(end_now)
    if initializer is not None:
        initializer()


class ProcessPool(ProcessPoolExecutor):
    """A `ProcessPoolExecutor` whose workers end with their parent, or when told to.

    Made by `process_pool`; `terminate_workers` ends every worker at once.
    """

    def __init__(
        self, workers: int, mp_context, initializer: Callable[[], None] | None = None
    ) -> None:
        self._end_now = mp_context.Event()
        init = functools.partial(_initialise, initializer, self._end_now)
        super().__init__(workers, mp_context=mp_context, initializer=init)

    def terminate_workers(self) -> None:
        """End every worker now (calls they run are lost) and shut the pool down.

        Pending calls are cancelled; the workers exit as soon as their Python
        interpreter gets control back.
        """
        self._end_now.set()
        self.shutdown(wait=True, cancel_futures=True)


def process_pool(
    workers: int,
    *,
    method: str = "spawn",
    preload: Sequence[str] = (),
    initializer: Callable[[], None] | None = None,
) -> ProcessPool:
    """A process pool of `workers` processes that end when this process ends.

    Parameters
    ----------
    workers : int
        Worker processes.
    method : {"spawn", "forkserver"}
        Start method; ``forkserver`` falls back to ``spawn`` where it is missing.
    preload : sequence of str
        Modules the fork server imports once (``forkserver`` only).
    initializer : callable, optional
        A module-level function each worker runs after `end_with_parent`.

    Examples
    --------
    >>> with process_pool(1) as pool:
    ...     pool.submit(pow, 2, 10).result()
    1024
    """
    if method not in ("spawn", "forkserver"):
        raise ValueError(f"start method must be spawn or forkserver, got {method!r}")
    if method not in mp.get_all_start_methods():
        method = "spawn"
    ctx = mp.get_context(method)
    if method == "forkserver" and preload:
        ctx.set_forkserver_preload(list(preload))
    return ProcessPool(workers, ctx, initializer)
