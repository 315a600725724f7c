"""Placing a branch agent on a circling station: open-loop steering and feedback holding.

A branch agent ``b`` pursuing ``p`` with constant ``alpha_b`` on a circling
equilibrium settles (if its margin is > 0) on the circle ``lag = 2 |alpha_b|``
behind ``p`` in the direction of motion (ERRATA 3.3), so a station at ``lag``
needs ``alpha* = lag / 2`` (counter-clockwise circling, ``sin alpha_ref > 0``)
or ``alpha* = -lag / 2`` (clockwise). Its own 2x2 block has margin > 0 iff
``cos alpha* > 0`` (ERRATA "the general branch block"), so stations more than
180 deg behind the target are unstable at constant alpha.

- `steer_to_station` chooses a piecewise-constant schedule ``alpha_b(t)`` that
  brings ``b`` to its station by a given time under a steering-rate bound and a
  safety distance: direct multiple shooting over one CasADi integrator per
  segment (built once, mapped over the segments), solved by IPOPT, then checked
  by an independent piecewise `cbopt.simulate` run.
- `hold_station` holds a station, stable or not, by state feedback on ``alpha_b``:
  LQR on the agent's own linear block (`cbopt.linear`), closed around the full
  nonlinear model in CasADi. The linear block treats a change of ``alpha_b`` as
  an instant jump of the heading; in the full model the heading follows with gain
  ``mu`` (``kappa_b' = -mu sin(kappa_b - alpha_b)``), which on Fig 2b's 200 deg
  station slows the designed decay rate 0.76 to 0.058. `heading_model` adds that
  lag, and ``design="heading"`` designs the gain on it (decay rate 0.41).
- `transient_example` and `feedback_example` are the worked examples (drawn and
  saved by `cbopt.plotting.steering.transient_demo` and ``feedback_demo``).

Station error: ``(wrap(theta_b - theta*), rho_b / rho_ref - rho_tilde*)`` (paper
eq. 3 shape variables of b's arc; ``theta*`` and ``rho_tilde*`` from
`cbopt.equilibria.circling`), its Euclidean norm being "the" error; the heading
error ``kappa_b - alpha*`` (off the CB manifold) is reported besides. Times are
real time ``t``; linear models are in rescaled time ``tau`` (``dt = rho_ref dtau``),
and `hold_station` starts at reference arc length 1, so there ``t = tau``.
Angles in radians.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import pathlib
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .equilibria import Equilibrium, circling
from .errors import ParameterError
from .graph import Label
from .initial import state_from_shape
from .linear import linearize, lqr_gain
from .models import GraphStructure, model_for_structure, shape_numeric
from .simulate import IntegratorMethod, Trajectory, call_integrator, integrator_for, simulate
from .stability import stability
from .system import CBSystem, cb_system


# ---------------------------------------------------------------- stations
@dataclass(frozen=True)
class BranchStation:
    """The circling station of one branch agent at a given lag behind its target.

    Attributes
    ----------
    label, pursues : Label
        The branch agent and its target.
    lag : float
        Central angle behind the target along the motion, [0, 2 pi) (rad).
    alpha : float
        Bearing angle that holds the station (rad): ``sense * lag / 2``.
    theta, rho_tilde : float
        Equilibrium shape of b's arc (rad; scale-free).
    margin : float
        Minus the largest real part of b's own eigenvalues at constant `alpha`
        (rescaled time; > 0: stable).
    sense : str
        ``"ccw"`` or ``"cw"`` (the circling direction).
    equilibrium : Equilibrium
        The circling equilibrium of the system with ``alpha_b = alpha``.
    """

    label: Label
    pursues: Label
    lag: float
    alpha: float
    theta: float
    rho_tilde: float
    margin: float
    sense: str
    equilibrium: Equilibrium = field(repr=False)

    def as_dict(self) -> dict:
        """JSON form (angles in radians)."""
        keys = ("label", "pursues", "lag", "alpha", "theta", "rho_tilde", "margin", "sense")
        return {k: getattr(self, k) for k in keys}


def branch_station(
    system: CBSystem, label: Label, lag: float | None = None, alpha: float | None = None
) -> BranchStation:
    """The station of branch agent `label` at `lag` behind its target (or for `alpha`).

    Parameters
    ----------
    system : CBSystem
        A connected system whose cycle circles; `label` is a branch agent.
    label : Label
    lag : float, optional
        Desired lag behind the agent's target, radians in (0, 2 pi).
    alpha : float, optional
        Alternatively the bearing angle (give exactly one of `lag`, `alpha`).

    Examples
    --------
    >>> import math
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> st = branch_station(s, 4, lag=math.radians(200))
    >>> round(math.degrees(st.alpha)), round(st.margin, 3)
    (100, -0.076)
    """
    graph = system.graph
    if not graph.is_connected:
        raise ParameterError(
            "steering needs a connected system; pass one component "
            "(cbopt.equilibria.component_system)"
        )
    b = graph.index(label)
    if graph.tier[b] == 0:
        raise ParameterError(f"agent {label} is on the cycle: only branch agents have stations")
    if (lag is None) == (alpha is None):
        raise ParameterError("give exactly one of lag= and alpha=")
    ref = graph.components[0].reference
    sense = 1.0 if math.sin(system.alpha[ref]) > 0 else -1.0
    if alpha is None:
        lag = float(lag)
        if not (0.0 < lag < 2 * math.pi):
            raise ParameterError(f"lag must be in (0, 2 pi) radians, got {lag!r}")
        alpha = sense * lag / 2.0
    eq = circling(system.with_alpha({label: float(alpha)}))
    if not eq.exists:
        raise ParameterError(f"no circling station for alpha_{label} = {alpha:.6g}: {eq.reason}")
    st = eq.stations[label]
    margin = stability(eq).agents[label].margin
    return BranchStation(
        label,
        st.pursues,
        float(st.lag),
        float(alpha),
        st.theta,
        st.rho_tilde,
        float(margin),
        eq.details["sense"],
        eq,
    )


def station_state(
    station: BranchStation, offset: Sequence[float] = (0.0, 0.0), scale: float = 1.0
) -> np.ndarray:
    """Full state (3n,) on the station's equilibrium, agent moved by `offset`.

    ``offset = (d_theta, d_rho_tilde)`` displaces the agent's arc shape; its
    heading stays on the CB manifold (``kappa_b = alpha*``).
    """
    eq = station.equilibrium
    b = eq.system.graph.index(station.label)
    theta, rt = eq.theta.copy(), eq.rho_tilde.copy()
    theta[b] += float(offset[0])
    rt[b] += float(offset[1])
    return state_from_shape(eq.system, theta, scale * rt)


def station_error(station: BranchStation, states: np.ndarray) -> np.ndarray:
    """Station error of full states (..., 3n) or (..., n, 3): (..., 3) array.

    Columns: ``wrap(theta_b - theta*)``, ``rho_b/rho_ref - rho_tilde*``,
    ``wrap(kappa_b - alpha*)``. The norm of the first two is the station error.
    """
    graph = station.equilibrium.system.graph
    n = graph.n
    x = np.asarray(states, dtype=float)
    x = x.reshape(*x.shape[: x.ndim - (1 if x.shape[-1] == 3 * n else 2)], n, 3)
    kappa, theta, rho = shape_numeric(x, np.asarray(graph.targets))
    b, ref = graph.index(station.label), graph.components[0].reference
    return np.stack(
        [
            _wrap(theta[..., b] - station.theta),
            rho[..., b] / rho[..., ref] - station.rho_tilde,
            _wrap(kappa[..., b] - station.alpha),
        ],
        axis=-1,
    )


def _wrap(a):
    return np.arctan2(np.sin(a), np.cos(a))


def _centre(station: BranchStation, x: np.ndarray) -> np.ndarray:
    """Circle centre (K, 2) from the reference agent's pose (x of shape (K, n, 3))."""
    g = station.equilibrium.system.graph
    ref = g.components[0].reference
    sgn = 1.0 if station.sense == "ccw" else -1.0
    r_ref = np.linalg.norm(x[:, g.targets[ref], :2] - x[:, ref, :2], axis=1)
    radius = r_ref / (2.0 * abs(math.sin(station.equilibrium.system.alpha[ref])))
    phi = x[:, ref, 2]
    return x[:, ref, :2] + sgn * radius[:, None] * np.column_stack([-np.sin(phi), np.cos(phi)])


