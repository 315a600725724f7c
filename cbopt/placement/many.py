"""Placing many agents at once (one NLP per parent assignment) and coverage."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .._threads import per_thread_cache
from ..equilibria import circling
from ..errors import ParameterError
from ..graph import Label, PursuitGraph
from ..system import CBSystem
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
    circle_of,
    fa,
    fmt_margin,
    fmt_small,
    half_range,
    ipopt_options,
    lag_error,
    margin_level,
    rh_rows,
)
from .fixed import (
    check,
    closed_form_start,
    lag_window,
    relative_lags,
    solve_fixed,
)
from .inputs import fixed_parents, new_graph, parse_requests
from .results import AgentTable, MultiPlacement

__all__ = [
    "cover",
    "place_agents",
]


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
class _Layout:
    labels: tuple  # existing agents (graph order), then the new ones (request order)
    n_e: int
    lam0: np.ndarray  # initial station of every agent (lag behind the reference)
    posof: np.ndarray  # agent -> position in the fixed cyclic order


def _layout(circ: Circle, graph: PursuitGraph, new_lags: np.ndarray) -> _Layout:
    n_e = graph.n - len(new_lags)
    lam = np.concatenate([[circ.lag_ref[lab] for lab in graph.labels[:n_e]], new_lags])
    is_new = np.arange(graph.n) >= n_e
    order = np.lexsort((np.arange(graph.n), is_new, lam))
    posof = np.empty(graph.n, dtype=int)
    posof[order] = np.arange(graph.n)
    return _Layout(graph.labels, n_e, lam, posof)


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


def _place_many(circ, graph, new_lags, tgt, w, cover, m, sep, fixed, allow_chains, max_passes):
    start = time.perf_counter()
    lay = _layout(circ, graph, new_lags)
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


def _finish(circ, lay, best, tried, sols, elapsed, tgt, m, sep, cover, extra) -> MultiPlacement:
    system, n_e = circ.system, lay.n_e
    k = len(lay.labels) - n_e
    graph = PursuitGraph(lay.labels, (*system.graph.targets, *best.parent.tolist()))
    new = CBSystem(graph, (*system.alpha, *best.alpha.tolist()), (*system.mu, *(1.0,) * k))
    eq = circling(new)
    lag_ref = np.array([eq.stations[lab].lag_ref for lab in lay.labels])
    v = branch_values(best.alpha, circ.alpha_ref)
    lag = np.mod(v["lag"], TWO_PI)
    err = lag_error(lag_ref[n_e:], tgt) if not cover else np.zeros(k)
    agents = _table(lay.labels, n_e, best.parent, best.alpha, lag, lag_ref[n_e:], tgt, err, v)
    if cover:
        agents.columns["target_lag_ref"] = None
    ring = np.sort(lag_ref)
    smallest = float(np.diff(np.concatenate([ring, [ring[0] + TWO_PI]])).min())
    ok = best.feasible and float(err.max(initial=0)) <= EXACT
    if ok:
        head = "covered" if cover else f"placed {k} agents"
        message = (
            f"{head}: max lag error {float(err.max(initial=0)):.2g} rad, smallest margin "
            f"{fmt_margin(float(v['margin'].min()))}, smallest gap {fa(smallest)}"
        )
    else:
        message = _explain_many(circ, lay, best, err, m, sep, len(lag_ref))
    stats = {
        "status": best.status,
        "iterations": sum(s.iterations for s in sols),
        "time": elapsed,
        "solver_time": sum(s.time for s in sols),
        "build_time": sum(s.build for s in sols if not s.cached),
        "solves": len(sols),
    } | extra
    return MultiPlacement(
        success=ok,
        message=message,
        agents=agents,
        system=new,
        smallest_gap=smallest,
        tried=tuple(tried),
        stats=stats,
    )


def _explain_many(circ, lay, sol, err, m, sep, n_total) -> str:
    parts = []
    if sol.status not in SOLVED:
        parts.append(f"the NLP did not converge ({sol.status})")
    if sep > 0 and n_total * sep > TWO_PI + 1e-12:
        parts.append(
            f"min separation {fa(sep)} fits at most {math.floor(TWO_PI / sep)} agents on the "
            f"circle, the collective would have {n_total}"
        )
    n_e, lam = lay.n_e, lay.lam0
    at_pos = np.argsort(lay.posof)  # position -> agent
    window = lag_window(m, circ.alpha_ref)
    bad = np.nonzero((err > EXACT) | (sol.margin < (-np.inf if m is None else m - 1e-7)))[0]
    for j in bad[:5]:
        u, par = n_e + j, int(sol.parent[j])
        why = []
        rel = float(np.mod(lam[u] - lam[par], TWO_PI))
        if window is None:
            why.append(f"no lag reaches margin {m:g} on this circle")
        elif rel <= 2 * EDGE or rel >= TWO_PI - 2 * EDGE:
            why.append(
                f"the station is {lay.labels[par]}'s own (no bearing alpha_b != 0 holds it): "
                "choose another parent"
            )
        elif not window[0] <= rel <= window[1]:
            lo, hi = (float(np.mod(lam[par] + w, TWO_PI)) for w in window)
            why.append(f"margin >= {m:g} via {lay.labels[par]} allows lags {fa(lo)} to {fa(hi)}")
        if min(rel, TWO_PI - rel) < 1e-3 and err[j] < 1e-3:
            why.append(
                f"it is {fmt_small(min(rel, TWO_PI - rel))} from {lay.labels[par]}'s station: "
                "alpha_b sits at the existence bound alpha_b = 0 (choose another parent)"
            )
        if par >= n_e and err[par - n_e] > EXACT:
            why.append(f"its parent {lay.labels[par]} is off station")
        at = lay.posof[u]
        prev, nxt = at_pos[at - 1], at_pos[(at + 1) % n_total]
        for v in (prev, nxt):
            if sep > 0 and lag_error(lam[v], lam[u]) < sep:
                why.append(f"separation {fa(sep)} from {lay.labels[v]} (at {fa(lam[v])})")
        if why and window is not None and sol.status not in SOLVED:
            why.append(
                f"the fixed cyclic order keeps it between {lay.labels[prev]} at "
                f"{fa(lam[prev])} and {lay.labels[nxt]} at {fa(lam[nxt])}"
            )
        kids = np.nonzero(sol.parent == u)[0]
        if m is not None and kids.size and np.min(np.abs(sol.margin[kids] - m)) < 1e-5:
            why.append(f"the margin of its pursuer {lay.labels[n_e + kids[0]]}")
        parts.append(
            f"agent {lay.labels[u]} misses lag {fa(lam[u])} behind {circ.ref} by "
            f"{fmt_small(err[j])} (margin {fmt_margin(sol.margin[j])}): "
            f"{'; '.join(why) or 'see the solver'}"
        )
    if len(bad) > 5:
        parts.append(f"... {len(bad) - 5} more agents off station")
    return "; ".join(parts) or "constraints not met"


def _table(labels, n_e, parent, alpha, lag, lag_ref, tgt, err, v) -> AgentTable:
    """The per-agent arrays of a multi-placement as a label -> PlacedAgent mapping."""
    return AgentTable(
        labels[n_e:],
        [labels[i] for i in parent.tolist()],
        {
            "alpha": alpha,
            "lag": lag,
            "lag_ref": lag_ref,
            "target_lag_ref": tgt,
            "lag_error": err,
            "margin": v["margin"],
            "d_lag_d_alpha": v["d_lag"],
            "d_margin_d_alpha": v["d_margin"],
        },
    )


def _place_fixed(circ, graph, tgt, fixed, m, start) -> MultiPlacement:
    """Every parent given, no separation: the separable NLP and its closed-form check."""
    system, n_e, k = circ.system, circ.system.n, len(tgt)
    parent = np.empty(k, dtype=int)
    parent[np.fromiter(fixed.keys(), int, k)] = np.fromiter(fixed.values(), int, k)
    lag_ref_e = np.array([circ.lag_ref[lab] for lab in graph.labels[:n_e]])
    rel = relative_lags(lag_ref_e, tgt, parent)
    sol = solve_fixed(circ, rel, m)
    a_lo, a_hi = half_range(circ.sense)
    chk = check(circ, lag_ref_e, parent, np.clip(sol.alpha, a_lo, a_hi), tgt, m)
    alpha = np.where(np.isfinite(sol.alpha), np.clip(sol.alpha, a_lo, a_hi), np.nan)
    bad_alpha = np.flatnonzero(~np.isfinite(alpha))
    if bad_alpha.size:  # keep the system valid; those agents are reported as failed
        alpha[bad_alpha] = circ.sense * closed_form_start(rel, None)[bad_alpha]
    new = CBSystem(
        PursuitGraph(graph.labels, (*system.graph.targets, *parent.tolist())),
        (*system.alpha, *alpha.tolist()),
        (*system.mu, *(1.0,) * k),
    )
    v = branch_values(alpha, circ.alpha_ref)
    v["margin"] = chk.margin
    agents = _table(graph.labels, n_e, parent, alpha, chk.lag, chk.lag_ref, tgt, chk.err, v)
    ring = np.sort(np.concatenate([lag_ref_e, chk.lag_ref]))
    smallest = float(np.diff(np.concatenate([ring, [ring[0] + TWO_PI]])).min())
    ok = sol.converged and bool(chk.ok.all()) and not bad_alpha.size
    if ok:
        message = (
            f"placed {k} agents (fixed parents): max lag error {float(chk.err.max()):.2g} rad, "
            f"smallest margin {fmt_margin(float(chk.margin.min()))}, smallest gap {fa(smallest)}"
        )
    else:
        lay = _layout(circ, graph, tgt)
        why = SimpleNamespace(status=sol.status, parent=parent, margin=chk.margin)
        message = _explain_many(circ, lay, why, chk.err, m, 0.0, n_e + k)
        if bad_alpha.size:
            message = (
                f"the solver returned a non-finite bearing for agent "
                f"{graph.labels[n_e + int(bad_alpha[0])]} ({bad_alpha.size} in all); " + message
            )
    record = {
        "rule": "fixed",
        "parents_changed": 0,
        "status": sol.status,
        "iterations": sol.iterations,
        "max_lag_error": float(chk.err.max()),
        "min_margin": float(chk.margin.min()),
        "smallest_gap": smallest,
        "feasible": ok,
        "accepted": True,
        "rebuilt": not sol.cached,
    }
    stats = {
        "status": sol.status,
        "iterations": sol.iterations,
        "time": time.perf_counter() - start,
        "solver_time": sol.time,
        "build_time": 0.0 if sol.cached else sol.build,
        "solves": 1,
        "method": "fixed parents: separable NLP",
    }
    return MultiPlacement(
        success=ok,
        message=message,
        agents=agents,
        system=new,
        smallest_gap=smallest,
        tried=(record,),
        stats=stats,
    )


def place_agents(
    system: CBSystem,
    requests: Mapping[Label, float] | Sequence[tuple],
    *,
    min_margin: float | None = 0.0,
    min_separation: float = 0.0,
    parents: Mapping[Label, Label] | None = None,
    allow_chains: bool = True,
    max_passes: int = 3,
) -> MultiPlacement:
    """Place k new agents at k target lags with one NLP (see the module's Design).

    Parameters
    ----------
    system : CBSystem
        A connected collective with a circling equilibrium.
    requests : mapping or sequence
        ``{label: lag}`` or ``(label, lag)`` / ``(label, lag, behind)`` tuples; lags in
        radians behind `behind` (default the reference agent, an existing agent).
    min_margin : float or None
        Every new agent's margin must be at least this (1/tau); None: no requirement.
    min_separation : float
        Smallest allowed gap (rad) between consecutive stations involving a new agent;
        the cyclic order (sorted by target lag) is kept fixed.
    parents : mapping, optional
        Fixed parents ``{new label: parent label}`` (existing or new agents); the others
        are searched. With every parent fixed and ``min_separation == 0`` the NLP
        separates into one bearing per agent (`cbopt.placement.fixed`: 10,000 agents in
        about 0.1 s, 100,000 in about 1 s); if a chain of new agents then misses a
        station, the joint NLP is solved instead.
    allow_chains : bool
        New agents may pursue earlier new agents (earlier in the cyclic order).
    max_passes : int
        Improvement passes after the greedy nearest-ahead assignment.

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12])
    >>> r = place_agents(s, {4: math.radians(200), 5: math.radians(300)}, min_margin=0.1)
    >>> r.success, [r.agents[lab].pursues for lab in (4, 5)]
    (True, [3, 2])
    >>> r = place_agents(s, {4: math.radians(200), 5: math.radians(300)}, parents={4: 3, 5: 4})
    >>> r.success, round(math.degrees(r.agents[5].alpha), 6), r.stats["method"]
    (True, 50.0, 'fixed parents: separable NLP')
    """
    start = time.perf_counter()
    circ = circle_of(system)
    labels, tgt = parse_requests(circ, system, requests)
    graph = new_graph(system, labels)
    fixed = fixed_parents(graph, system.n, parents)
    m, sep = margin_level(min_margin), float(min_separation)
    if not (math.isfinite(sep) and sep >= 0):
        raise ParameterError(f"min_separation must be finite and >= 0 (rad), got {sep}")
    if len(fixed) == len(labels) and sep == 0:
        res = _place_fixed(circ, graph, tgt, fixed, m, start)
        if res.success or not any(p >= system.n for p in fixed.values()):
            return res
        # a chain missed: the joint NLP can let a pursuer make up for its parent
    args = (tgt, np.ones(len(tgt)), 0.0, m, sep, fixed, allow_chains, max_passes)
    lay, best, tried, sols, elapsed = _place_many(circ, graph, tgt, *args)
    return _finish(circ, lay, best, tried, sols, elapsed, tgt, m, sep, False, {})


def cover(
    system: CBSystem,
    k: int,
    *,
    min_margin: float | None = 0.0,
    min_separation: float = 0.0,
    labels: Sequence[Label] | None = None,
    allow_chains: bool = True,
    max_passes: int = 3,
) -> MultiPlacement:
    """Add k agents spreading the collective evenly: maximise the smallest phase gap.

    The count per arc between existing stations is the greedy max-min allocation (each
    next agent to the arc whose gap ``arc/(n + 1)`` is largest; optimal without margins,
    reported as ``stats["gap_bound"]``); one NLP then maximises the smallest gap touching a
    new agent with every margin >= `min_margin` and gap >= `min_separation`.

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12])
    >>> r = cover(s, 6, min_margin=0.1)
    >>> r.success, round(math.degrees(r.smallest_gap), 6)
    (True, 37.5)
    """
    circ = circle_of(system)
    k = int(k)
    if k < 1:
        raise ParameterError(f"coverage needs k >= 1 new agents, got {k}")
    g = system.graph
    if labels is None:
        ints = [lab for lab in g.labels if isinstance(lab, int)]
        first = max(ints, default=0) + 1
        labels = list(range(first, first + k))
    if len(labels) != k:
        raise ParameterError(f"{k} labels needed, got {len(labels)}")
    ring = np.sort(np.asarray(list(circ.lag_ref.values())))
    arcs = np.diff(np.concatenate([ring, [ring[0] + TWO_PI]]))
    count = np.zeros(len(arcs), dtype=int)
    for _ in range(k):
        count[np.argmax(arcs / (count + 1))] += 1
    guess = np.concatenate(
        [ring[i] + arcs[i] * np.arange(1, c + 1) / (c + 1) for i, c in enumerate(count)]
    )
    graph = new_graph(system, labels)
    m, sep = margin_level(min_margin), float(min_separation)
    args = (guess, np.zeros(k), 1.0, m, sep, {}, allow_chains, max_passes)
    lay, best, tried, sols, elapsed = _place_many(circ, graph, guess, *args)
    extra = {"gap_bound": float(np.min(arcs / (count + 1))), "allocation": count.tolist()}
    return _finish(circ, lay, best, tried, sols, elapsed, guess, m, sep, True, extra)
