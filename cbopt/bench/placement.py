"""Station-placement benchmarks as `BenchResult` rows.

Benchmarks
----------
``placement_fixed``
    `cbopt.placement.place_agents` with every parent given (the separable NLP) on the
    paper's Fig 2b cycle: n new agents, each pursuing one of the cycle's agents (every
    tenth pursues the previous new agent: chains), requested lags drawn inside the
    margin window, ``min_margin = 0.1``. Timed end to end (request checks, NLP build
    with the caches cleared before every repeat, solve, closed-form check, result
    objects); the warm time (NLP cached) is in the note. Budget: 0.2 s at n <= 10,000,
    2 s at 100,000 (the performance issue).
``placement_search``
    `place_agents` with the parent search (greedy nearest-ahead plus improvement passes)
    and separation (`search_case`), cold. Budget 1 s at
    n = 1000.

Baseline of both: what a user writes without the many-agent NLP, a Python loop of one
cached 1-D IPOPT placement per agent (``solve_1d``, started at the exact bearing) with
the same parents, on at most `base_n` agents and scaled linearly to n (the note says
when). Before timing, the loop's bearings must match cbopt's within 1e-7 rad and cbopt
must report success (`BenchmarkError` otherwise).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping, Sequence

import numpy as np

from ..angles import wrap
from ..equilibria import circling
from ..graph import PursuitGraph
from ..system import CBSystem
from .core import BenchmarkError, BenchResult, log_result, summarise, time_alternating

__all__ = [
    "AGREE",
    "FIG2B_CYCLE",
    "MIN_MARGIN",
    "bench_placement_fixed",
    "bench_placement_rows",
    "bench_placement_search",
    "fig2b_cycle",
    "fixed_case",
    "loop_of_1d",
    "search_case",
    "suite",
]

TWO_PI = 2.0 * math.pi
FIG2B_CYCLE = (PursuitGraph((1, 2, 3), (1, 2, 0)), (math.pi / 3, math.pi / 4, 5 * math.pi / 12))
MIN_MARGIN = 0.1
AGREE = 1e-7  # rad, bearings of cbopt against the loop


def fig2b_cycle() -> CBSystem:
    """The paper's Fig 2b cycle ``1>2,2>3,3>1`` (circling, ccw)."""
    graph, alpha = FIG2B_CYCLE
    return CBSystem(graph, alpha, (1.0,) * 3)


def fixed_case(n: int, seed: int = 0) -> tuple[CBSystem, dict, dict]:
    """n requests ``{label: lag}`` and parents ``{label: parent}`` (see the module doc)."""
    system = fig2b_cycle()
    rng = np.random.default_rng(seed)
    lag_e = {lab: st.lag_ref for lab, st in circling(system).stations.items()}
    labels = np.arange(10, 10 + n)
    parent = rng.integers(1, 4, n)
    chain = np.arange(n) % 10 == 9
    parent = np.where(chain, labels - 1, parent)
    rel = rng.uniform(0.3, 2.4, n)  # inside the margin-0.1 window (0.115, 2.69) rad
    base = np.array([lag_e[p] for p in parent[~chain]])
    tgt = np.empty(n)
    tgt[~chain] = base + rel[~chain]
    for j in np.flatnonzero(chain):  # a chain link lags its (new) parent's station
        tgt[j] = tgt[j - 1] + rel[j]
    tgt = np.mod(tgt, TWO_PI)
    requests = dict(zip(labels.tolist(), tgt.tolist(), strict=True))
    return system, requests, dict(zip(labels.tolist(), parent.tolist(), strict=True))


def search_case(n: int, seed: int = 0) -> tuple[CBSystem, list, float]:
    """The ``placement`` rows' case: jittered evenly spaced lags; returns the separation."""
    system = fig2b_cycle()
    rng = np.random.default_rng(seed)
    step = TWO_PI / (n + 1)
    lags = (np.arange(1, n + 1) + rng.uniform(-0.2, 0.2, n)) * step
    for e in circling(system).stations.values():  # keep clear of the cycle's stations
        d = wrap(lags - e.lag_ref)
        lags = np.where(np.abs(d) < 0.3 * step, e.lag_ref + np.copysign(0.3 * step, d), lags)
    return system, [(100 + j, float(t)) for j, t in enumerate(lags)], 0.25 * step


def loop_of_1d(system: CBSystem, requests: Mapping, parents: Mapping) -> dict:
    """The baseline: one 1-D placement NLP per agent, in a Python loop (bearings, rad)."""
    from ..placement._common import EDGE, solve_1d

    station = {lab: st.lag_ref for lab, st in circling(system).stations.items()}
    station |= requests  # a new parent is taken at its requested station
    ar = system.alpha[system.graph.components[0].reference]
    out = {}
    for lab, tgt in requests.items():
        r = float(np.mod(tgt - station[parents[lab]], TWO_PI))
        p = [r, 0.0, ar, 0.0, MIN_MARGIN, 0.0]
        out[lab] = solve_1d("circling", [r / 2], p, EDGE, math.pi - EDGE, MIN_MARGIN)[0]
    return out


def _subset(requests: Mapping, parents: Mapping, size: int) -> tuple[dict, dict]:
    """The first `size` requests, closed under parents (a chain keeps its parent)."""
    keep = dict(list(requests.items())[:size])
    return keep, {lab: parents[lab] for lab in keep}


def _compare(name: str, res, base: Mapping) -> float:
    if not res.success:
        raise BenchmarkError(f"{name}: cbopt did not place the agents: {res.message[:300]}")
    diff = max(abs(res.agents[lab].alpha - a) for lab, a in base.items())
    if not diff <= AGREE:
        raise BenchmarkError(f"{name}: bearings differ from the loop of 1-D NLPs by {diff:.3g} rad")
    return diff


