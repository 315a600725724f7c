"""Transient-aware placement: direct multiple shooting over CasADi integrators."""

from __future__ import annotations

import dataclasses
import math
import time as _time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._results import read_only
from .._shape_numeric import shape_numeric
from ..errors import ParameterError
from ..graph import Label
from ..models import GraphStructure
from ..simulate import IntegratorMethod, Trajectory, simulate
from ..system import CBSystem
from ._nlp import IPOPT_DEFAULTS, steering_nlp
from .results import SteeringResult as SteeringResult
from .results import clearance, simulated_samples
from .stations import BranchStation, branch_station, station_error, station_lags

__all__ = [
    "NLP_METHOD",
    "VERIFY_TIGHTER",
    "ShootingOptions",
    "SteeringResult",
    "steer_to_station",
]

NLP_METHOD = IntegratorMethod(
    "cvodes", rtol=1e-8, atol=1e-10, max_num_steps=100_000, steps_per_interval=4, multistep="adams"
)
"""The NLP's integrator over one segment (``steps_per_interval``: RK4 steps per path interval)."""
VERIFY_TIGHTER = 1e-2
"""The independent check simulates with the NLP's tolerances times this."""


@dataclass(frozen=True)
class ShootingOptions:
    """How `steer_to_station` discretises, solves and checks the schedule.

    Attributes
    ----------
    segments : int
        Number N of equal schedule segments (``alpha_b`` constant on each).
    points : int
        Path-constraint points per segment (the integrator's output grid).
    backoff : float
        Relative back-off of the NLP's bounds, in [0, 1): it enforces ``u_max (1 -
        backoff)``, ``safety_distance (1 + backoff)`` and ``tol (1 - backoff)`` so
        that the continuous-time run, checked strictly, meets them between path points.
    hessian : {"limited-memory", "exact"}
        IPOPT's Hessian: L-BFGS (cheap iterations) or exact second derivatives
        through the integrator (fewer, ~5x dearer iterations; more robust).
    method : IntegratorMethod or {"cvodes", "rk"}
        The NLP's integrator (a name takes `NLP_METHOD`'s settings): CVODES, or
        fixed-step RK4 with ``steps_per_interval`` steps per path interval.
    verify_points : int
        Output samples per segment of the independent simulation.
    ipopt_options : mapping
        Extra `casadi.nlpsol` options, e.g. ``{"ipopt.max_iter": 1000}``.

    Examples
    --------
    >>> ShootingOptions(segments=6, method="rk").method.steps_per_interval
    4
    """

    segments: int = 20
    points: int = 4
    backoff: float = 0.01
    hessian: str = "limited-memory"
    method: IntegratorMethod | str = NLP_METHOD
    verify_points: int = 16
    ipopt_options: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        method = self.method
        if isinstance(method, str):
            method = dataclasses.replace(NLP_METHOD, name=method)
        if not isinstance(method, IntegratorMethod) or method.name not in ("cvodes", "rk"):
            raise ParameterError("method must be 'cvodes', 'rk' or an IntegratorMethod of them")
        counts = (self.segments, self.points, self.verify_points, method.steps_per_interval)
        if not all(isinstance(v, int) and v >= 1 for v in counts):
            raise ParameterError("segments, points, verify_points and RK steps must be >= 1")
        if not 0.0 <= self.backoff < 1.0:
            raise ParameterError(f"backoff must be in [0, 1), got {self.backoff!r}")
        if self.hessian not in ("limited-memory", "exact"):
            raise ParameterError(
                f"hessian must be 'limited-memory' or 'exact', got {self.hessian!r}"
            )
        object.__setattr__(self, "method", method)
        object.__setattr__(self, "ipopt_options", read_only(self.ipopt_options))

    @property
    def verify_method(self) -> IntegratorMethod:
        """The independent check's CVODES, `VERIFY_TIGHTER` times the NLP's tolerances."""
        m = self.method
        return IntegratorMethod(rtol=m.rtol * VERIFY_TIGHTER, atol=m.atol * VERIFY_TIGHTER)

    def nlp_options(self) -> tuple:
        """`casadi.nlpsol` options as sorted (key, value) pairs (a cache key)."""
        options = dict(IPOPT_DEFAULTS) | {"ipopt.hessian_approximation": self.hessian}
        return tuple(sorted((options | dict(self.ipopt_options)).items()))


