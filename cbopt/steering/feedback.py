"""Holding a station by state feedback (LQR through cbopt.linear), nonlinear closed loop."""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence

import casadi as ca
import numpy as np

from .._law import CASADI
from .._shape_numeric import controls_numeric, shape_numeric
from ..angles import wrap_smooth
from ..errors import ParameterError
from ..graph import Label
from ..linear import linearize, lqr_gain
from ..models import GraphStructure, model_for_structure
from ..simulate import IntegratorMethod, call_integrator, simulate
from ..system import CBSystem
from .results import FeedbackResult as FeedbackResult
from .stations import (
    BranchStation,
    branch_station,
    station_error,
    station_state,
)

__all__ = [
    "DESIGNS",
    "HOLD_METHOD",
    "FeedbackResult",
    "heading_model",
    "hold_station",
]

# ------------------------------------------------------------------ feedback
DESIGNS = ("shape", "heading")


@functools.lru_cache(maxsize=32)
def _closed_loop(
    structure: GraphStructure, b: int, method: IntegratorMethod, grid: tuple[float, ...]
) -> tuple[ca.Function, ca.Function]:
    """Closed-loop integrator and feedback law of agent b (built once per structure).

    Parameters ``q = [alpha; mu; alpha*; gain (3); theta*; rho_tilde*; lo; hi; T]``.
    The law ``alpha_b = clip(alpha* + gain . e, lo, hi)`` with ``e = (wrap(theta_b -
    theta*), rho_b/rho_ref - rho_tilde*, wrap(kappa_b - alpha*))`` replaces ``alpha_b``
    in the full model (``gain[2] = 0`` for the shape-only design).
    """
    model = model_for_structure(structure)
    n, ref = structure.n, structure.references[0]
    sym = ca.SX if model.dynamics.is_a("SXFunction") else ca.MX
    x, q = sym.sym("x", 3 * n), sym.sym("q", 2 * n + 9)
    kappa, theta, rho = model.shape(x)
    d_th, d_k = theta[b] - q[2 * n + 4], kappa[b] - q[2 * n]
    err = ca.vertcat(
        wrap_smooth(d_th, CASADI), rho[b] / rho[ref] - q[2 * n + 5], wrap_smooth(d_k, CASADI)
    )
    raw = q[2 * n] + ca.dot(q[2 * n + 1 : 2 * n + 4], err)
    alpha_b = ca.fmin(ca.fmax(raw, q[2 * n + 6]), q[2 * n + 7])
    alpha = ca.vertcat(q[:b], alpha_b, q[b + 1 : n])
    rhs = model.dynamics(x, ca.vertcat(alpha, q[n : 2 * n]))
    law = ca.Function("cb_station_feedback", [x, q], [alpha_b], ["x", "q"], ["alpha_b"])
    dae = {"x": x, "p": q, "ode": q[2 * n + 8] * rhs}
    opts = method.options(len(grid))
    return ca.integrator("cb_station_hold", method.name, dae, 0.0, list(grid), opts), law


def heading_model(a_b: np.ndarray, b_b: np.ndarray, mu: float, rho_ref: float = 1.0):
    """The branch block with the heading lag: states ``(theta, rho_tilde, kappa)``, tau.

    `cbopt.linear` treats a step of ``alpha_b`` as an instant jump of the heading
    onto the new CB manifold. In the full model the heading follows with gain mu:
    ``kappa_b' = -mu sin(kappa_b - alpha_b)`` (paper eqs. 2, 6), and the shape rows
    depend on ``kappa_b`` exactly as the linear model's do on ``alpha_b``. In
    rescaled time (``d tau = dt / rho_ref``)::

        A3 = [[A_b, B_b], [0, -mu rho_ref]],   B3 = [0, 0, mu rho_ref]^T.

    Returns
    -------
    (ndarray (3, 3), ndarray (3,))
    """
    k = float(mu) * float(rho_ref)
    a3 = np.zeros((3, 3))
    a3[:2, :2], a3[:2, 2], a3[2, 2] = a_b, b_b, -k
    return a3, np.array([0.0, 0.0, k])


HOLD_METHOD = IntegratorMethod(
    "cvodes", rtol=1e-9, atol=1e-11, max_num_steps=200_000, steps_per_interval=1, multistep="adams"
)
"""How `hold_station` integrates its closed and open loops (its `rtol` and `atol` replace these)."""


