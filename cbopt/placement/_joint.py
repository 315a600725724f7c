"""The joint placement NLP of `cbopt.placement.place_agents` and `cover`.

One NLP over every station at once per parent assignment (`multi_solver_for`,
cached per thread), the greedy parent choice and the improvement passes
(`place_many`); the package docstring describes the design.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .._threads import per_thread_cache
from ..graph import PursuitGraph
from ._common import (
    CA_OPS,
    EDGE,
    EXACT,
    NP_OPS,
    SOLVED,
    TWO_PI,
    Circle,
    branch_margin,
    branch_values,
    half_range,
    ipopt_options,
    lag_error,
    rh_rows,
)

__all__ = ["Layout", "layout", "multi_solver_for", "place_many"]


# ------------------------------------------------------------------ many agents
def _multi_solver(n_total: int, pos: tuple, ppos: tuple, gaps: bool) -> tuple:
    """The calling thread's cached joint NLP: (solver, build s, cached)."""
    hits = multi_solver_for.cache_info().hits
    solver, build = multi_solver_for(n_total, pos, ppos, gaps)
    return solver, build, multi_solver_for.cache_info().hits > hits


@per_thread_cache(maxsize=8)
def multi_solver_for(n_total: int, pos: tuple, ppos: tuple, gaps: bool):
    """ONE NLP for k stations (MX); cached per thread on the sizes and index vectors.

    x = [Z (n_total stations, sorted order); alpha (k new agents); gap],
    p = [target (k); weight (k); wrap (k); alpha_ref; min_margin; cover].
    The adjacent-gap rows are left out when no separation or coverage is asked for.
    """
    start = time.perf_counter()
    k = len(pos)
    z, a, gap = ca.MX.sym("z", n_total), ca.MX.sym("alpha", k), ca.MX.sym("gap")
    p = ca.MX.sym("p", 3 * k + 3)
    tgt, w, nwrap = p[:k], p[k : 2 * k], p[2 * k : 3 * k]
    ar, m, cover = p[3 * k], p[3 * k + 1], p[3 * k + 2]
    zn, zp = z[list(pos)], z[list(ppos)]
    f = ca.dot(w, 1 - ca.cos(zn - tgt)) - cover * gap
    link = zn - zp - 2 * ca.sign(ca.sin(ar)) * a + TWO_PI * nwrap
    h1, h2 = rh_rows(CA_OPS, a, ar, 0.0, m)
    rows = [link, h1, h2]
    if gaps:
        rows.append(ca.vertcat(z[1:] - z[:-1], z[0] + TWO_PI - z[n_total - 1]) - gap)
    nlp = {"x": ca.vertcat(z, a, gap), "p": p, "f": f, "g": ca.vertcat(*rows)}
    solver = ca.nlpsol("place_many", "ipopt", nlp, ipopt_options(1e-12))
    return solver, time.perf_counter() - start


@dataclass(frozen=True)
class Layout:
    labels: tuple  # existing agents (graph order), then the new ones (request order)
    n_e: int
    lam0: np.ndarray  # initial station of every agent (lag behind the reference)
    posof: np.ndarray  # agent -> position in the fixed cyclic order


def layout(circ: Circle, graph: PursuitGraph, new_lags: np.ndarray) -> Layout:
    n_e = graph.n - len(new_lags)
    lam = np.concatenate([[circ.lag_ref[lab] for lab in graph.labels[:n_e]], new_lags])
    is_new = np.arange(graph.n) >= n_e
    order = np.lexsort((np.arange(graph.n), is_new, lam))
    posof = np.empty(graph.n, dtype=int)
    posof[order] = np.arange(graph.n)
    return Layout(graph.labels, n_e, lam, posof)


def _choose(circ, lay, lam, m, rule, allow_chains, fixed) -> np.ndarray:
    """Parent of every new agent (agent indices): nearest ahead or largest margin."""
    n_e = lay.n_e
    t = lam[n_e:]
    rel = np.mod(t[:, None] - lam[None, :], TWO_PI)
    allowed = np.ones(rel.shape, dtype=bool)
    earlier = lay.posof[None, n_e:] < lay.posof[n_e:, None]
    allowed[:, n_e:] = earlier if allow_chains else False
    allowed &= (rel > 2 * EDGE) & (rel < TWO_PI - 2 * EDGE)
    with np.errstate(all="ignore"):
        mar = np.where(
            allowed, branch_margin(NP_OPS, circ.sense * rel / 2, circ.alpha_ref, 0.0), -np.inf
        )
    ok = mar >= (-np.inf if m is None else m + 1e-6)  # a buffer: no borderline parents
    score = np.where(ok, rel if rule == "nearest-ahead" else -mar, np.inf)
    choice = np.argmin(score, axis=1)
    none = ~ok.any(axis=1)
    choice[none] = np.argmax(mar[none], axis=1)
    for j, par in fixed.items():
        choice[j] = par
    return choice