def steer_to_station(
    system: CBSystem,
    label: Label,
    initial_state: Sequence[float] | np.ndarray,
    station: float | BranchStation,
    t_final: float,
    *,
    u_max: float,
    safety_distance: float,
    tol: float = 1e-3,
    alpha_limits: tuple[float, float] | None = None,
    options: ShootingOptions | None = None,
) -> SteeringResult:
    """Steer a branch agent to its station by a piecewise-constant alpha schedule.

    Direct multiple shooting: ``[0, t_final]`` is cut into ``options.segments``
    equal intervals with ``alpha_b`` constant on each, the last equal to the
    station's ``alpha*``. One integrator of the full model (paper eqs. 1, 6) over
    one segment, with ``options.points`` outputs, is built once and mapped over
    the segments. Constraints: the shooting gaps; at every path point and every
    segment start (just after the jump) ``|u_b| <= u_max`` (CB steering rate,
    paper eq. 6), every arc and b's distance to every other agent ``>=
    safety_distance``; at ``t_final`` the station error (module docstring)
    ``<= tol`` and the heading on the CB manifold, ``|kappa_b - alpha*| <= tol``.
    Objective: the sum of squared jumps of ``alpha_b`` (from the system's own
    ``alpha_b``), i.e. the smoothest admissible schedule. Only ``alpha_b`` is
    free; the other agents keep their alphas. The schedule is checked by an
    independent `cbopt.simulate` run, segment by segment
    (`ShootingOptions.verify_method`).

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
    u_max : float
        Bound on ``|u_b|`` (rad per unit time).
    safety_distance : float
        Least admissible arc length and clearance of b (length unit).
    tol : float
        Admissible final station error.
    alpha_limits : (float, float), optional
        Bounds on the free alphas (rad); default ``alpha* -+ pi``.
    options : ShootingOptions, optional
        Discretisation, solver and check (default ``ShootingOptions()``).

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
    >>> res = steer_to_station(s, 4, station_state(st, (1.5, -0.3)), st, 3.0, u_max=2.5,
    ...                        safety_distance=0.2, options=ShootingOptions(segments=6))
    >>> res.success, bool(res.alpha[-1] == st.alpha), bool(res.open_loop_error > 0.1)
    (True, True, True)
    """
    opts = options or ShootingOptions()
    req = _Request.checked(
        system, label, initial_state, station, t_final, u_max, safety_distance, tol, alpha_limits
    )
    solver, evaluate = steering_nlp(
        GraphStructure.of(system.graph), req.b, opts.segments, opts.points, opts.method,
        opts.nlp_options(),
    )  # fmt: skip
    st, b = req.station, req.b
    pp = np.concatenate([system.p, [t_final, st.theta, st.rho_tilde, system.alpha[b], tol]])
    w0, guess, x_end = _initial_guess(system, st, req.x0, t_final, opts.segments)
    if x_end is not None:
        _check_station_clear(system, st, b, x_end, safety_distance * (1 + opts.backoff))
    t0 = _time.perf_counter()
    sol = solver(x0=w0, p=pp, **_bounds(req, opts))
    wall = _time.perf_counter() - t0
    w = np.asarray(sol["x"]).ravel()
    nlp = _Prediction.of(w, evaluate(w, pp), req, opts)
    runs = _verify(system, st.label, req.x0, nlp.alpha, nlp.segment_times, opts)
    stats = _nlp_stats(solver.stats(), wall, guess, nlp, opts, system.n)
    return _result(req, opts, nlp, runs, stats)