def hold_station(
    system: CBSystem,
    label: Label,
    lag: float | BranchStation,
    *,
    design: str = "shape",
    q: Sequence[Sequence[float]] | np.ndarray | None = None,
    r: float | np.ndarray = 1.0,
    alpha_limits: tuple[float, float] | None = None,
    t_final: float = 60.0,
    perturbation: Sequence[float] = (0.02, 0.02),
    tol: float = 1e-3,
    samples: int = 601,
    rtol: float = 1e-9,
    atol: float = 1e-11,
) -> FeedbackResult:
    """Hold a branch agent at a station, stable or not, by LQR feedback on alpha_b.

    The station's ``alpha*`` may have ``cos alpha* < 0`` (unstable at constant
    alpha). The agent's own block ``A_b`` and input column ``B_b`` (rescaled
    time) come from `cbopt.linear.linearize` at the circling equilibrium with
    ``alpha_b = alpha*``, ``K`` from `cbopt.linear.lqr_gain` (python-control's
    ``lqr``), applied as ``alpha_b = alpha* - K (x_b - x_b*)`` with ``x_b = (theta_b,
    rho_b / rho_ref)`` measured from the full state (paper eq. 3; plus ``kappa_b``
    for ``design="heading"``) and saturated to `alpha_limits`. The closed loop is
    the full nonlinear model with that expression in place of ``alpha_b`` (one
    CasADi Function, built once per graph structure and agent), integrated by
    CVODES; the open loop (constant ``alpha*``) runs from the same start in
    `cbopt.simulate`.

    The shape-only design ignores the heading lag (gain mu) between a commanded
    and the flown alpha; `FeedbackResult.heading_poles` shows what it does to the
    closed loop, and ``design="heading"`` designs for it.

    Parameters
    ----------
    system : CBSystem
        Connected, circling cycle; `label` a branch agent (its alpha is replaced).
    label : Label
    lag : float or BranchStation
        Lag behind the agent's target (rad, in (0, 2 pi)) or a station.
    design : {"shape", "heading"}
        The model the LQR gain is designed on (see `FeedbackResult.design`).
    q, r : array_like
        LQR weights on the state errors (default identity) and on ``alpha_b``.
    alpha_limits : (float, float), optional
        Saturation of ``alpha_b`` (rad); default ``alpha* -+ pi/4``.
    t_final : float
        Real time simulated (= tau: reference arc 1).
    perturbation : (float, float)
        Initial ``(d_theta, d_rho_tilde)`` of the agent off its station (heading
        on the CB manifold).
    tol : float
        Station error that counts as holding.
    samples : int
        Output samples over ``[0, t_final]``.
    rtol, atol : float
        CVODES tolerances of both runs.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> res = hold_station(s, 4, math.radians(200), design="heading", t_final=30.0)
    >>> res.success, bool(res.closed_loop_poles.real.max() < 0)
    (True, True)
    """
    st = lag if isinstance(lag, BranchStation) else branch_station(system, label, lag)
    eq = st.equilibrium
    b = eq.system.graph.index(label)
    if design not in DESIGNS:
        raise ParameterError(f"design must be one of {', '.join(DESIGNS)}, got {design!r}")
    if not (math.isfinite(t_final) and t_final > 0 and samples >= 2 and tol > 0):
        raise ParameterError("t_final and tol must be > 0 and samples >= 2")
    lqr = _lqr_design(st, design, q, r)
    if alpha_limits is None:
        alpha_limits = (st.alpha - np.pi / 4, st.alpha + np.pi / 4)
    lo, hi = (float(v) for v in alpha_limits)
    if not lo <= st.alpha <= hi:
        raise ParameterError(f"alpha_limits {lo, hi} exclude alpha* = {st.alpha:.6g}")
    method = dataclasses.replace(HOLD_METHOD, rtol=float(rtol), atol=float(atol))
    x0 = station_state(st, perturbation)
    timepts = np.linspace(0.0, t_final, int(samples))
    xs, closed_alpha, failure = _closed_run(st, b, lqr["gain"], (lo, hi), x0, timepts, method)
    closed_err = station_error(st, xs)
    open_loop = simulate(eq.system, x0, timepts, method=method.for_agents(eq.system.n))
    open_err = station_error(st, open_loop.states)
    norm_c, norm_o = np.hypot(*closed_err[:, :2].T), np.hypot(*open_err[:, :2].T)
    above = np.nonzero(norm_c > tol)[0]
    settling = float(timepts[above[-1]]) if above.size else 0.0
    if above.size and above[-1] == len(timepts) - 1:
        settling = math.inf
    ok = not failure and bool(norm_c[-1] <= tol)
    message = failure or (
        f"agent {st.label} {'holds' if ok else 'does not hold'} its station "
        f"{math.degrees(st.lag):.1f} deg behind agent {st.pursues} (margin at constant alpha "
        f"{st.margin:+.3g}, closed-loop margin with the heading lag "
        f"{-lqr['heading_poles'].real.max():+.3g}): "
        f"error {norm_c[0]:.2e} -> {norm_c[-1]:.2e} by t = {t_final:g}; open loop "
        f"{norm_o[0]:.2e} -> {norm_o[-1]:.2e} ({open_loop.status})"
    )
    u_b = _controls(eq.system, xs, b, closed_alpha)
    stats = {
        "integrator": {"method": method.name, "rtol": method.rtol, "atol": method.atol},
        "saturated_fraction": float(np.mean((closed_alpha <= lo) | (closed_alpha >= hi))),
        "closed_max_abs_u": float(np.max(np.abs(u_b))),
        "open_loop_message": open_loop.message,
    }
    return FeedbackResult(
        success=ok,
        message=message,
        station=st,
        design=design,
        **lqr,
        alpha_limits=(lo, hi),
        time=timepts,
        closed_states=xs.reshape(-1, eq.system.n, 3),
        closed_error=closed_err,
        closed_alpha=closed_alpha,
        open_loop=open_loop,
        open_error=open_err,
        initial_error=float(norm_c[0]),
        final_error=float(norm_c[-1]),
        open_final_error=float(norm_o[-1]),
        open_max_error=float(norm_o.max()),
        settling_time=settling,
        tol=float(tol),
        stats=stats,
    )


