"""cbopt's threading policy, and the per-thread cache that carries it out.

Threading policy
----------------
- **Solvers are per thread.** A CasADi integrator or NLP solver (``nlpsol``)
  keeps per-call state (its work memory, the ``stats()`` of its last call), so
  cbopt never calls one solver object from two threads: every cached solver
  (`cbopt.simulate.integrator_for`, the station-placement NLPs) is cached with
  `per_thread_cache`, which gives each thread its own copy, built on the thread's
  first call. Calling `cbopt.simulate`, `cbopt.classify` or
  `cbopt.placement.place_agent` / `place_agents` from several threads at once, on
  the same `CBSystem` or not, is safe and gives the serial results.
- **Plain Functions are shared.** Models, Jacobians and compiled right-hand sides
  (`cbopt.models`, `cbopt.rhs`) are evaluated by every thread; CasADi checks out
  separate work memory for concurrent calls of one Function. CasADi's own
  ``Function.map(n, "thread", k)`` is fine (`cbopt.stability_map` uses it).
- **Processes need nothing.** Each process builds its own objects (no CasADi
  object is ever pickled); study workers run one chunk at a time.
- Nothing else in cbopt is mutable module state: registries are tables built on
  demand (`cbopt.study.registry`), results are frozen.
"""

from __future__ import annotations

import functools
import itertools
import threading
from collections.abc import Callable
from typing import Any

__all__ = ["per_thread_cache"]


class _PerThreadCache:
    """`fn` cached by ``functools.lru_cache``, one cache per thread (see `per_thread_cache`)."""

    def __init__(self, fn: Callable[..., Any], maxsize: int | None) -> None:
        self._fn = fn
        self._maxsize = maxsize
        self._local = threading.local()
        self._generations = itertools.count()
        self._generation = next(self._generations)
        functools.update_wrapper(self, fn)

    def _cached(self) -> Callable[..., Any]:
        local = self._local
        if getattr(local, "generation", None) != self._generation:
            local.cached = functools.lru_cache(maxsize=self._maxsize)(self._fn)
            local.generation = self._generation
        return local.cached

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._cached()(*args, **kwargs)

    def cache_info(self) -> tuple:
        """The calling thread's ``lru_cache`` statistics."""
        return self._cached().cache_info()

    def cache_clear(self) -> None:
        """Drop every thread's cached values (each builds again on its next call)."""
        self._generation = next(self._generations)


def per_thread_cache(maxsize: int | None = 128) -> Callable[[Callable[..., Any]], _PerThreadCache]:
    """Like ``functools.lru_cache(maxsize)``, but every thread has its own cache.

    For functions that build CasADi solvers: a thread never gets an object that
    another thread built (the module docstring's policy). ``cache_clear()`` clears
    the caches of all threads; ``cache_info()`` is the calling thread's.

    Examples
    --------
    >>> from concurrent.futures import ThreadPoolExecutor
    >>> @per_thread_cache(maxsize=4)
    ... def box(k):
    ...     return [k]
    >>> box(1) is box(1)
    True
    >>> with ThreadPoolExecutor(1) as pool:
    ...     pool.submit(box, 1).result() is box(1)
    False
    """

    def decorate(fn: Callable[..., Any]) -> _PerThreadCache:
        return _PerThreadCache(fn, maxsize)

    return decorate
