"""Many agents with fixed parents: one separable NLP over every bearing, and its check.

With every new agent's parent given and no separation requirement, agent j's station is
its parent's station plus its own lag ``2 sense alpha_j``, so the NLP separates::

    minimise    sum_j 1 - cos(2 sense alpha_j - r_j)
    subject to  the Routh-Hurwitz rows of every agent (margin >= min_margin),
                alpha_j in the rotation sense's half range,

with ``r_j`` the requested lag behind the parent (behind the parent's own *target* when
the parent is a new agent; a chain whose links all hold puts every agent on station).
The NLP is built once per agent count from vectorised MX expressions (no per-agent
symbols) and cached per thread; the relative lags, alpha_ref and min_margin are NLP
parameters, so a second call of the same size costs only the solve. IPOPT starts at the
closed-form bearing (clipped to the margin window, `_lag_window`) with a small initial
barrier parameter.

The solution is then checked in closed form with numpy: existence (sin alpha_j has the
collective's sign), every agent's lag behind the reference propagated along the chains
(pointer doubling), its error against the request and its margin (the general branch
block's closed form). Any agent failing any of these makes the result unsuccessful with
a message that names it; nothing is returned as NaN.
"""

from __future__ import annotations

import math
import time
from types import SimpleNamespace

import casadi as ca
import numpy as np

from .._threads import per_thread_cache
from ._common import (
    CA_OPS,
    EDGE,
    EXACT,
    NP_OPS,
    SOLVED,
    TWO_PI,
    Circle,
    branch_margin,
    ipopt_options,
    lag_error,
    rh_rows,
)

__all__ = [
    "MARGIN_TOL",
    "chain_stations",
    "check",
    "closed_form_start",
    "lag_window",
    "relative_lags",
    "separable_solver",
    "solve_fixed",
]

MARGIN_TOL = 1e-7  # a margin this far below min_margin still counts as met (1/tau)


def separable_solver(k: int) -> tuple[ca.Function, float, bool]:
    """The calling thread's cached separable NLP for k agents: (solver, build s, cached)."""
    hits = separable_solver_for.cache_info().hits
    solver, build = separable_solver_for(int(k))
    return solver, build, separable_solver_for.cache_info().hits > hits


@per_thread_cache(maxsize=8)
def separable_solver_for(k: int) -> tuple[ca.Function, float]:
    """x = alpha (k), p = [r (k, lag behind the parent, rad); alpha_ref; min_margin]."""
    start = time.perf_counter()
    a, p = ca.MX.sym("alpha", k), ca.MX.sym("p", k + 2)
    r, ar, m = p[:k], p[k], p[k + 1]
    f = ca.sum1(1 - ca.cos(2 * ca.sign(ca.sin(ar)) * a - r))
    h1, h2 = rh_rows(CA_OPS, a, ar, 0.0, m)
    nlp = {"x": a, "p": p, "f": f, "g": ca.vertcat(h1, h2)}
    warm = {"ipopt.mu_init": 1e-8, "ipopt.constr_mult_init_max": 0.0}  # starts near the optimum
    solver = ca.nlpsol("place_fixed", "ipopt", nlp, ipopt_options(1e-10) | warm)
    return solver, time.perf_counter() - start


def lag_window(m: float | None, alpha_ref: float) -> tuple[float, float] | None:
    """Lags behind the parent (rad) whose bearing exists and has ``margin >= m``.

    The closed form of the Routh-Hurwitz rows on circling: with ``a = sense alpha_b``
    in (0, pi), ``h1 <= 0`` iff ``cot a >= 2m/|s|`` and, for m > 0, ``h2 >= 0`` iff
    ``cot a <= (2 s^2 + m^2)/(m |s|)`` (for m < 0 a second lower bound), ``s = sin
    alpha_ref``. Intersected with the existence range ``(2 EDGE, 2 pi - 2 EDGE)``;
    None if empty.

    Examples
    --------
    >>> lo, hi = lag_window(0.1, math.pi / 3)
    >>> round(lo, 4), round(hi, 4)
    (0.1146, 2.6877)
    """
    lo, hi = 2 * EDGE, TWO_PI - 2 * EDGE
    if m is None:
        return lo, hi
    s = abs(math.sin(alpha_ref))
    top = (2 * s * s + m * m) / (m * s) if m > 0 else math.inf
    low = 2 * m / s if m >= 0 else max(2 * m / s, (2 * s * s + m * m) / (m * s))
    if low > top:
        return None
    lo, hi = max(lo, 2 * math.atan2(1.0, top)), min(hi, 2 * math.atan2(1.0, low))
    return (lo, hi) if lo <= hi else None