@dataclass(frozen=True)
class _Request:
    """A checked request of `steer_to_station`."""

    system: CBSystem
    station: BranchStation
    b: int
    x0: np.ndarray
    t_final: float
    u_max: float
    safety_distance: float
    tol: float
    alpha_limits: tuple[float, float]

    @classmethod
    def checked(cls, system, label, initial_state, station, t_final, u_max, d_safe, tol, limits):
        graph, n = system.graph, system.n
        st = (
            station
            if isinstance(station, BranchStation)
            else branch_station(system, label, station)
        )
        b = graph.index(label)
        x0 = np.asarray(initial_state, dtype=float).reshape(-1)
        if x0.shape != (3 * n,) or not np.all(np.isfinite(x0)):
            raise ParameterError(f"initial_state must be {3 * n} finite values")
        for name, v in (("t_final", t_final), ("u_max", u_max), ("safety_distance", d_safe),
                        ("tol", tol)):  # fmt: skip
            if not (math.isfinite(v) and v > 0):
                raise ParameterError(f"{name} must be finite and > 0, got {v!r}")
        lo, hi = limits if limits is not None else (st.alpha - np.pi, st.alpha + np.pi)
        if not lo <= st.alpha <= hi:
            raise ParameterError(
                f"alpha_limits {lo, hi} exclude the station's alpha {st.alpha:.6g}"
            )
        rho0 = shape_numeric(x0.reshape(n, 3), np.asarray(graph.targets))[2]
        if min(rho0.min(), clearance(x0.reshape(1, n, 3), b)[0]) < d_safe:
            raise ParameterError(f"the initial state is already within the safety distance "
                                 f"{d_safe:g} (arc or clearance)")  # fmt: skip
        return cls(system, st, b, x0, float(t_final), float(u_max), float(d_safe), float(tol),
                   (float(lo), float(hi)))  # fmt: skip


def _bounds(req: _Request, opts: ShootingOptions) -> dict:
    """Bounds on the NLP's variables and constraints (`steering_nlp`), backed off."""
    n, big_n, m = req.system.n, opts.segments, opts.points
    nw = 3 * n * (big_n + 1)
    lbw, ubw = np.full(nw + big_n, -np.inf), np.full(nw + big_n, np.inf)
    lbw[: 3 * n] = ubw[: 3 * n] = req.x0
    lbw[nw:], ubw[nw:] = req.alpha_limits
    lbw[-1] = ubw[-1] = req.station.alpha
    u_in = req.u_max * (1 - opts.backoff)
    d_in, e_in = req.safety_distance * (1 + opts.backoff), 1.0 - opts.backoff
    k_path = big_n * (m + 1)
    lbg = np.concatenate([np.zeros(3 * n * big_n),
                          np.tile(np.r_[-u_in, np.full(2 * n - 1, d_in)], k_path),
                          [-np.inf, -e_in]])  # fmt: skip
    ubg = np.concatenate([np.zeros(3 * n * big_n),
                          np.tile(np.r_[u_in, np.full(2 * n - 1, np.inf)], k_path),
                          [e_in**2, e_in]])  # fmt: skip
    return {"lbx": lbw, "ubx": ubw, "lbg": lbg, "ubg": ubg}


@dataclass(frozen=True)
class _Prediction:
    """The NLP's solution on its grid (`SteeringResult`'s ``predicted_*`` fields)."""

    segment_times: np.ndarray
    alpha: np.ndarray
    time: np.ndarray
    states: np.ndarray  # (K, n, 3)
    u: np.ndarray
    error: float
    final_node: np.ndarray
    max_gap: float
    min_rho: float
    min_clearance: float

    @classmethod
    def of(cls, w: np.ndarray, grid, req: _Request, opts: ShootingOptions) -> _Prediction:
        n, big_n, m, t_final = req.system.n, opts.segments, opts.points, req.t_final
        x_grid, path_grid, path_start, gaps, terminal = (np.asarray(v) for v in grid)
        nw = 3 * n * (big_n + 1)
        nodes = w[:nw].reshape(big_n + 1, 3 * n)
        seg_t = np.linspace(0.0, t_final, big_n + 1)
        pred_t = (seg_t[:-1, None] + np.arange(m + 1)[None, :] * (t_final / big_n / m)).ravel()
        pred_x = np.concatenate([nodes[:-1, None, :], x_grid.T.reshape(big_n, m, 3 * n)], axis=1)
        return cls(
            segment_times=seg_t,
            alpha=w[nw:].copy(),
            time=pred_t,
            states=pred_x.reshape(-1, n, 3),
            u=np.column_stack([path_start[0], path_grid[0].reshape(big_n, m)]).ravel(),
            error=req.tol * float(np.sqrt(max(terminal[0, 0], 0.0))),
            final_node=nodes[-1],
            max_gap=float(np.max(np.abs(gaps))),
            min_rho=float(min(path_grid[1 : 1 + n].min(), path_start[1 : 1 + n].min())),
            min_clearance=float(path_grid[1 + n :].min()),
        )


