"""Cold-cache control of station placement (for cold timings)."""

from __future__ import annotations

from ._common import single_solver
from ._joint import multi_solver_for
from .fixed import separable_solver_for
from .robust import robust_solver


def clear_solver_caches() -> None:
    """Drop every thread's cached placement NLPs (the next call builds again; cold timings)."""
    multi_solver_for.cache_clear()
    separable_solver_for.cache_clear()
    single_solver.cache_clear()
    robust_solver.cache_clear()