def closed_form_start(rel: np.ndarray, window: tuple[float, float] | None) -> np.ndarray:
    """``sense alpha`` (rad, in (0, pi)) of the best lag in the window for each request.

    Inside the window the lag is the request itself; outside, the window end nearer on
    the circle (smaller ``1 - cos`` error), which is the constrained optimum.
    """
    lo, hi = window if window is not None else (2 * EDGE, TWO_PI - 2 * EDGE)
    out = (rel < lo) | (rel > hi)
    nearer_lo = 1 - np.cos(rel - lo) <= 1 - np.cos(rel - hi)
    lag = np.where(out, np.where(nearer_lo, lo, hi), rel)
    return 0.5 * lag


def relative_lags(lag_ref_e: np.ndarray, tgt: np.ndarray, parent: np.ndarray) -> np.ndarray:
    """Requested lag of each new agent behind its parent (rad, in [0, 2 pi)).

    `lag_ref_e` are the existing agents' lags behind the reference, `tgt` the new
    agents' requested ones and `parent` their parents' agent indices.
    """
    station = np.concatenate([lag_ref_e, tgt])  # a new parent is taken at its target
    return np.mod(tgt - station[parent], TWO_PI)


def solve_fixed(circ: Circle, rel: np.ndarray, m: float | None) -> SimpleNamespace:
    """Solve the separable NLP for the relative lags `rel`; bearings in radians."""
    k = len(rel)
    solver, build, cached = separable_solver(k)
    window = lag_window(m, circ.alpha_ref)
    a0 = closed_form_start(rel, window)
    s = circ.sense
    lo, hi = (EDGE, math.pi - EDGE) if s > 0 else (-math.pi + EDGE, -EDGE)
    inf = np.full(k, np.inf)
    if m is None:
        lbg, ubg = np.concatenate([-inf, -inf]), np.concatenate([inf, inf])
    else:
        lbg, ubg = np.concatenate([-inf, np.zeros(k)]), np.concatenate([np.zeros(k), inf])
    tic = time.perf_counter()
    res = solver(
        x0=s * a0,
        p=np.concatenate([rel, [circ.alpha_ref, 0.0 if m is None else m]]),
        lbx=lo,
        ubx=hi,
        lbg=lbg,
        ubg=ubg,
    )
    secs = time.perf_counter() - tic
    st = solver.stats()
    alpha = np.asarray(res["x"]).reshape(-1)
    return SimpleNamespace(
        alpha=alpha,
        status=st["return_status"],
        converged=st["return_status"] in SOLVED,
        iterations=int(st["iter_count"]),
        time=secs,
        build=build,
        cached=cached,
    )


def chain_stations(lag_ref_e: np.ndarray, parent: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """Lag behind the reference (rad, [0, 2 pi)) of every new agent, along the chains.

    ``station_j = station_parent + lag_j``; summed by pointer doubling (O(k log depth)).

    Examples
    --------
    >>> chain_stations(np.array([0.0, 1.0]), np.array([1, 2]), np.array([0.5, 0.25]))
    array([1.5 , 1.75])
    """
    n_e = len(lag_ref_e)
    off, ptr = np.asarray(lag, dtype=float).copy(), np.asarray(parent).copy()
    for _ in range(64):
        new = ptr >= n_e
        if not new.any():
            return np.mod(lag_ref_e[ptr] + off, TWO_PI)
        j = np.where(new, ptr - n_e, 0)
        off, ptr = np.where(new, off + off[j], off), np.where(new, ptr[j], ptr)
    raise RuntimeError("chain_stations: the parents form a cycle")  # rejected on input


def check(circ: Circle, lag_ref_e, parent, alpha, tgt, m: float | None) -> SimpleNamespace:
    """Closed-form check of every placed agent (numpy, vectorised).

    Returns the lag behind the parent and behind the reference (rad), the wrapped error
    against `tgt` (rad), the margin (1/tau, general branch block) and boolean
    masks ``exists``, ``on_station``, ``stable`` and ``ok`` (all three).
    """
    s = circ.sense
    finite = np.isfinite(alpha)
    a = np.where(finite, s * alpha, 0.5 * math.pi)
    exists = finite & (a > 0.5 * EDGE) & (a < math.pi - 0.5 * EDGE)
    lag = np.mod(2 * a, TWO_PI)
    lag_ref = chain_stations(lag_ref_e, parent, lag)
    err = np.where(exists, lag_error(lag_ref, tgt), math.pi)
    with np.errstate(all="ignore"):
        margin = np.where(exists, branch_margin(NP_OPS, a * s, circ.alpha_ref, 0.0), -np.inf)
    stable = np.ones(len(a), dtype=bool) if m is None else margin >= m - MARGIN_TOL
    on = err <= EXACT
    return SimpleNamespace(
        lag=lag,
        lag_ref=lag_ref,
        err=err,
        margin=margin,
        exists=exists,
        on_station=on,
        stable=stable,
        ok=exists & on & stable,
    )
