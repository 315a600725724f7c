"""Cold-cache control of station placement (for cold timings)."""

from __future__ import annotations

from ._common import _single_solver_for
from .fixed import _separable_solver
from .many import _multi_solver_for


def clear_solver_caches() -> None:
    """Drop every cached placement NLP (the next call builds again; for cold timings)."""
    _multi_solver_for.cache_clear()
    _separable_solver.cache_clear()
    _single_solver_for.cache_clear()
