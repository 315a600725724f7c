"""Placing one agent: on a circle (per candidate parent), on a spiral, on a line."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from ..angles import wrap
from ..equilibria import pure_shape, rectilinear
from ..errors import ParameterError
from ..graph import Label
from ..system import CBSystem
from ._common import (
    EDGE,
    EXACT,
    SOLVED,
    TWO_PI,
    branch_values,
    circle_of,
    degenerate_station,
    fa,
    fmt_margin,
    half_range,
    is_feasible,
    lag_error,
    margin_level,
    new_label,
    solve_1d,
)
from .results import Candidate, Placement

__all__ = [
    "place_agent",
    "place_pure_shape",
    "place_rectilinear",
]


# ------------------------------------------------------------------ one agent
def place_agent(
    system: CBSystem,
    label: Label,
    target_lag: float,
    *,
    behind: Label | None = None,
    parents: Sequence[Label] | None = None,
    min_margin: float | None = 0.0,
    alpha_bounds: tuple[float, float] | None = None,
) -> Placement:
    """Place one new agent at a lag on the circling equilibrium (``lag = 2 |alpha_b|``).

    Parameters
    ----------
    system : CBSystem
        A connected collective with a circling equilibrium.
    label : Label
        The new agent's label (not yet in the graph).
    target_lag : float
        Requested lag behind `behind` (radians, along the direction of motion).
    behind : Label, optional
        The agent the lag is measured behind (default: the reference agent).
    parents : sequence of Label, optional
        Candidate parents (default: every agent, cycle or branch, any tier).
    min_margin : float or None
        Required margin (rescaled time, 1/tau); None: no stability requirement.
    alpha_bounds : (float, float), optional
        Extra bounds on alpha_b (radians), intersected with the rotation sense's half range.

    Returns
    -------
    Placement
        Chosen parent and alpha, every candidate tried; ``success`` False with a message
        naming the binding constraint and what would work when no parent holds the station.

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12])
    >>> p = place_agent(s, 4, math.radians(200))
    >>> p.success, p.pursues, round(math.degrees(p.alpha), 6), round(p.margin, 3)
    (True, 3, 25.0, 0.929)
    """
    start = time.perf_counter()
    circ = circle_of(system)
    g = system.graph
    label = new_label(g, label)
    behind = circ.ref if behind is None else g.label(g.index(behind))
    target = float(np.mod(float(target_lag) + circ.lag_ref[behind], TWO_PI))
    names = g.labels if parents is None else [g.label(g.index(p)) for p in parents]
    names = tuple(dict.fromkeys(names))
    if not names:
        raise ParameterError("parents is empty: give at least one candidate parent")
    lo, hi = half_range(circ.sense, alpha_bounds)
    m = margin_level(min_margin)
    tried, iters, secs = [], 0, 0.0
    statuses = {}
    for par in names:
        r = float(np.mod(target - circ.lag_ref[par], TWO_PI))
        exact = circ.sense * r / 2 if 2 * EDGE < r < TWO_PI - 2 * EDGE else None
        x_in = float(np.clip(exact if exact is not None else lo, lo, hi))
        starts = [x_in, lo + 0.01 * (hi - lo), hi - 0.01 * (hi - lo)]
        p = [r, 0.0, circ.alpha_ref, 0.0, m or 0.0, 0.0]
        alpha, _, status, it, sec = solve_1d("circling", starts, p, lo, hi, m)
        iters, secs = iters + it, secs + sec
        v = branch_values([alpha] + ([exact] if exact is not None else []), circ.alpha_ref)
        lag_ref = float(np.mod(circ.lag_ref[par] + v["lag"][0], TWO_PI))
        err = float(lag_error(lag_ref, target))
        ok = status in SOLVED and is_feasible(alpha, circ.alpha_ref, 0.0, m, lo, hi)
        ex_m = float(v["margin"][1]) if exact is not None else None
        tried.append(Candidate(par, alpha, err, float(v["margin"][0]), ok, status, exact, ex_m))
        statuses[par] = status
    exact_ok = [c for c in tried if c.feasible and c.lag_error <= EXACT]
    if exact_ok:
        best = max(exact_ok, key=lambda c: c.margin)
        message = (
            f"agent {label} pursues {best.parent} with alpha {fa(best.alpha)}: lag "
            f"{fa(np.mod(target_lag, TWO_PI))} behind {behind}, margin {fmt_margin(best.margin)}"
        )
    else:
        real = [c for c in tried if not degenerate_station(c.alpha)] or tried
        feas = [c for c in real if c.feasible]
        best = (
            min(feas, key=lambda c: (c.lag_error, -c.margin))
            if feas
            else max(real, key=lambda c: c.margin)
        )
        message = _explain(circ, float(target_lag), target, behind, tried, m, (lo, hi), best)
    new = system.with_agent(label, best.parent, best.alpha)
    v = branch_values(best.alpha, circ.alpha_ref)
    lag = float(np.mod(v["lag"][0], TWO_PI))
    return Placement(
        success=bool(exact_ok),
        message=message,
        label=label,
        pursues=best.parent,
        alpha=best.alpha,
        margin=best.margin,
        kind="circling",
        station={"lag": lag, "lag_ref": float(np.mod(circ.lag_ref[best.parent] + lag, TWO_PI))},
        target={"lag": float(np.mod(target_lag, TWO_PI)), "behind": behind, "lag_ref": target},
        error=best.lag_error,
        sensitivities={"lag": float(v["d_lag"][0]), "margin": float(v["d_margin"][0])},
        candidates=tuple(tried),
        system=new,
        stats={
            "status": statuses[best.parent],
            "iterations": iters,
            "time": time.perf_counter() - start,
            "solver_time": secs,
            "solves": len(tried),
        },
    )


def _explain(circ, target_lag, target, behind, tried, m, bounds, best) -> str:
    """Which constraint binds for the parents tried, and what would work."""
    lo, hi = bounds
    binds = set()
    for c in tried:
        if c.exact_alpha is None:
            binds.add("existence (the station is the parent's own: alpha_b = 0)")
        elif not lo <= c.exact_alpha <= hi:
            binds.add("alpha_bounds")
        elif m is not None and c.exact_margin < m:
            binds.add(f"margin >= {m:g}")
    need = [
        f"alpha {fa(c.exact_alpha)} via {c.parent} (margin {fmt_margin(c.exact_margin)})"
        for c in tried
        if c.exact_alpha is not None
    ]
    more = f", ... ({len(need) - 3} more)" if len(need) > 3 else ""
    text = f"{' and '.join(sorted(binds)) or 'the solver'} "
    text += f"{'binds' if len(binds) < 2 else 'bind'}: lag {fa(np.mod(target_lag, TWO_PI))} "
    text += f"behind {behind} needs {', '.join(need[:3]) or 'an agent off the circle'}{more}"
    # what would work: any existing agent whose exact alpha meets every constraint
    alts = []
    for par, lag in circ.lag_ref.items():
        r = float(np.mod(target - lag, TWO_PI))
        a = circ.sense * r / 2
        if 2 * EDGE < r < TWO_PI - 2 * EDGE and lo <= a <= hi and not degenerate_station(a):
            alts.append((float(branch_values(a, circ.alpha_ref)["margin"][0]), par, a))
    good = [x for x in alts if m is None or x[0] >= m]
    peak = math.sqrt(2.0) * abs(math.sin(circ.alpha_ref))
    if good:
        mu, par, a = max(good)
        text += f"; via {par}, alpha {fa(a)} gives margin {fmt_margin(mu)}"
    elif alts:
        mu, par, a = max(alts)
        text += (
            f"; best achievable at this station: via {par}, alpha {fa(a)} gives margin "
            f"{fmt_margin(mu)}"
        )
    if m is not None and m > peak:
        text += (
            f"; no agent on this circle reaches margin {m:g}: the largest is "
            f"sqrt(2)|sin alpha_ref| = {peak:.4f} (at a lag of "
            f"{fa(2 * math.atan(1 / (2 * math.sqrt(2))))} behind its parent)"
        )
    elif not good:
        text += "; a chain of new agents may hold it (place_agents, allow_chains=True)"
    if degenerate_station(best.alpha):
        text += (
            f"; via {best.parent} the constraints are met closer to this lag only as "
            "alpha_b -> 0, with the agent on its parent (a degenerate station, not suggested)"
        )
    elif best.feasible and best.lag_error > EXACT:
        # towards alpha_b -> 0 the station tends to the parent's own (margin -> 0+)
        limit = float(lag_error(circ.lag_ref[best.parent], target))
        nearer = (m is None or m <= 0) and limit < best.lag_error - EXACT
        text += (
            f"; the closest {'non-degenerate ' if nearer else ''}station meeting the "
            f"constraints is {fa(best.lag_error)} off, via {best.parent} with alpha "
            f"{fa(best.alpha)} (margin {fmt_margin(best.margin)})"
        )
        if nearer:
            text += (
                f"; stations nearer this lag exist only towards alpha_b -> 0 (down to "
                f"{fa(limit)} off, the agent on its parent: degenerate)"
            )
    return text


# ------------------------------------------------------------ pure shape, rectilinear
def place_pure_shape(
    system: CBSystem,
    label: Label,
    rho_tilde: float,
    theta: float,
    parent: Label,
    k: int,
    *,
    min_margin: float | None = None,
    theta_weight: float = 1.0,
) -> Placement:
    """Least-squares station ``(rho_tilde, theta)`` on the pure-shape equilibrium tau_k.

    Minimises ``(rho_tilde(alpha) - rho_tilde)^2 + 2 w (1 - cos(theta(alpha) - theta))``
    over alpha_b (Prop 3.2, which holds for every agent: ``theta = pi - alpha_b +
    2 tau``, ``rho_tilde = sin(alpha_b - tau)/sin(alpha_ref - tau)``), subject to
    existence and, if given, ``margin >= min_margin``. One parameter generally cannot
    meet both values: the residual (square root of the optimum) is reported as
    ``error``.

    Parameters
    ----------
    system : CBSystem
    label, parent : Label
        New agent, and the agent it pursues (the station does not depend on it).
    rho_tilde, theta : float
        Requested branch arc length over the reference arc's, and theta (radians).
    k : int
        Index of tau_k = (sum of the cycle's alphas - k pi)/m.
    min_margin : float, optional
    theta_weight : float
        Weight w of the theta residual.

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [2 * math.pi / 3] * 3)
    >>> p = place_pure_shape(s, 4, 1.0, math.pi / 3 + 2 * math.pi / 3 - 0.2, 1, 1)
    >>> p.success, round(p.error, 3) > 0
    (True, True)
    """
    start = time.perf_counter()
    eq = pure_shape(system, k) if system.graph.is_connected else None
    if eq is None or not eq.exists:
        reason = eq.reason if eq is not None else "the collective is not connected"
        raise ParameterError(f"no pure-shape equilibrium k={k}: {reason}")
    g = system.graph
    label = new_label(g, label)
    parent = g.label(g.index(parent))
    tau = float(eq.tau)
    ar = float(system.alpha[g.components[0].reference])
    sense = 1.0 if math.sin(ar - tau) > 0 else -1.0
    lo, hi = (
        tau + (EDGE if sense > 0 else -math.pi + EDGE),
        tau + (math.pi - EDGE if sense > 0 else -EDGE),
    )
    m = margin_level(min_margin)
    starts = list(np.linspace(lo, hi, 9)[1:-1])
    p = [float(rho_tilde), float(theta), ar, tau, m or 0.0, float(theta_weight)]
    alpha, f, status, iters, _ = solve_1d("pure_shape", starts, p, lo, hi, m)
    v = {key: float(val[0]) for key, val in branch_values(alpha, ar, tau).items()}
    ok = status in SOLVED and is_feasible(alpha, ar, tau, m, lo, hi)
    resid = math.sqrt(max(f, 0.0))
    got = {"rho_tilde": v["rho_tilde"], "theta": float(wrap(v["theta"]))}
    if resid < EXACT:
        message = f"agent {label} holds rho_tilde {v['rho_tilde']:.6g}, theta {fa(got['theta'])}"
    else:
        message = (
            f"one parameter cannot meet both: closest station rho_tilde "
            f"{v['rho_tilde']:.6g}, theta {fa(got['theta'])} (residual {resid:.4g})"
        )
    if not ok:
        message = f"no feasible bearing ({status}): " + message
    cand = Candidate(parent, alpha, resid, v["margin"], ok, status)
    return Placement(
        success=ok,
        message=message
        + f"; alpha {fa(alpha)}, margin {fmt_margin(v['margin'])} on tau_{k} = {tau:.6g}",
        label=label,
        pursues=parent,
        alpha=alpha,
        margin=v["margin"],
        kind="pure_shape",
        station=got,
        target={"rho_tilde": float(rho_tilde), "theta": float(theta), "k": k, "tau": tau},
        error=resid,
        sensitivities={
            "rho_tilde": v["d_rho_tilde"],
            "theta": v["d_theta"],
            "margin": v["d_margin"],
        },
        candidates=(cand,),
        system=system.with_agent(label, parent, alpha),
        stats={"status": status, "iterations": iters, "time": time.perf_counter() - start},
    )


def place_rectilinear(system: CBSystem, label: Label, theta: float, parent: Label) -> Placement:
    """Bearing-only station on the rectilinear equilibrium: ``alpha_b = theta - pi``.

    The branch distance is neutral (every distance is an equilibrium, corrected Prop 3.1(1)),
    so only theta is placed. The margin is reported at ``rho_tilde = 1``: the own
    eigenvalues are ``-cos(alpha_b)/rho_tilde`` and 0.

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 3, 4 * math.pi / 3, math.pi / 3])
    >>> round(place_rectilinear(s, 4, 1.2 * math.pi, 1).margin, 4)
    0.809
    """
    eq = rectilinear(system)
    if not eq.exists:
        raise ParameterError(f"no rectilinear equilibrium: {eq.reason}")
    g = system.graph
    label, parent = new_label(g, label), g.label(g.index(parent))
    alpha = float(wrap(float(theta) - math.pi))
    margin = math.cos(alpha)
    message = (
        f"agent {label} pursues {parent} with alpha {fa(alpha)} (theta {fa(wrap(theta))}); "
        "the distance is neutral: every rho_tilde is an equilibrium, so it is not placed; "
        f"margin {fmt_margin(margin)}/rho_tilde"
    )
    return Placement(
        success=True,
        message=message,
        label=label,
        pursues=parent,
        alpha=alpha,
        margin=margin,
        kind="rectilinear",
        station={"theta": float(wrap(theta))},
        target={"theta": float(theta)},
        error=0.0,
        sensitivities={"theta": 1.0, "margin": -math.sin(alpha)},
        candidates=(Candidate(parent, alpha, 0.0, margin, True, "closed_form"),),
        system=system.with_agent(label, parent, alpha),
        stats={"status": "closed_form", "iterations": 0, "time": 0.0},
    )
