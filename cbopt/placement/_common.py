"""Closed forms, result types and shared pieces of station placement."""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import cache, lru_cache
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .._threads import per_thread_cache
from ..angles import format_angle, wrap
from ..equilibria import circling
from ..errors import ParameterError
from ..graph import Label, PursuitGraph
from ..system import CBSystem

TWO_PI = 2.0 * math.pi
EDGE = 1e-6  # alpha stays this far (rad) from sin(alpha_b - tau) = 0
DEGENERATE = 10 * EDGE
"""``|sin(alpha_b - tau)|`` below this (rad) is a degenerate station: rho_tilde ~ 0, the
agent on its parent. A compromise that ends there is the solver stopping at its bound
(the lag error falls only towards alpha_b -> 0), so it is never suggested."""
EXACT = 1e-7  # a station error below this (rad) counts as exact
FEAS = 1e-8  # constraint tolerance when judging a solution
SOLVED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

fa = format_angle


# ------------------------------- closed forms (docs: theory, stations, branch block)
def _sqrt_pos_ca(u):
    return ca.if_else(u > 0, ca.sqrt(ca.fmax(u, 1e-300)), 0)


CA_OPS = SimpleNamespace(sin=ca.sin, cos=ca.cos, sqrt_pos=_sqrt_pos_ca)
NP_OPS = SimpleNamespace(sin=np.sin, cos=np.cos, sqrt_pos=lambda u: np.sqrt(np.maximum(u, 0.0)))


def _block(xp, alpha, alpha_ref, tau):
    """``q = rho_tilde``, ``c`` with ``trace = -c/q``, and det of the branch block."""
    q = xp.sin(alpha - tau) / xp.sin(alpha_ref - tau)
    c = 2.0 * xp.cos(alpha - 2.0 * tau) - xp.cos(alpha)
    return q, c, 2.0 * xp.sin(alpha_ref - tau) ** 2


def branch_margin(xp, alpha, alpha_ref, tau):
    q, c, det = _block(xp, alpha, alpha_ref, tau)
    half = 0.5 * c / q  # -trace/2
    return half - xp.sqrt_pos(half**2 - det)


def rh_rows(xp, alpha, alpha_ref, tau, m):
    """Routh-Hurwitz rows of ``A + m I`` times q: first ``<= 0``, second ``>= 0``."""
    q, c, det = _block(xp, alpha, alpha_ref, tau)
    return -c + 2.0 * m * q, q * det - m * c + m**2 * q


@cache
def _branch_function() -> ca.Function:
    """Station, margin and their alpha-derivatives (AD) of one branch agent."""
    a, ar, tau = ca.SX.sym("alpha_b"), ca.SX.sym("alpha_ref"), ca.SX.sym("tau")
    out = {
        "theta": ca.pi - a + 2 * tau,
        "rho_tilde": ca.sin(a - tau) / ca.sin(ar - tau),
        "lag": 2 * ca.sign(ca.sin(ar - tau)) * a,  # circling (tau = 0), not wrapped
        "margin": branch_margin(CA_OPS, a, ar, tau),
    }
    exprs = [*out.values(), *(ca.jacobian(e, a) for e in out.values())]
    names = [*out, *(f"d_{k}" for k in out)]
    return ca.Function(
        "branch_station", [a, ar, tau], exprs, ["alpha_b", "alpha_ref", "tau"], names
    )


def branch_values(alpha_b, alpha_ref: float, tau: float = 0.0) -> dict[str, np.ndarray]:
    """Closed-form station, margin and d/d alpha_b of branch agents (vectorised).

    Parameters
    ----------
    alpha_b : float or array_like
        The branch agents' bearings (radians).
    alpha_ref : float
        The reference agent's bearing (radians).
    tau : float
        Pure-shape parameter tau_k (0: circling).

    Returns
    -------
    dict
        ``theta``, ``rho_tilde``, ``lag`` (``2 sense alpha_b``, unwrapped), ``margin``
        and ``d_theta``, ``d_rho_tilde``, ``d_lag``, ``d_margin`` (per radian of alpha_b).

    Examples
    --------
    >>> v = branch_values(math.radians(25), math.pi / 3)
    >>> round(float(v["margin"][0]), 3), float(v["d_lag"][0])
    (0.929, 2.0)
    """
    a = np.atleast_1d(np.asarray(alpha_b, dtype=float)).reshape(1, -1)
    res = _branch_map(a.shape[1])(alpha_b=a, alpha_ref=alpha_ref, tau=tau)
    return {k: np.asarray(v).reshape(-1) for k, v in res.items()}


@lru_cache(maxsize=8)
def _branch_map(n: int) -> ca.Function:
    """`_branch_function` mapped over n agents (one C loop instead of n calls)."""
    return _branch_function() if n == 1 else _branch_function().map(n)


# ------------------------------------------------------------------- shared pieces
@dataclass(frozen=True)
class Circle:
    system: CBSystem
    ref: Label
    alpha_ref: float
    sense: float
    lag_ref: dict