def corotating_positions(station: BranchStation, states: np.ndarray) -> np.ndarray:
    """Positions (K, n, 2) in the frame turning with the circle, target fixed at angle 0.

    Origin at the circle's centre (from the reference agent's pose); the
    station's target agent is turned onto the +x axis at every sample, so
    circling agents at their stations are fixed points and a lag shows as the
    polar angle behind +x (clockwise for ccw circling).
    """
    g = station.equilibrium.system.graph
    x = np.asarray(states, dtype=float).reshape(-1, g.n, 3)
    z = (x[..., 0] + 1j * x[..., 1]) - (_centre(station, x) @ np.array([1.0, 1j]))[:, None]
    z = z * np.exp(-1j * np.angle(z[:, g.index(station.pursues)]))[:, None]
    return np.stack([z.real, z.imag], axis=-1)


def _lags(station: BranchStation, states: np.ndarray) -> np.ndarray:
    """Lag of b behind its target about the circle's centre, [0, 2 pi)."""
    g = station.equilibrium.system.graph
    pos = corotating_positions(station, states)[:, g.index(station.label)]
    sgn = 1.0 if station.sense == "ccw" else -1.0
    return np.mod(-sgn * np.arctan2(pos[:, 1], pos[:, 0]), 2 * np.pi)


# ------------------------------------------------------- multiple shooting
_IPOPT_DEFAULTS = (
    ("ipopt.hessian_approximation", "limited-memory"),
    ("ipopt.max_iter", 400),
    ("ipopt.print_level", 0),
    ("ipopt.sb", "yes"),
    ("ipopt.tol", 1e-8),
    ("print_time", False),
)