def _lqr_design(st: BranchStation, design: str, q, r) -> dict:
    """The LQR design on the agent's own block (rescaled time): `FeedbackResult` fields."""
    eq, label = st.equilibrium, st.label
    lin = linearize(eq, inputs=[label])
    i = lin.states.index(f"theta[{label}]")
    a_b, b_b = np.array(lin.a[i : i + 2, i : i + 2]), np.array(lin.b[i : i + 2, 0])
    a3, b3 = heading_model(a_b, b_b, eq.system.mu[eq.system.graph.index(label)])
    a_d, b_d = (a_b, b_b) if design == "shape" else (a3, b3)
    nz = len(b_d)
    q_m = np.eye(nz) if q is None else np.atleast_2d(np.asarray(q, dtype=float))
    r_m = np.atleast_2d(np.asarray(r, dtype=float))
    if q_m.shape != (nz, nz) or r_m.shape != (1, 1):
        raise ParameterError(f"q must be {nz} x {nz} and r a scalar for design {design!r}")
    k_lqr, riccati, lqr_poles = lqr_gain(a_d, b_d[:, None], q_m, r_m)
    gain = -k_lqr.ravel()
    return {
        "gain": gain,
        "a_b": a_b,
        "b_b": b_b,
        "design_a": a_d,
        "design_b": b_d,
        "q": q_m,
        "r": r_m,
        "riccati": riccati,
        "open_loop_eigenvalues": np.linalg.eigvals(a_b),
        "closed_loop_poles": np.linalg.eigvals(a_d + np.outer(b_d, gain)),
        "lqr_poles": lqr_poles,
        "heading_poles": np.linalg.eigvals(a3 + np.outer(b3, _gain3(gain))),
    }


def _gain3(gain: np.ndarray) -> np.ndarray:
    """The gain on ``(theta, rho_tilde, kappa)`` (kappa's 0 for the shape design)."""
    return np.r_[gain, 0.0][:3]


def _closed_run(st, b: int, gain: np.ndarray, limits, x0, timepts, method: IntegratorMethod):
    """The closed loop from x0: states (K, 3n), commanded alpha_b (K,), failure message."""
    eq = st.equilibrium
    t_final = float(timepts[-1])
    grid = tuple((timepts[1:] / t_final).tolist())
    how = method.for_agents(eq.system.n)
    integ, law = _closed_loop(GraphStructure.of(eq.system.graph), b, how, grid)
    qv = np.concatenate(
        [eq.system.p, [st.alpha, *_gain3(gain), st.theta, st.rho_tilde, *limits, t_final]]
    )
    failure = ""
    try:
        xs = np.vstack([x0, call_integrator(integ, x0, qv, len(grid))])
    except RuntimeError as exc:
        xs, failure = np.repeat(x0[None], len(timepts), axis=0), f"closed loop failed: {exc}"
    return xs, np.asarray(law.map(len(timepts))(xs.T, qv)).ravel(), failure


def _controls(system: CBSystem, xs: np.ndarray, b: int, alpha_b: np.ndarray) -> np.ndarray:
    """u_b along a closed-loop run (paper eq. 6 with the commanded alpha_b)."""
    g = system.graph
    kappa, theta, rho = shape_numeric(xs.reshape(len(xs), g.n, 3), np.asarray(g.targets))
    return controls_numeric(kappa[:, b], theta[:, b], rho[:, b], alpha_b, system.mu[b])