def _nlp_stats(ipopt: dict, wall: float, guess: str, nlp: _Prediction, opts, n: int) -> dict:
    m, v = opts.method, opts.verify_method
    return {
        "ipopt_status": ipopt["return_status"],
        "ipopt_success": bool(ipopt["success"]),
        "iterations": int(ipopt["iter_count"]),
        "solve_time": wall,
        "hessian": opts.hessian,
        "max_gap": nlp.max_gap,
        "initial_guess": guess,
        "nlp_integrator": {
            "method": m.name,
            "rtol": m.rtol,
            "atol": m.atol,
            "rk_steps": m.steps_per_interval,
        },
        "verify_integrator": {"method": v.name, "rtol": v.rtol, "atol": v.atol},
        "nlp_max_abs_u": float(np.max(np.abs(nlp.u))),
        "nlp_min_rho": nlp.min_rho,
        "nlp_min_clearance": nlp.min_clearance,
        "backoff": opts.backoff,
        "points": opts.points,
    }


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


def _verify(system, label, x0, alpha, seg_t, opts: ShootingOptions) -> tuple[Trajectory, ...]:
    runs, x = [], x0
    for a, t0, t1 in zip(alpha, seg_t[:-1], seg_t[1:], strict=True):
        sys_k = system.with_alpha({label: float(a)})
        t = np.linspace(t0, t1, opts.verify_points + 1)
        runs.append(simulate(sys_k, x, t, method=opts.verify_method))
        if runs[-1].status != "success":
            break
        x = runs[-1].final_state
    return tuple(runs)


def _open_loop_error(system, st, x0, t_final) -> float:
    traj = simulate(system.with_alpha({st.label: st.alpha}), x0, [0.0, t_final])
    if traj.status != "success":
        return math.inf
    return float(np.hypot(*station_error(st, traj.final_state)[:2]))


def _result(req: _Request, opts, nlp: _Prediction, runs, stats: dict) -> SteeringResult:
    """The schedule with the independent simulation's numbers, success and message."""
    st = req.station
    sim = simulated_samples(st, runs)
    complete = runs[-1].status == "success" and len(runs) == len(nlp.alpha)
    err = sim["error"][-1]
    values = {
        "max_abs_u": float(np.max(np.abs(sim["u"]))),
        "min_rho": float(sim["rho"].min()),
        "min_clearance": float(sim["clearance"].min()),
        "simulated_error": math.inf,
        "final_lag": math.nan,
        "final_mismatch": math.inf,
    }
    failed = [] if stats["ipopt_success"] else [f"IPOPT: {stats['ipopt_status']}"]
    if complete:
        values["simulated_error"] = float(np.hypot(err[0], err[1]))
        values["final_lag"] = float(station_lags(st, sim["states"][-1])[0])
        values["final_mismatch"] = float(np.max(np.abs(sim["states"][-1].ravel() - nlp.final_node)))
        checks = (
            (values["simulated_error"] <= req.tol, "final station error"),
            (abs(err[2]) <= req.tol, "heading on the CB manifold"),
            (values["max_abs_u"] <= req.u_max, "|u| bound"),
            (values["min_rho"] >= req.safety_distance, "arc safety distance"),
            (values["min_clearance"] >= req.safety_distance, "clearance"),
        )
        failed += [f"the simulation violates the {name}" for ok, name in checks if not ok]
    else:
        failed.append(f"verification run: {runs[-1].message}")
    message = "; ".join(failed) or (
        f"agent {st.label} reaches its station {math.degrees(st.lag):.1f} deg behind "
        f"agent {st.pursues} by t = {req.t_final:g}: simulated error "
        f"{values['simulated_error']:.2e}, max |u| {values['max_abs_u']:.4g} <= "
        f"{req.u_max:g}, min rho {values['min_rho']:.4g}, min clearance "
        f"{values['min_clearance']:.4g} >= {req.safety_distance:g}"
    )
    return SteeringResult(
        success=not failed,
        message=message,
        station=st,
        system=req.system,
        t_final=req.t_final,
        u_max=req.u_max,
        safety_distance=req.safety_distance,
        tol=req.tol,
        segment_times=nlp.segment_times,
        alpha=nlp.alpha,
        predicted_time=nlp.time,
        predicted_states=nlp.states,
        predicted_u=nlp.u,
        predicted_error=nlp.error,
        simulated=runs,
        open_loop_error=_open_loop_error(req.system, st, req.x0, req.t_final),
        stats=stats,
        **values,
    )