@functools.lru_cache(maxsize=16)
def _steering_nlp(
    structure: GraphStructure,
    b: int,
    segments: int,
    points: int,
    method: IntegratorMethod,
    options: tuple,
) -> tuple[ca.Function, ca.Function]:
    """IPOPT solver and grid evaluator of the multiple-shooting NLP (built once).

    Decision vector ``w = [vec(X) (3n x (N+1) shooting nodes); A (N alphas of b)]``;
    parameters ``pp = [alpha; mu; T; theta*; rho_tilde*; alpha_before; tol]``.
    Constraints ``g = [shooting gaps; path(grid); path(node starts); terminal]``
    with ``path = [u_b; rho (n arcs); |r_b - r_j| (n - 1 others)]`` and
    ``terminal = [e_theta^2 + e_rho_tilde^2; wrap(kappa_b - alpha*)]`` in units of
    ``tol^2`` and ``tol`` (so IPOPT's bound relaxation stays relative to `tol`).
    """
    model = model_for_structure(structure)
    n, nx, big_n, m = structure.n, 3 * structure.n, segments, points
    ref = structure.references[0]
    grid = tuple((np.arange(1, m + 1) / m).tolist())
    seg = integrator_for(structure, "full", method, grid).map(big_n)
    xs = ca.MX.sym("X", nx, big_n + 1)
    a = ca.MX.sym("A", big_n)
    pp = ca.MX.sym("pp", 2 * n + 5)
    rows = [ca.repmat(pp[i], 1, big_n) for i in range(2 * n)]
    rows[b] = a.T
    p_seg = ca.vertcat(*rows, ca.repmat(pp[2 * n] / big_n, 1, big_n))
    xf = seg(x0=xs[:, :big_n], p=p_seg)["xf"]  # nx x (N m), segment by segment
    gaps = ca.vec(xf[:, list(range(m - 1, big_n * m, m))] - xs[:, 1:])
    # path quantities of one state, mapped over the grid and the node starts
    x1, p1 = ca.MX.sym("x", nx), ca.MX.sym("p", 2 * n)
    _, _, rho1 = model.shape(x1)
    xm = ca.reshape(x1, 3, n)
    others = [j for j in range(n) if j != b]
    sep = ca.sqrt(ca.sum1((xm[:2, others] - ca.repmat(xm[:2, b], 1, n - 1)) ** 2)).T
    path = ca.Function(
        "steer_path",
        [x1, p1],
        [ca.vertcat(model.controls(x1, p1)[b], rho1, sep)],
        ["x", "p"],
        ["path"],
    )
    p_grid = p_seg[: 2 * n, [k for k in range(big_n) for _ in range(m)]]
    path_grid = path.map(big_n * m)(xf, p_grid)
    path_start = path.map(big_n)(xs[:, :big_n], p_seg[: 2 * n, :])
    kappa, theta, rho = model.shape(xs[:, big_n])
    d_th = theta[b] - pp[2 * n + 1]
    d_k = kappa[b] - a[big_n - 1]
    tol = pp[2 * n + 4]
    terminal = ca.vertcat(
        (ca.atan2(ca.sin(d_th), ca.cos(d_th)) ** 2 + (rho[b] / rho[ref] - pp[2 * n + 2]) ** 2)
        / tol**2,
        ca.atan2(ca.sin(d_k), ca.cos(d_k)) / tol,
    )
    w = ca.vertcat(ca.vec(xs), a)
    g = ca.vertcat(gaps, ca.vec(path_grid), ca.vec(path_start), terminal)
    objective = ca.sumsqr(ca.diff(ca.vertcat(pp[2 * n + 3], a)))
    solver = ca.nlpsol(
        "steer_nlp", "ipopt", {"x": w, "p": pp, "f": objective, "g": g}, dict(options)
    )
    evaluate = ca.Function(
        "steer_grid",
        [w, pp],
        [xf, path_grid, path_start, gaps, terminal],
        ["w", "pp"],
        ["x_grid", "path_grid", "path_start", "gaps", "terminal"],
    )
    return solver, evaluate


@dataclass(frozen=True)
class SteeringResult:
    """A piecewise-constant alpha schedule to a station, and its independent check.

    Attributes
    ----------
    success : bool
        IPOPT converged and the independent simulation meets every requirement
        on its samples: final station error and heading error <= tol,
        ``|u_b| <= u_max``, every arc and b's clearance >= the safety distance.
    message : str
    station : BranchStation
    system : CBSystem
        The system steered (agent b's alpha is overridden by the schedule).
    t_final, u_max, safety_distance, tol : float
        Horizon (real time), steering-rate bound (rad per unit time), safety
        distance (length unit), station-error tolerance.
    segment_times : ndarray, shape (N + 1,)
    alpha : ndarray, shape (N,)
        ``alpha_b`` on each segment (rad); ``alpha[-1] == station.alpha``.
    predicted_time, predicted_states, predicted_u : ndarray
        The NLP's grid (each segment's start, just after the jump, then its path
        points): times (K,), states (K, n, 3) and ``u_b`` (K,).
    predicted_error : float
        Station error at ``t_final`` of the NLP's last shooting node.
    simulated : tuple of Trajectory
        The independent check: one `cbopt.simulate` run per segment.
    simulated_error, final_lag : float
        Station error and lag behind the target (rad) at ``t_final``, simulated.
    max_abs_u, min_rho, min_clearance : float
        Over the simulated samples: largest ``|u_b|``, shortest arc, shortest
        distance from b to any other agent.
    final_mismatch : float
        Largest difference between the NLP's and the simulation's final states.
    open_loop_error : float
        Station error at ``t_final`` with ``alpha_b = alpha*`` throughout.
    stats : dict
        IPOPT status, iterations, wall time, largest shooting gap, integrators,
        the NLP's own max ``|u_b|``, min rho and min clearance.
    """

    success: bool
    message: str
    station: BranchStation
    system: CBSystem
    t_final: float
    u_max: float
    safety_distance: float
    tol: float
    segment_times: np.ndarray
    alpha: np.ndarray
    predicted_time: np.ndarray
    predicted_states: np.ndarray
    predicted_u: np.ndarray
    predicted_error: float
    simulated: tuple[Trajectory, ...]
    simulated_error: float
    final_lag: float
    max_abs_u: float
    min_rho: float
    min_clearance: float
    final_mismatch: float
    open_loop_error: float
    stats: dict = field(default_factory=dict)

    @property
    def label(self) -> Label:
        """The steered agent."""
        return self.station.label

    def simulated_samples(self) -> dict:
        """The independent run as arrays: time, states, u_b, rho, clearance, error.

        Segment boundaries appear twice (end of one run, start of the next).
        """
        return _samples(self.station, self.simulated)

    def as_dict(self) -> dict:
        """JSON-ready summary (no trajectories)."""
        keys = (
            "success", "message", "t_final", "u_max", "safety_distance", "tol",
            "predicted_error", "simulated_error", "final_lag", "max_abs_u", "min_rho",
            "min_clearance", "final_mismatch", "open_loop_error",
        )  # fmt: skip
        out = {k: getattr(self, k) for k in keys}
        out.update(
            station=self.station.as_dict(),
            segment_times=self.segment_times.tolist(),
            alpha=self.alpha.tolist(),
            stats=self.stats,
        )
        return out