def circle_of(system: CBSystem) -> Circle:
    g = system.graph
    if not g.is_connected:
        raise ParameterError(f"station placement needs one connected collective, got {g}")
    eq = circling(system)
    if not eq.exists:
        raise ParameterError(f"the collective has no circling equilibrium: {eq.reason}")
    ref = g.components[0].reference
    lags = {lab: st.lag_ref for lab, st in eq.stations.items()}
    sense = 1.0 if eq.details["sense"] == "ccw" else -1.0
    return Circle(system, g.label(ref), float(system.alpha[ref]), sense, lags)


def new_label(graph: PursuitGraph, label: Label) -> Label:
    return graph.add_agent(label, graph.labels[0]).labels[-1]


def half_range(sense: float, bounds=None) -> tuple[float, float]:
    lo, hi = (EDGE, math.pi - EDGE) if sense > 0 else (-math.pi + EDGE, -EDGE)
    if bounds is not None:
        lo, hi = max(lo, float(bounds[0])), min(hi, float(bounds[1]))
        if not lo <= hi:
            side = "(0, 180 deg)" if sense > 0 else "(-180 deg, 0)"
            raise ParameterError(
                f"alpha_bounds {tuple(bounds)} leave no bearing inside the rotation sense's "
                f"half range {side}"
            )
    return lo, hi


def margin_level(min_margin: float | None) -> float | None:
    if min_margin is None or min_margin == -math.inf:
        return None
    if not math.isfinite(float(min_margin)):
        raise ParameterError(f"min_margin must be finite or None, got {min_margin}")
    return float(min_margin)


def ipopt_options(tol: float) -> dict:
    return {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.max_iter": 500,
    }


@per_thread_cache(maxsize=16)
def single_solver(kind: str) -> ca.Function:
    """The calling thread's 1-D NLP in alpha_b (`cbopt._threads`: one copy per thread).

    p = [target_1, target_2, alpha_ref, tau, min_margin, weight].
    """
    a, p = ca.SX.sym("alpha_b"), ca.SX.sym("p", 6)
    t1, t2, ar, tau, m, w = ca.vertsplit(p)
    if kind == "circling":
        f = 1 - ca.cos(2 * ca.sign(ca.sin(ar)) * a - t1)
    else:
        rho = ca.sin(a - tau) / ca.sin(ar - tau)
        f = (rho - t1) ** 2 + 2 * w * (1 - ca.cos(ca.pi - a + 2 * tau - t2))
    g = ca.vertcat(*rh_rows(CA_OPS, a, ar, tau, m))
    return ca.nlpsol(
        f"place_{kind}", "ipopt", {"x": a, "p": p, "f": f, "g": g}, ipopt_options(1e-12)
    )


def solve_1d(kind, starts, p, lo, hi, m):
    """Best of several starts: (alpha, objective, status, iterations, seconds)."""
    solver = single_solver(kind)
    big = math.inf
    lbg, ubg = ([-big, 0.0], [0.0, big]) if m is not None else ([-big, -big], [big, big])
    best, iters, secs = None, 0, 0.0
    for x0 in starts:
        tic = time.perf_counter()
        res = solver(x0=x0, p=p, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
        secs += time.perf_counter() - tic
        st = solver.stats()
        iters += int(st["iter_count"])
        alpha = float(np.clip(float(res["x"]), lo, hi))
        ok = st["return_status"] in SOLVED
        # a degenerate compromise only wins if nothing else is found (exact ones always do)
        f = float(res["f"])
        key = (not ok, degenerate_station(alpha, p[3]) and f >= 1e-14, f)
        if best is None or key < best[0]:
            best = (key, alpha, st["return_status"])
        if ok and best[0][2] < 1e-14:
            break
    return best[1], best[0][2], best[2], iters, secs


def degenerate_station(alpha_b: float, tau: float = 0.0) -> bool:
    """Whether bearing `alpha_b` puts the agent on its parent (`DEGENERATE`).

    Examples
    --------
    >>> degenerate_station(2e-6), degenerate_station(0.1)
    (True, False)
    """
    return abs(math.sin(float(alpha_b) - float(tau))) < DEGENERATE


def is_feasible(alpha, alpha_ref, tau, m, lo, hi) -> bool:
    if not lo - 1e-12 <= alpha <= hi + 1e-12:
        return False
    if m is None:
        return True
    h1, h2 = rh_rows(NP_OPS, alpha, alpha_ref, tau, m)
    return bool(h1 <= FEAS and h2 >= -FEAS)


def fmt_margin(value: float) -> str:
    """A margin with 3 decimals and no '-0.000'."""
    return f"{round(float(value), 3) + 0.0:.3f}"


def fmt_small(angle: float) -> str:
    return f"{angle:.2g} rad" if abs(angle) < 1e-3 else fa(angle)


def lag_error(a, b):
    return np.abs(wrap(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))
