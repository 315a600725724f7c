"""Benchmarks: cbopt against what a user would write with numpy and scipy.

Every benchmark names its baseline, checks that cbopt and the baseline agree
numerically *before* timing anything (a `BenchmarkError` otherwise), then times
the two alternately (ABBA order) over several repeats and reports medians, the
min/max spread and the ratio ``baseline_s / cbopt_s`` (> 1: cbopt is faster).

Modules: `cbopt.bench.core` (result rows, timing, table),
`cbopt.bench.rhs` (numpy baseline RHS, model build, RHS evaluation),
`cbopt.bench.simulation` (single simulations, scaling),
`cbopt.bench.stability` (stability maps), `cbopt.bench.batch` (many small
simulations, workers), `cbopt.bench.placement`, `cbopt.bench.latency`
(whole commands as a user runs them, against time budgets) and
`cbopt.bench.memory` (peak memory of whole runs, against memory budgets).
Run ``cbopt bench [--quick] [--json FILE]`` or ``python -m cbopt.bench``.
"""

from __future__ import annotations

import os
import platform
from collections.abc import Mapping

import casadi as ca
import numpy as np

from . import batch, engines, latency, memory, placement, simulation, stability
from .core import (
    BenchmarkError,
    BenchResult,
    format_notes,
    format_table,
    log,
    single_threaded,
    time_alternating,
)
from .placement import bench_placement_rows
from .rhs import bench_model_build, bench_rhs_eval, numpy_rhs
from .simulation import (
    FIG2B_ALPHA,
    FIG2B_GRAPH,
    bench_simulate,
    bench_simulate_cycle,
    bench_simulate_fig2b,
    circling_state,
)

__all__ = [
    "FIG2B_ALPHA",
    "FIG2B_GRAPH",
    "TARGETS",
    "BenchResult",
    "BenchmarkError",
    "bench_model_build",
    "bench_placement_rows",
    "bench_rhs_eval",
    "bench_simulate",
    "bench_simulate_cycle",
    "bench_simulate_fig2b",
    "circling_state",
    "environment",
    "format_notes",
    "format_table",
    "numpy_rhs",
    "run_benchmarks",
    "time_alternating",
]

SUITES = (
    simulation.suite,
    stability.suite,
    batch.suite,
    engines.suite,
    placement.suite,
    latency.suite,
    memory.suite,
)
"""Benchmark sections run in order by `run_benchmarks`: ``(quick, targets, progress) -> rows``."""


def environment() -> dict:
    """Versions and machine facts that the timings depend on."""
    import scipy

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": ca.__version__,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }


TARGETS = {
    "simulate_1000": 5.0,
    "simulate_10000": 5.0,
    "simulate_fig2b": 10.0,
    **stability.TARGETS,
    **batch.TARGETS,
    **engines.TARGETS,
}
"""Minimum ratios (baseline / cbopt) from the performance issue; others are reported only."""


def run_benchmarks(
    quick: bool = False,
    progress: bool = True,
    targets: Mapping[str, float] | None = None,
) -> list[BenchResult]:
    """Run every benchmark section in `SUITES` and return the rows.

    Parameters
    ----------
    quick : bool
        Smaller sizes and fewer repeats (seconds instead of minutes).
    progress : bool
        Print each result as it is measured.
    targets : mapping of str to float, optional
        Minimum ratio per benchmark name (e.g. ``{"simulate_1000": 5.0}``).

    Returns
    -------
    list of BenchResult

    Examples
    --------
    >>> results = run_benchmarks(quick=True, progress=False)  # doctest: +SKIP
    >>> print(format_table(results))  # doctest: +SKIP
    """
    targets = dict(targets or {})
    log(progress, "cbopt benchmarks (ratio = baseline / cbopt, > 1: cbopt faster)")
    log(progress, "  " + ", ".join(f"{k} {v}" for k, v in environment().items()))
    results: list[BenchResult] = []
    with single_threaded():  # honest baselines: no threaded BLAS
        for section in SUITES:
            log(progress, f"{section.__module__.rsplit('.', 1)[-1]} benchmarks")
            results.extend(section(quick, targets, progress))
    return results