def _samples(station: BranchStation, runs: Sequence[Trajectory]) -> dict:
    g = station.equilibrium.system.graph
    b = g.index(station.label)
    states = np.concatenate([t.states for t in runs])
    return {
        "time": np.concatenate([t.time for t in runs]),
        "states": states,
        "u": np.concatenate([t.controls[:, b] for t in runs]),
        "rho": np.concatenate([t.rho for t in runs]),
        "clearance": _clearance(states, b),
        "error": station_error(station, states),
    }


def _clearance(states: np.ndarray, b: int) -> np.ndarray:
    """Distance from agent b to its nearest other agent, states (K, n, 3) -> (K,)."""
    pos = states[..., :2]
    others = [j for j in range(states.shape[1]) if j != b]
    return np.linalg.norm(pos[:, others] - pos[:, b : b + 1], axis=-1).min(axis=1)


def steer_to_station(
    system: CBSystem,
    label: Label,
    initial_state: Sequence[float] | np.ndarray,
    station: float | BranchStation,
    t_final: float,
    *,
    segments: int = 20,
    u_max: float,
    safety_distance: float,
    tol: float = 1e-3,
    points: int = 4,
    alpha_limits: tuple[float, float] | None = None,
    backoff: float = 0.01,
    hessian: str = "limited-memory",
    method: str = "cvodes",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    rk_steps: int = 4,
    verify_points: int = 16,
    ipopt_options: dict | None = None,
) -> SteeringResult:
    """Steer a branch agent to its station by a piecewise-constant alpha schedule.

    Direct multiple shooting: ``[0, t_final]`` is cut into `segments` equal
    intervals with ``alpha_b`` constant on each, the last equal to the
    station's ``alpha*``. One integrator of the full model (paper eqs. 1, 6) over
    one segment, with `points` outputs, is built once and mapped over the
    segments. Constraints: the shooting gaps; at every path point and every
    segment start (just after the jump) ``|u_b| <= u_max`` (CB steering rate,
    paper eq. 6), every arc and b's distance to every other agent ``>=
    safety_distance``; at ``t_final`` the station error (module docstring)
    ``<= tol`` and the heading on the CB manifold, ``|kappa_b - alpha*| <= tol``.
    Objective: the sum of squared jumps of ``alpha_b`` (from the system's own
    ``alpha_b``), i.e. the smoothest admissible schedule. Only ``alpha_b`` is
    free; the other agents keep their alphas. The schedule is checked by an
    independent `cbopt.simulate` run, segment by segment (tolerances 100 times
    tighter than the NLP's).

    Parameters
    ----------
    system : CBSystem
        Connected, with a circling cycle; `label` is a branch agent in it.
    label : Label
        The agent to steer.
    initial_state : array_like, shape (3n,) or (n, 3)
        Full state at ``t = 0`` (layout of `cbopt.models`).
    station : float or BranchStation
        The lag behind the agent's target (radians, in (0, 2 pi)) or a station
        from `branch_station`.
    t_final : float
        Arrival time (real time).
    segments : int
        Number N of equal schedule segments.
    u_max : float
        Bound on ``|u_b|`` (rad per unit time).
    safety_distance : float
        Least admissible arc length and clearance of b (length unit).
    tol : float
        Admissible final station error.
    points : int
        Path-constraint points per segment (the integrator's output grid).
    alpha_limits : (float, float), optional
        Bounds on the free alphas (rad); default ``alpha* -+ pi``.
    backoff : float
        Relative back-off of the NLP's bounds: it enforces ``u_max (1 - backoff)``,
        ``safety_distance (1 + backoff)`` and ``tol (1 - backoff)`` so that the
        continuous-time run, checked strictly, meets them between path points.
    hessian : {"limited-memory", "exact"}
        IPOPT's Hessian: L-BFGS (cheap iterations) or exact second derivatives
        through the integrator (fewer, ~5x dearer iterations; more robust).
    method : {"cvodes", "rk"}
        NLP integrator: CVODES (`rtol`, `atol`) or fixed-step RK4 (`rk_steps` per
        path interval).
    verify_points : int
        Output samples per segment of the independent simulation.
    ipopt_options : dict, optional
        Extra `casadi.nlpsol` options, e.g. ``{"ipopt.max_iter": 1000}``.

    Returns
    -------
    SteeringResult

    Examples
    --------
    >>> import math
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> st = branch_station(s, 4, alpha=math.pi / 6)
    >>> res = steer_to_station(s, 4, station_state(st, (1.5, -0.3)), st, 3.0,
    ...                        segments=10, u_max=2.5, safety_distance=0.2)
    >>> res.success, bool(res.alpha[-1] == st.alpha), bool(res.open_loop_error > 0.1)
    (True, True, True)
    """
    graph, n = system.graph, system.n
    st = station if isinstance(station, BranchStation) else branch_station(system, label, station)
    b = graph.index(label)
    x0 = np.asarray(initial_state, dtype=float).reshape(-1)
    if x0.shape != (3 * n,) or not np.all(np.isfinite(x0)):
        raise ParameterError(f"initial_state must be {3 * n} finite values")
    for name, v in (("t_final", t_final), ("u_max", u_max), ("safety_distance", safety_distance),
                    ("tol", tol)):  # fmt: skip
        if not (math.isfinite(v) and v > 0):
            raise ParameterError(f"{name} must be finite and > 0, got {v!r}")
    if min(segments, points, verify_points, rk_steps) < 1:
        raise ParameterError("segments, points, verify_points and rk_steps must be >= 1")
    if not 0.0 <= backoff < 1.0:
        raise ParameterError(f"backoff must be in [0, 1), got {backoff!r}")
    if method not in ("cvodes", "rk") or hessian not in ("limited-memory", "exact"):
        raise ParameterError("method must be 'cvodes' or 'rk'; hessian 'limited-memory' or 'exact'")
    lo, hi = alpha_limits if alpha_limits is not None else (st.alpha - np.pi, st.alpha + np.pi)
    if not lo <= st.alpha <= hi:
        raise ParameterError(f"alpha_limits {lo, hi} exclude the station's alpha {st.alpha:.6g}")
    rho0 = shape_numeric(x0.reshape(n, 3), np.asarray(graph.targets))[2]
    if min(rho0.min(), _clearance(x0.reshape(1, n, 3), b)[0]) < safety_distance:
        raise ParameterError(f"the initial state is already within the safety distance "
                             f"{safety_distance:g} (arc or clearance)")  # fmt: skip
    big_n, m = int(segments), int(points)
    how = IntegratorMethod(method, float(rtol), float(atol), 100_000, int(rk_steps))
    options = dict(_IPOPT_DEFAULTS) | {"ipopt.hessian_approximation": hessian}
    options |= dict(ipopt_options or {})
    solver, evaluate = _steering_nlp(
        GraphStructure.of(graph), b, big_n, m, how, tuple(sorted(options.items()))
    )
    pp = np.concatenate([system.p, [t_final, st.theta, st.rho_tilde, system.alpha[b], tol]])
    w0, guess = _initial_guess(system, st, x0, t_final, big_n)
    nw = 3 * n * (big_n + 1)
    lbw, ubw = np.full(nw + big_n, -np.inf), np.full(nw + big_n, np.inf)
    lbw[: 3 * n] = ubw[: 3 * n] = x0
    lbw[nw:], ubw[nw:] = lo, hi
    lbw[-1] = ubw[-1] = st.alpha
    u_in, d_in, e_in = u_max * (1 - backoff), safety_distance * (1 + backoff), 1.0 - backoff
    k_path = big_n * (m + 1)
    lbg = np.concatenate([np.zeros(3 * n * big_n),
                          np.tile(np.r_[-u_in, np.full(2 * n - 1, d_in)], k_path),
                          [-np.inf, -e_in]])  # fmt: skip
    ubg = np.concatenate([np.zeros(3 * n * big_n),
                          np.tile(np.r_[u_in, np.full(2 * n - 1, np.inf)], k_path),
                          [e_in**2, e_in]])  # fmt: skip
    t0 = _time.perf_counter()
    sol = solver(x0=w0, p=pp, lbx=lbw, ubx=ubw, lbg=lbg, ubg=ubg)
    wall = _time.perf_counter() - t0
    ipopt = solver.stats()
    w = np.asarray(sol["x"]).ravel()
    x_grid, path_grid, path_start, gaps, terminal = (np.asarray(v) for v in evaluate(w, pp))
    alpha, nodes = w[nw:].copy(), w[:nw].reshape(big_n + 1, 3 * n)
    seg_t = np.linspace(0.0, t_final, big_n + 1)
    pred_t = (seg_t[:-1, None] + np.arange(m + 1)[None, :] * (t_final / big_n / m)).ravel()
    pred_x = np.concatenate([nodes[:-1, None, :], x_grid.T.reshape(big_n, m, 3 * n)], axis=1)
    pred_u = np.column_stack([path_start[0], path_grid[0].reshape(big_n, m)]).ravel()
    runs = _verify(system, label, x0, alpha, seg_t, verify_points, rtol * 1e-2, atol * 1e-2)
    stats = {
        "ipopt_status": ipopt["return_status"],
        "ipopt_success": bool(ipopt["success"]),
        "iterations": int(ipopt["iter_count"]),
        "solve_time": wall,
        "hessian": hessian,
        "max_gap": float(np.max(np.abs(gaps))),
        "initial_guess": guess,
        "nlp_integrator": {"method": method, "rtol": rtol, "atol": atol, "rk_steps": rk_steps},
        "verify_integrator": {"method": "cvodes", "rtol": rtol * 1e-2, "atol": atol * 1e-2},
        "nlp_max_abs_u": float(np.max(np.abs(pred_u))),
        "nlp_min_rho": float(min(path_grid[1 : 1 + n].min(), path_start[1 : 1 + n].min())),
        "nlp_min_clearance": float(path_grid[1 + n :].min()),
        "backoff": backoff,
        "points": m,
    }
    for arr in (seg_t, alpha, pred_t, pred_x, pred_u):
        arr.setflags(write=False)
    base = SteeringResult(
        False, "", st, system, float(t_final), float(u_max), float(safety_distance),
        float(tol), seg_t, alpha, pred_t, pred_x.reshape(-1, n, 3), pred_u,
        tol * float(np.sqrt(max(terminal[0, 0], 0.0))), runs, math.inf, math.nan, math.inf,
        0.0, 0.0, math.inf, _open_loop_error(system, st, x0, t_final), stats,
    )  # fmt: skip
    return _checked(base, nodes[-1])


