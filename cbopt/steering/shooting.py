"""Transient-aware placement: direct multiple shooting over CasADi integrators."""

from __future__ import annotations

import dataclasses
import functools
import math
import time as _time
from collections.abc import Sequence
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._law import CASADI
from ..angles import wrap_smooth
from ..errors import ParameterError
from ..graph import Label
from ..models import GraphStructure, model_for_structure, shape_numeric
from ..simulate import IntegratorMethod, Trajectory, integrator_for, simulate
from ..system import CBSystem
from .stations import (
    BranchStation,
    _lags,
    branch_station,
    station_error,
)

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
        (wrap_smooth(d_th, CASADI) ** 2 + (rho[b] / rho[ref] - pp[2 * n + 2]) ** 2) / tol**2,
        wrap_smooth(d_k, CASADI) / tol,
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
    >>> from cbopt import cb_system
    >>> from cbopt.steering import station_state
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> st = branch_station(s, 4, alpha=math.pi / 6)
    >>> res = steer_to_station(s, 4, station_state(st, (1.5, -0.3)), st, 3.0,
    ...                        segments=6, u_max=2.5, safety_distance=0.2)
    >>> res.success, bool(res.alpha[-1] == st.alpha), bool(res.open_loop_error > 0.1)
    (True, True, True)
    """
    graph, n = system.graph, system.n
    st = station if isinstance(station, BranchStation) else branch_station(system, label, station)
    b = graph.index(label)
    label = graph.label(b)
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
    w0, guess, x_end = _initial_guess(system, st, x0, t_final, big_n)
    if x_end is not None:
        _check_station_clear(system, st, b, x_end, safety_distance * (1 + backoff))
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
    end = x[-1].copy() if traj.status == "success" else None
    x = np.vstack([x, np.repeat(x[-1:], big_n + 1 - len(x), axis=0)])
    alpha = np.full(big_n, a)
    alpha[-1] = st.alpha
    return np.concatenate([x.ravel(), alpha]), guess, end


def _downstream(graph, b: int) -> set[int]:
    """Agents whose chain of targets passes through b (b excluded)."""
    out = set()
    for k in range(graph.n):
        j = k
        while j != b and graph.tier[j] > 0:
            j = graph.targets[j]
        if j == b and k != b:
            out.add(k)
    return out


def _check_station_clear(system, st: BranchStation, b: int, x_end: np.ndarray, d: float) -> None:
    """Raise if b's station at ``t_final`` is provably within `d` of an agent.

    Agents that do not pursue b (directly or down a chain) move the same for
    every schedule of alpha_b, so `x_end` (any simulation from the initial
    state) gives their positions at ``t_final``; b's station position there
    follows from its target's state and the station's (theta, rho_tilde).
    """
    g = system.graph
    xs = x_end.reshape(-1, 3)
    j, ref = g.targets[b], g.components[0].reference
    rho_ref = float(np.hypot(*(xs[g.targets[ref], :2] - xs[ref, :2])))
    rho_b = st.rho_tilde * rho_ref
    los = st.theta + xs[j, 2] - np.pi  # theta = los + pi - phi_j
    r_b = xs[j, :2] - rho_b * np.array([np.cos(los), np.sin(los)])
    others = [k for k in range(g.n) if k != b and k not in _downstream(g, b)]
    dist = np.linalg.norm(xs[others, :2] - r_b, axis=1)
    k = int(np.argmin(dist))
    lag = f"{math.degrees(st.lag):.4g} deg"
    if rho_b < d:
        raise ParameterError(f"the station of agent {st.label} at lag {lag} is {rho_b:.3g} from "
                             f"its target at t_final, inside the safety distance {d:.3g}: no "
                             "schedule can end there")  # fmt: skip
    if dist[k] < d:
        raise ParameterError(f"the station of agent {st.label} at lag {lag} lies {dist[k]:.3g} "
                             f"from agent {g.label(others[k])} at t_final, inside the safety "
                             f"distance {d:.3g} (with the backoff): no schedule can end there; "
                             "choose another lag or a smaller safety_distance")  # fmt: skip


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
