"""Timing helpers of station placement: cold-cache control and the legacy benchmark table."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from ..angles import wrap
from ..equilibria import circling
from ..graph import PursuitGraph
from ..system import CBSystem
from .common import EDGE, TWO_PI, _single_solver_for, _solve_1d
from .fixed import _separable_solver
from .many import _multi_solver_for, place_agents


def clear_solver_caches() -> None:
    """Drop every cached placement NLP (the next call builds again; for cold timings)."""
    _multi_solver_for.cache_clear()
    _separable_solver.cache_clear()
    _single_solver_for.cache_clear()


def bench_placement(sizes: Sequence[int] = (10, 100, 1000), seed: int = 0) -> list[dict]:
    """Time the one-NLP multi-placement against k separate 1-D solves; print a table.

    Fig 2b's cycle, k jittered evenly spaced target lags, ``min_margin = 0.1``,
    ``min_separation`` a quarter of the spacing. The baseline is what a user would
    write without the vectorised NLP: one cached 1-D NLP per agent with the same
    parents (no separation). ``ratio = loop time / one-NLP time``; the one-NLP time
    includes the cold build (cache cleared).
    """
    system = CBSystem(
        PursuitGraph((1, 2, 3), (1, 2, 0)), (math.pi / 3, math.pi / 4, 5 * math.pi / 12), (1.0,) * 3
    )
    rng = np.random.default_rng(seed)
    rows = []
    for k in sizes:
        step = TWO_PI / (k + 1)
        lags = (np.arange(1, k + 1) + rng.uniform(-0.2, 0.2, k)) * step
        for e in circling(system).stations.values():  # keep clear of the cycle's stations
            d = wrap(lags - e.lag_ref)
            lags = np.where(np.abs(d) < 0.3 * step, e.lag_ref + np.copysign(0.3 * step, d), lags)
        _multi_solver_for.cache_clear()
        t0 = time.perf_counter()
        res = place_agents(
            system,
            [(100 + j, t) for j, t in enumerate(lags)],
            min_margin=0.1,
            min_separation=0.25 * step,
        )
        total = time.perf_counter() - t0
        t0 = time.perf_counter()
        lag_ref = {lab: st.lag_ref for lab, st in circling(system).stations.items()}
        lag_ref |= {lab: a.lag_ref for lab, a in res.agents.items()}
        for j, a in enumerate(res.agents.values()):
            r = float(np.mod(lags[j] - lag_ref[a.pursues], TWO_PI))
            p = [r, 0.0, math.pi / 3, 0.0, 0.1, 0.0]
            _solve_1d("circling", [r / 2], p, EDGE, math.pi - EDGE, 0.1)
        loop = time.perf_counter() - t0
        rows.append(
            {
                "k": k,
                "build_s": res.stats["build_time"],
                "solve_s": res.stats["solver_time"],
                "total_s": total,
                "iterations": res.stats["iterations"],
                "status": res.stats["status"],
                "success": res.success,
                "loop_s": loop,
                "ratio": loop / total,
            }
        )
    head = ("k", "build s", "solve s", "total s", "iter", "loop of 1-D s", "ratio", "ok")
    print("{:>6} {:>9} {:>9} {:>9} {:>6} {:>14} {:>7} {:>4}  status".format(*head))
    for r in rows:
        print(
            f"{r['k']:>6} {r['build_s']:>9.3f} {r['solve_s']:>9.3f} {r['total_s']:>9.3f} "
            f"{r['iterations']:>6} {r['loop_s']:>14.3f} {r['ratio']:>7.2f} "
            f"{'yes' if r['success'] else 'no':>4}  {r['status']}"
        )
    return rows