def _initial_guess(system, st, x0, t_final, big_n):
    """Shooting nodes from simulating alpha* (else the current alpha) from x0."""
    nodes_t = np.linspace(0.0, t_final, big_n + 1)
    b = system.graph.index(st.label)
    for name, a in (("constant station alpha", st.alpha), ("current alpha", system.alpha[b])):
        traj = simulate(system.with_alpha({st.label: a}), x0, nodes_t)
        guess = f"{name} ({traj.status})"
        if traj.status == "success":
            break
    x = traj.states.reshape(len(traj.time), -1)
    x = np.vstack([x, np.repeat(x[-1:], big_n + 1 - len(x), axis=0)])
    alpha = np.full(big_n, a)
    alpha[-1] = st.alpha
    return np.concatenate([x.ravel(), alpha]), guess


def _verify(system, label, x0, alpha, seg_t, k, rtol, atol) -> tuple[Trajectory, ...]:
    runs, x = [], x0
    for a, t0, t1 in zip(alpha, seg_t[:-1], seg_t[1:], strict=True):
        sys_k = system.with_alpha({label: float(a)})
        runs.append(simulate(sys_k, x, np.linspace(t0, t1, k + 1), rtol=rtol, atol=atol))
        if runs[-1].status != "success":
            break
        x = runs[-1].final_state
    return tuple(runs)


