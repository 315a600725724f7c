"""Placing many agents at once (one NLP per parent assignment) and coverage."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from types import SimpleNamespace

import numpy as np

from ..equilibria import circling
from ..errors import ParameterError
from ..graph import Label, PursuitGraph
from ..system import CBSystem
from ._common import (
    EDGE,
    EXACT,
    SOLVED,
    TWO_PI,
    branch_values,
    circle_of,
    fa,
    fmt_margin,
    fmt_small,
    half_range,
    lag_error,
    margin_level,
)
from ._joint import layout, place_many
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
        lay = layout(circ, graph, tgt)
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
    lay, best, tried, sols, elapsed = place_many(circ, graph, tgt, *args)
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
    lay, best, tried, sols, elapsed = place_many(circ, graph, guess, *args)
    extra = {"gap_bound": float(np.min(arcs / (count + 1))), "allocation": count.tolist()}
    return _finish(circ, lay, best, tried, sols, elapsed, guess, m, sep, True, extra)