def _solve(circ, lay, parent, lam_init, tgt, w, cover, m, sep):
    """Build (or reuse) and solve the NLP for one parent assignment."""
    n_total, n_e = len(lay.lam0), lay.n_e
    k = n_total - n_e
    pos, ppos = lay.posof[n_e:], lay.posof[parent]
    gaps_on = bool(cover) or sep > 0
    solver, build, cached = _multi_solver(
        n_total, tuple(pos.tolist()), tuple(ppos.tolist()), gaps_on
    )
    nwrap = (ppos > pos).astype(float)
    a_lo, a_hi = half_range(circ.sense)
    z_lo, z_hi = np.full(n_total, -math.pi), np.full(n_total, 3 * math.pi)
    z_lo[lay.posof[:n_e]] = z_hi[lay.posof[:n_e]] = lay.lam0[:n_e]
    z0 = np.empty(n_total)
    z0[lay.posof] = lam_init
    rel0 = lam_init[n_e:] - lam_init[parent] + TWO_PI * nwrap
    a0 = np.clip(circ.sense * rel0 / 2, a_lo, a_hi)
    new_at = np.zeros(n_total, dtype=bool)
    new_at[pos] = True
    pair = new_at | np.roll(new_at, -1)  # gap i -> i+1 touches a new agent
    inf = np.full(k, np.inf)
    lbg = [np.zeros(k), -inf, np.zeros(k) if m is not None else -inf]
    ubg = [np.zeros(k), np.zeros(k) if m is not None else inf, inf]
    if gaps_on:
        lbg.append(np.where(pair, 0.0, -np.inf))
        ubg.append(np.full(n_total, np.inf))
    tic = time.perf_counter()
    res = solver(
        x0=np.concatenate([z0, a0, [sep]]),
        p=np.concatenate([tgt, w, nwrap, [circ.alpha_ref, m or 0.0, cover]]),
        lbx=np.concatenate([z_lo, np.full(k, a_lo), [sep]]),
        ubx=np.concatenate([z_hi, np.full(k, a_hi), [TWO_PI if cover else sep]]),
        lbg=np.concatenate(lbg),
        ubg=np.concatenate(ubg),
    )
    secs = time.perf_counter() - tic
    st = solver.stats()
    x = np.asarray(res["x"]).ravel()
    z, alpha = x[:n_total], np.clip(x[n_total : n_total + k], a_lo, a_hi)
    gaps = np.diff(np.concatenate([z, [z[0] + TWO_PI]]))
    margin = branch_values(alpha, circ.alpha_ref)["margin"]
    err = lag_error(z[pos], tgt) * (w > 0)
    if gaps_on:
        smallest = float(gaps[pair].min()) if pair.any() else math.inf
    else:  # order not enforced: the gaps of the sorted stations (no requirement)
        ring = np.sort(np.mod(z, TWO_PI))
        smallest = float(np.diff(np.concatenate([ring, [ring[0] + TWO_PI]])).min())
    ok = st["return_status"] in SOLVED
    ok = ok and (m is None or margin.min() >= m - 1e-7) and (smallest >= sep - 1e-7 or not gaps_on)
    return SimpleNamespace(
        parent=parent,
        lam=z[lay.posof],
        alpha=alpha,
        margin=margin,
        err=err,
        gap=smallest,
        feasible=bool(ok),
        status=st["return_status"],
        iterations=int(st["iter_count"]),
        time=secs,
        build=build,
        cached=cached,
        gaps=gaps,
        pair=pair,
    )


def _better(new, old, cover) -> bool:
    if new.feasible != old.feasible:
        return new.feasible
    e_new, e_old = float(new.err.max(initial=0)), float(old.err.max(initial=0))
    if abs(e_new - e_old) > max(EXACT, 1e-3 * e_old):
        return e_new < e_old
    if cover and abs(new.gap - old.gap) > 1e-9:
        return new.gap > old.gap
    return float(new.margin.min()) > float(old.margin.min()) + 1e-9


def _record(rule, sol, changed, accepted) -> dict:
    return {
        "rule": rule,
        "parents_changed": changed,
        "status": sol.status,
        "iterations": sol.iterations,
        "max_lag_error": float(sol.err.max(initial=0)),
        "min_margin": float(sol.margin.min()),
        "smallest_gap": sol.gap,
        "feasible": sol.feasible,
        "accepted": accepted,
        "rebuilt": not sol.cached,
    }


def place_many(circ, graph, new_lags, tgt, w, cover, m, sep, fixed, allow_chains, max_passes):
    start = time.perf_counter()
    lay = layout(circ, graph, new_lags)
    parent = _choose(circ, lay, lay.lam0, m, "nearest-ahead", allow_chains, fixed)
    best = _solve(circ, lay, parent, lay.lam0, tgt, w, cover, m, sep)
    tried = [_record("nearest-ahead", best, len(parent), True)]
    sols = [best]
    for _ in range(max_passes):
        cand = _choose(circ, lay, best.lam, m, "largest-margin", allow_chains, fixed)
        changed = int(np.sum(cand != best.parent))
        if not changed:
            break
        sol = _solve(circ, lay, cand, best.lam, tgt, w, cover, m, sep)
        sols.append(sol)
        accepted = _better(sol, best, cover)
        tried.append(_record("largest-margin", sol, changed, accepted))
        if not accepted:
            break
        best = sol
    return lay, best, tried, sols, time.perf_counter() - start