def _open_loop_error(system, st, x0, t_final) -> float:
    traj = simulate(system.with_alpha({st.label: st.alpha}), x0, [0.0, t_final])
    if traj.status != "success":
        return math.inf
    return float(np.hypot(*station_error(st, traj.final_state)[:2]))


def _checked(res: SteeringResult, x_nlp: np.ndarray) -> SteeringResult:
    """Fill in the independent simulation's numbers, success and message."""
    runs, st = res.simulated, res.station
    sim = res.simulated_samples()
    complete = runs[-1].status == "success" and len(runs) == len(res.alpha)
    err = sim["error"][-1]
    values = {
        "max_abs_u": float(np.max(np.abs(sim["u"]))),
        "min_rho": float(sim["rho"].min()),
        "min_clearance": float(sim["clearance"].min()),
    }
    if complete:
        values["simulated_error"] = float(np.hypot(err[0], err[1]))
        values["final_lag"] = float(_lags(st, sim["states"][-1])[0])
        values["final_mismatch"] = float(np.max(np.abs(sim["states"][-1].ravel() - x_nlp)))
    failed = [] if res.stats["ipopt_success"] else [f"IPOPT: {res.stats['ipopt_status']}"]
    if not complete:
        failed.append(f"verification run: {runs[-1].message}")
    else:
        checks = (
            (values["simulated_error"] <= res.tol, "final station error"),
            (abs(err[2]) <= res.tol, "heading on the CB manifold"),
            (values["max_abs_u"] <= res.u_max, "|u| bound"),
            (values["min_rho"] >= res.safety_distance, "arc safety distance"),
            (values["min_clearance"] >= res.safety_distance, "clearance"),
        )
        failed += [f"the simulation violates the {name}" for ok, name in checks if not ok]
    if failed:
        message = "; ".join(failed)
    else:
        message = (
            f"agent {st.label} reaches its station {math.degrees(st.lag):.1f} deg behind "
            f"agent {st.pursues} by t = {res.t_final:g}: simulated error "
            f"{values['simulated_error']:.2e}, max |u| {values['max_abs_u']:.4g} <= "
            f"{res.u_max:g}, min rho {values['min_rho']:.4g}, min clearance "
            f"{values['min_clearance']:.4g} >= {res.safety_distance:g}"
        )
    return dataclasses.replace(res, success=not failed, message=message, **values)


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
        ca.atan2(ca.sin(d_th), ca.cos(d_th)),
        rho[b] / rho[ref] - q[2 * n + 5],
        ca.atan2(ca.sin(d_k), ca.cos(d_k)),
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