def _row(
    name: str,
    n: int,
    cbopt: Callable,
    base: Callable,
    base_n: int,
    repeats: int,
    budget: float,
    note: str,
) -> BenchResult:
    t_cb, t_base = time_alternating([cbopt, base], repeats)
    scale = n / base_n
    if base_n < n:
        note += f"; baseline timed on {base_n} agents and scaled x{scale:.3g}"
    base_name = "loop of per-agent 1-D NLPs"
    t_base = [t * scale for t in t_base]
    return summarise(name, base_name, n, t_cb, t_base, None, note, budget_s=budget)


def bench_placement_fixed(
    sizes: Sequence[int] = (10_000,), repeats: int = 5, base_n: int = 2000, progress: bool = True
) -> list[BenchResult]:
    """``placement_fixed`` rows: every parent given (see the module docstring)."""
    out = []
    for n in sizes:
        row = _fixed_row(n, repeats, base_n)
        log_result(progress, row)
        out.append(row)
    return out


def _fixed_row(n: int, repeats: int, base_n: int) -> BenchResult:
    from ..placement import clear_solver_caches, place_agents

    system, requests, parents = fixed_case(n)
    sub_req, sub_par = _subset(requests, parents, min(n, base_n))
    kw = {"min_margin": MIN_MARGIN, "parents": parents}

    def warm():
        return place_agents(system, requests, **kw)

    def cold():
        clear_solver_caches()
        return warm()

    def base():
        clear_solver_caches()
        return loop_of_1d(system, sub_req, sub_par)

    res = cold()
    diff = _compare("placement_fixed", res, base())
    t_warm = min(_seconds(warm) for _ in range(3))
    note = (
        f"cold build+solve; warm {t_warm:.3g} s; {res.stats['iterations']} IPOPT "
        f"iterations, build {res.stats['build_time']:.3g} s; max |alpha - loop| "
        f"{diff:.1g} rad, max lag error {res.tried[0]['max_lag_error']:.1g} rad"
    )
    budget = 0.2 if n <= 10_000 else 2.0
    return _row("placement_fixed", n, cold, base, len(sub_req), repeats, budget, note)


def bench_placement_search(n: int = 1000, repeats: int = 3, progress: bool = True) -> BenchResult:
    """``placement_search`` row: parent search and separation (see the module docstring)."""
    from ..placement import clear_solver_caches, place_agents

    system, requests, sep = search_case(n)
    kw = {"min_margin": MIN_MARGIN, "min_separation": sep}

    def cold():
        clear_solver_caches()
        return place_agents(system, requests, **kw)

    res = cold()
    if not res.success:
        raise BenchmarkError(f"placement_search: cbopt failed: {res.message[:300]}")
    chosen = {lab: a.pursues for lab, a in res.agents.items()}
    reqs = dict(requests)

    def base():
        clear_solver_caches()
        return loop_of_1d(system, reqs, chosen)

    diff = _compare("placement_search", res, base())
    note = (
        f"cold, {res.stats['solves']} NLP solves, {res.stats['iterations']} IPOPT iterations, "
        f"build {res.stats['build_time']:.3g} s; baseline given cbopt's parents, no "
        f"separation; max |alpha - loop| {diff:.1g} rad"
    )
    row = _row("placement_search", n, cold, base, n, repeats, 1.0, note)
    log_result(progress, row)
    return row


def _seconds(fn: Callable) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def bench_placement_rows(sizes: Sequence[int], progress: bool = True) -> list[BenchResult]:
    """``placement`` rows: one NLP vs a loop of 1-D NLPs, against agent count.

    `search_case` (jittered evenly spaced lags, parent search, ``min_margin = 0.1``,
    separation a quarter of the spacing), cold (solver caches cleared); the baseline
    places the same agents with cbopt's parents, one 1-D NLP each, no separation.
    One run per size.
    """
    from ..placement import clear_solver_caches, place_agents

    out = []
    for n in sizes:
        system, requests, sep = search_case(n)
        clear_solver_caches()
        t0 = time.perf_counter()
        res = place_agents(system, requests, min_margin=MIN_MARGIN, min_separation=sep)
        total = time.perf_counter() - t0
        chosen = {lab: a.pursues for lab, a in res.agents.items()}
        loop = _seconds(functools.partial(loop_of_1d, system, dict(requests), chosen))
        row = BenchResult(
            "placement",
            "loop of per-agent 1-D NLPs (no separation)",
            int(n),
            total,
            loop,
            loop / total,
            note=f"build {res.stats['build_time']:.3f} s, solve {res.stats['solver_time']:.3f} s, "
            f"{res.stats['iterations']} IPOPT iterations, {res.stats['status']}",
        )
        log_result(progress, row)
        out.append(row)
    return out


def suite(quick: bool, targets, progress: bool) -> list[BenchResult]:
    """The placement rows of `cbopt.bench.run_benchmarks`.

    Quick: ``placement`` at 10 and 100, ``placement_fixed`` at 1000 and
    ``placement_search`` at 100 (a few seconds). Full: ``placement`` at 10 and 100,
    ``placement_fixed`` at 10,000 and 100,000, ``placement_search`` at 1000.
    """
    rows = bench_placement_rows((10, 100), progress)
    if quick:
        rows += bench_placement_fixed((1000,), repeats=3, base_n=300, progress=progress)
        rows.append(bench_placement_search(100, repeats=3, progress=progress))
    else:
        rows += bench_placement_fixed((10_000, 100_000), repeats=5, progress=progress)
        rows.append(bench_placement_search(1000, repeats=5, progress=progress))
    return rows