@dataclass(frozen=True)
class FeedbackResult:
    """A station held by LQR feedback on alpha_b, against the open loop.

    Attributes
    ----------
    success : bool
        The closed loop ran to ``t_final`` and ends with station error <= tol.
    message : str
    station : BranchStation
    design : str
        ``"shape"``: LQR on ``(theta_b, rho_tilde_b)`` with ``(A_b, B_b)``;
        ``"heading"``: LQR on ``(theta_b, rho_tilde_b, kappa_b)`` with `heading_model`.
    gain : ndarray, shape (2,) or (3,)
        The law ``alpha_b = alpha* + gain @ (x_b - x_b*)`` with ``x_b = (theta_b,
        rho_b/rho_ref[, kappa_b])``; ``gain = -K`` of `control.lqr`.
    a_b, b_b : ndarray (2, 2), (2,)
        The agent's own block and input column (rescaled time) from
        `cbopt.linear.linearize` (states ``theta``, ``rho_tilde``; input ``alpha``).
    design_a, design_b : ndarray
        The model the gain was designed on (``a_b, b_b`` or `heading_model`).
    q, r, riccati : ndarray
        LQR weights and the Riccati solution.
    open_loop_eigenvalues : ndarray of complex (2,)
        ``eig(A_b)``.
    closed_loop_poles, lqr_poles : ndarray of complex
        ``eig(design_a + design_b gain)`` (numpy) and python-control's, tau.
    heading_poles : ndarray of complex (3,)
        The linear closed loop including the heading lag (whatever the design):
        what the nonlinear run decays like near the station.
    alpha_limits : (float, float)
        Saturation of ``alpha_b`` (rad).
    time : ndarray (K,)
        Real time (= tau: the equilibrium has reference arc 1).
    closed_states : ndarray (K, n, 3)
    closed_error, open_error : ndarray (K, 3)
        `station_error` columns, closed loop and open loop (constant ``alpha*``).
    closed_alpha : ndarray (K,)
        The commanded ``alpha_b(t)``.
    open_loop : Trajectory
        The open-loop run (`cbopt.simulate`) from the same start.
    initial_error, final_error, open_final_error, open_max_error : float
        Norms of the (theta, rho_tilde) station error.
    settling_time : float
        Last sample time with closed-loop error > tol (0 if none; inf at the end).
    tol : float
    stats : dict
    """

    success: bool
    message: str
    station: BranchStation
    design: str
    gain: np.ndarray
    a_b: np.ndarray
    b_b: np.ndarray
    design_a: np.ndarray
    design_b: np.ndarray
    q: np.ndarray
    r: np.ndarray
    riccati: np.ndarray
    open_loop_eigenvalues: np.ndarray
    closed_loop_poles: np.ndarray
    lqr_poles: np.ndarray
    heading_poles: np.ndarray
    alpha_limits: tuple[float, float]
    time: np.ndarray
    closed_states: np.ndarray
    closed_error: np.ndarray
    closed_alpha: np.ndarray
    open_loop: Trajectory
    open_error: np.ndarray
    initial_error: float
    final_error: float
    open_final_error: float
    open_max_error: float
    settling_time: float
    tol: float
    stats: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON-ready summary (complex numbers as [re, im])."""

        def pairs(v):
            return [[float(z.real), float(z.imag)] for z in np.asarray(v, dtype=complex)]

        keys = ("success", "message", "design", "initial_error", "final_error",
                "open_final_error", "open_max_error", "settling_time", "tol")  # fmt: skip
        out = {k: getattr(self, k) for k in keys}
        for k in ("gain", "a_b", "b_b", "q", "r"):
            out[k] = getattr(self, k).tolist()
        for k in ("open_loop_eigenvalues", "closed_loop_poles", "lqr_poles", "heading_poles"):
            out[k] = pairs(getattr(self, k))
        out.update(
            station=self.station.as_dict(),
            alpha_limits=list(self.alpha_limits),
            open_loop_status=self.open_loop.status,
            stats=self.stats,
        )
        return out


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
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> res = hold_station(s, 4, math.radians(200), design="heading", t_final=30.0)
    >>> res.success, bool(res.closed_loop_poles.real.max() < 0)
    (True, True)
    """
    st = lag if isinstance(lag, BranchStation) else branch_station(system, label, lag)
    eq = st.equilibrium
    graph, n = eq.system.graph, eq.system.n
    b = graph.index(label)
    if design not in DESIGNS:
        raise ParameterError(f"design must be one of {', '.join(DESIGNS)}, got {design!r}")
    if not (math.isfinite(t_final) and t_final > 0 and samples >= 2 and tol > 0):
        raise ParameterError("t_final and tol must be > 0 and samples >= 2")
    lin = linearize(eq, inputs=[label])
    i = lin.states.index(f"theta[{label}]")
    a_b, b_b = np.array(lin.a[i : i + 2, i : i + 2]), np.array(lin.b[i : i + 2, 0])
    mu = eq.system.mu[b]
    a3, b3 = heading_model(a_b, b_b, mu)
    a_d, b_d = (a_b, b_b) if design == "shape" else (a3, b3)
    nz = len(b_d)
    q_m = np.eye(nz) if q is None else np.atleast_2d(np.asarray(q, dtype=float))
    r_m = np.atleast_2d(np.asarray(r, dtype=float))
    if q_m.shape != (nz, nz) or r_m.shape != (1, 1):
        raise ParameterError(f"q must be {nz} x {nz} and r a scalar for design {design!r}")
    k_lqr, riccati, lqr_poles = lqr_gain(a_d, b_d[:, None], q_m, r_m)
    gain = -k_lqr.ravel()
    gain3 = np.r_[gain, 0.0][:3]
    if alpha_limits is None:
        alpha_limits = (st.alpha - np.pi / 4, st.alpha + np.pi / 4)
    lo, hi = (float(v) for v in alpha_limits)
    if not lo <= st.alpha <= hi:
        raise ParameterError(f"alpha_limits {lo, hi} exclude alpha* = {st.alpha:.6g}")
    x0 = station_state(st, perturbation)
    timepts = np.linspace(0.0, t_final, int(samples))
    how = IntegratorMethod("cvodes", float(rtol), float(atol), 200_000, 1)
    grid = tuple((timepts[1:] / t_final).tolist())
    integ, law = _closed_loop(GraphStructure.of(graph), b, how, grid)
    qv = np.concatenate([eq.system.p, [st.alpha, *gain3, st.theta, st.rho_tilde, lo, hi, t_final]])
    failure = ""
    try:
        xs = np.vstack([x0, call_integrator(integ, x0, qv, len(grid))])
    except RuntimeError as exc:
        xs, failure = np.repeat(x0[None], len(timepts), axis=0), f"closed loop failed: {exc}"
    closed_alpha = np.asarray(law.map(len(timepts))(xs.T, qv)).ravel()
    closed_err = station_error(st, xs)
    open_loop = simulate(eq.system, x0, timepts, rtol=rtol, atol=atol)
    open_err = station_error(st, open_loop.states)
    norm_c, norm_o = np.hypot(*closed_err[:, :2].T), np.hypot(*open_err[:, :2].T)
    above = np.nonzero(norm_c > tol)[0]
    settling = float(timepts[above[-1]]) if above.size else 0.0
    if above.size and above[-1] == len(timepts) - 1:
        settling = math.inf
    ok = not failure and bool(norm_c[-1] <= tol)
    heading_poles = np.linalg.eigvals(a3 + np.outer(b3, gain3))
    message = failure or (
        f"agent {label} {'holds' if ok else 'does not hold'} its station "
        f"{math.degrees(st.lag):.1f} deg behind agent {st.pursues} (margin at constant alpha "
        f"{st.margin:+.3g}, closed-loop margin with the heading lag "
        f"{-heading_poles.real.max():+.3g}): "
        f"error {norm_c[0]:.2e} -> {norm_c[-1]:.2e} by t = {t_final:g}; open loop "
        f"{norm_o[0]:.2e} -> {norm_o[-1]:.2e} ({open_loop.status})"
    )
    u_b = _controls(eq.system, xs, b, closed_alpha)
    stats = {
        "integrator": {"method": "cvodes", "rtol": rtol, "atol": atol},
        "saturated_fraction": float(np.mean((closed_alpha <= lo) | (closed_alpha >= hi))),
        "closed_max_abs_u": float(np.max(np.abs(u_b))),
        "open_loop_message": open_loop.message,
    }
    arrays = (gain, a_b, b_b, a_d, b_d, q_m, r_m, riccati, timepts, closed_err, closed_alpha)
    for arr in (*arrays, open_err):
        arr.setflags(write=False)
    return FeedbackResult(
        ok, message, st, design, gain, a_b, b_b, a_d, b_d, q_m, r_m, riccati,
        np.linalg.eigvals(a_b), np.linalg.eigvals(a_d + np.outer(b_d, gain)), lqr_poles,
        heading_poles, (lo, hi), timepts, xs.reshape(-1, n, 3), closed_err, closed_alpha,
        open_loop, open_err, float(norm_c[0]), float(norm_c[-1]), float(norm_o[-1]),
        float(norm_o.max()), settling, float(tol), stats,
    )  # fmt: skip


def _controls(system: CBSystem, xs: np.ndarray, b: int, alpha_b: np.ndarray) -> np.ndarray:
    """u_b along a closed-loop run (paper eq. 6 with the commanded alpha_b)."""
    g = system.graph
    kappa, theta, rho = shape_numeric(xs.reshape(len(xs), g.n, 3), np.asarray(g.targets))
    k, th, r = kappa[:, b], theta[:, b], rho[:, b]
    return system.mu[b] * np.sin(k - alpha_b) + (np.sin(k) + np.sin(th)) / r


# ------------------------------------------------------------------ examples
PI = math.pi
FIG2B = ("1>2,2>3,3>1,4>1", (PI / 3, PI / 4, 5 * PI / 12, PI / 6))


def transient_example(hessian: str = "exact") -> SteeringResult:
    """Fig 2b: agent 4 moved from its 60 deg station to the unstable 200 deg one in t = 6.

    Agent 4 starts on its Fig 2b station (alpha_4 = pi/6, 60 deg behind agent 1)
    and is steered with ``|u_4| <= 3`` and arcs and clearances >= 0.2 in 20
    segments; on the way it must get past agent 3 (150 deg behind agent 1).
    """
    system = cb_system(*FIG2B)
    x0 = branch_station(system, 4, alpha=PI / 6).equilibrium.full_state()
    return steer_to_station(
        system, 4, x0, math.radians(200.0), 6.0, segments=20, u_max=3.0,
        safety_distance=0.2, hessian=hessian, method="rk",
    )  # fmt: skip


def feedback_example(design: str = "shape", t_final: float = 60.0) -> FeedbackResult:
    """Fig 2b's cycle with agent 4 held 200 deg behind agent 1 (alpha* = 100 deg)."""
    return hold_station(cb_system(*FIG2B), 4, math.radians(200.0), design=design, t_final=t_final)


def write_summary(result: SteeringResult | FeedbackResult, path) -> pathlib.Path:
    """Write ``result.as_dict()`` as JSON (non-finite numbers as strings)."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(_jsonable(result.as_dict()), indent=2) + "\n")
    return path


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return str(obj)
    if isinstance(obj, np.generic):
        return _jsonable(obj.item())
    return obj
