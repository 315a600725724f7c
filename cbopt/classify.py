"""Outcome classification of a simulated run, on scale-free shape variables.

Expanding spirals converge in the rescaled time tau (paper eq. 12), which grows
only like log t, so a real-time run alone cannot settle them (Fig 2c's slowest
shape mode decays at 0.384 per unit tau, i.e. like t^-0.26 since tau ~ ln(t) / 1.5;
docs: theory, 'Slow convergence in real time'). Once a run is on the CB manifold, the
classifier therefore continues it in rescaled time with the similarity-coordinate
model (`CBModel.similarity_dynamics`, closure by construction), and decides on
the continued shape: ``(cos theta, sin theta, rho_tilde)`` of every arc.

Kinds: ``rectilinear``, ``circling``, ``pure_shape`` (shape-preserving spiral,
growing or shrinking), ``periodic``, ``collision``, ``undetermined``.

Horizon
-------
The first continuation lasts ``tau_horizon``. If the shape has not settled by
then, the classifier looks up the component's linearly stable equilibria
(`cbopt.equilibria`, `cbopt.stability`: exact Jacobians of Functions built once
per graph structure) and takes the one nearest the run's end as the candidate it
converges to. The next horizon is the rescaled time that candidate's slowest
decay rate ``r`` (minus its largest non-neutral real part) needs to bring the
deviation ``d`` below the settling tolerance, ``(4/3) ln(10 d / shape_tol) / r``
(the drift is measured over the last quarter), at least ``tau_horizon`` and at
most what is left of ``tau_cap``. ``numbers`` then holds ``slowest_rate_tau``,
``candidate`` and ``tau_horizon_cap_hit`` (True when the cap cut the horizon
short).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ._results import plain, read_only
from ._shape_numeric import shape_controls_numeric
from ._tau_run import Continuation, Run
from .angles import wrap
from .equilibria import equilibria
from .initial import state_from_similarity
from .simulate import IntegratorMethod, Trajectory, simulate
from .stability import stability

__all__ = [
    "CANDIDATE_AGENTS",
    "CONTINUATION_METHOD",
    "KINDS",
    "Outcome",
    "before_continuation",
    "classify",
    "decide",
    "final_shape",
]

KINDS = ("rectilinear", "circling", "pure_shape", "periodic", "collision", "undetermined")


CONTINUATION_METHOD = IntegratorMethod(
    "cvodes", rtol=1e-10, atol=1e-12, max_num_steps=5_000, steps_per_interval=1, multistep="adams"
)
"""How `classify` continues a run in rescaled time (CVODES, tolerances tighter than a run's)."""


@dataclass(frozen=True)
class Outcome:
    """What a run does, with the numbers behind the verdict.

    Attributes
    ----------
    kind : str
        One of `KINDS`.
    message : str
        One sentence a person can read.
    numbers : mapping
        ``manifold_error`` (max ``|kappa - alpha|`` at the end of the run, rad),
        ``shape_drift`` (max change of the shape over the last quarter of the
        continuation), ``lambda_dot`` (d ln rho_ref / d tau = d rho_ref / dt),
        ``heading_spread`` (max ``|x_i - x_ref|`` of unit velocities),
        ``turn_rate_tau`` (reference arc's turn rate in tau), ``tau_horizon``
        (rescaled time continued in all), ``tau_horizon_cap_hit``; when the horizon
        was adapted ``slowest_rate_tau`` and ``candidate`` (module docstring);
        for periodic runs ``period_tau``, ``period_spread``, ``amplitude``;
        for collisions ``time`` / ``tau`` and ``agents``. Read-only.
    """

    kind: str
    message: str
    numbers: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "numbers", read_only(self.numbers))

    @property
    def success(self) -> bool:
        """Whether the run was classified (any kind but ``undetermined``)."""
        return self.kind != "undetermined"

    @property
    def stats(self) -> Mapping:
        """The numbers behind the verdict (`numbers`, read-only)."""
        return self.numbers

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {"kind": self.kind, "message": self.message, "numbers": plain(self.numbers)}


def classify(
    traj: Trajectory,
    *,
    tau_horizon: float = 200.0,
    max_extensions: int = 2,
    tau_cap: float = 20_000.0,
    manifold_tol: float = 1e-4,
    shape_tol: float = 1e-6,
    rate_tol: float = 1e-6,
    periodic_tol: float = 2e-3,
    method: IntegratorMethod = CONTINUATION_METHOD,
) -> Outcome:
    """Classify a run (see the module docstring).

    Parameters
    ----------
    traj : Trajectory
        A run from `cbopt.simulate`.
    tau_horizon : float
        Rescaled time of the first continuation, and the least of every extension.
    max_extensions : int
        How many more horizons to try when the shape neither settles nor recurs;
        each is adapted to the slowest rate of the equilibrium the run converges to.
    tau_cap : float
        Most rescaled time continued in all.
    manifold_tol : float
        Max ``|kappa - alpha|`` (rad) at the run's end to continue on the manifold.
    shape_tol : float
        A shape that changes less than this over the last quarter is settled.
    rate_tol : float
        ``|lambda_dot|`` and heading spread below this count as zero.
    periodic_tol : float
        Relative spread of return times and return states of a periodic orbit.
    method : IntegratorMethod
        How the continuation in rescaled time is integrated (CVODES only).

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system, manifold_state, simulate
    >>> s = cb_system("1>2,2>1", alpha=[np.pi / 3, 2 * np.pi / 3])
    >>> traj = simulate(s, manifold_state(s, seed=0), np.linspace(0, 20, 201))
    >>> classify(traj).kind
    'circling'
    """
    end = final_shape(traj)
    numbers, early = before_continuation(traj, end, manifold_tol)
    if early is not None:
        return early
    continuation = Continuation(traj, method, end)
    w = continuation.start
    horizon, done = min(tau_horizon, tau_cap), 0.0
    numbers["tau_horizon_cap_hit"] = False
    for extension in range(max_extensions + 1):
        run = continuation.run(w, horizon)
        done += horizon
        numbers["tau_horizon"] = done
        if run.collided:
            return _collision_ahead(continuation, run, numbers)
        verdict = decide(run, numbers, shape_tol, rate_tol, periodic_tol)
        if verdict is not None:
            return verdict
        w = run.w[-1]
        if extension == max_extensions:
            break
        need = _needed_horizon(continuation, run, shape_tol, numbers)
        horizon = min(max(tau_horizon, need), tau_cap - done)
        if need > tau_cap - done:
            numbers["tau_horizon_cap_hit"] = True
        if horizon <= 0.0:
            break
    return _unsettled(numbers, tau_cap)


def final_shape(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """kappa and rho (each (n,)) of the run's last sample (not of every sample: memory)."""
    if traj.status != "success":
        return np.zeros(0), np.zeros(0)
    system = traj.system
    kappa, _, rho, _ = shape_controls_numeric(
        traj.states[-1:], np.asarray(traj.graph.targets), system.alpha, system.mu
    )
    return kappa[0], rho[0]


def before_continuation(
    traj: Trajectory, end: tuple[np.ndarray, np.ndarray], manifold_tol: float
) -> tuple[dict, Outcome | None]:
    """The numbers so far, and the outcome if the run decides it without continuing."""
    if traj.status == "collision":
        c = traj.collision
        numbers = {"time": c.time, "agents": list(c.agents), "distance": c.distance}
        return numbers, Outcome("collision", traj.message, numbers)
    if traj.status != "success":
        return {}, Outcome("undetermined", f"the run did not finish: {traj.message}", {})
    alpha = np.asarray(traj.system.alpha)
    manifold_error = float(np.max(np.abs(wrap(end[0] - alpha))))
    numbers: dict = {"manifold_error": manifold_error}
    if manifold_error > manifold_tol:
        message = (
            f"not on the CB manifold by t = {traj.t_final:g} (|kappa - alpha| = "
            f"{manifold_error:.2g}); simulate longer"
        )
        return numbers, Outcome("undetermined", message, numbers)
    return numbers, None


def _collision_ahead(continuation: Continuation, run: Run, numbers: dict) -> Outcome:
    """The outcome of a continuation stopped by a (real or relative) collision."""
    if run.real_collision:
        numbers.update({"tau": run.tau_collision, "agents": list(run.agents)})
        return Outcome(
            "collision",
            f"collision ahead: agent {run.agents[0]} reaches agent {run.agents[1]} "
            f"in rescaled time (after the simulated run)",
            numbers,
        )
    ahead = _real_time_check(continuation, run)
    if ahead is not None:
        return Outcome(ahead.kind, ahead.message, {**numbers, **ahead.numbers})
    rt, log_rho = continuation.lengths(run.w[-1:])
    closest = float(np.exp(log_rho.min()))
    numbers.update(
        {
            "tau": run.tau_collision,
            "agents": list(run.agents),
            "rho_tilde": float(rt.min()),
            "distance": closest,
        }
    )
    return Outcome(
        "undetermined",
        f"agent {run.agents[0]} closes on agent {run.agents[1]} relative to the "
        f"reference arc (rho_tilde {rt.min():.2g} at tau + {run.tau_collision:.3g}) "
        f"without reaching it in real time (distance {closest:.3g}): "
        "no pure-shape equilibrium for this arc",
        numbers,
    )


def _unsettled(numbers: dict, tau_cap: float) -> Outcome:
    """The outcome when no horizon settled the shape."""
    slow = ""
    if "candidate" in numbers:
        slow = (
            f"; it approaches the {numbers['candidate']} equilibrium, whose slowest mode "
            f"decays at {numbers['slowest_rate_tau']:.3g} per unit tau"
            + (f" (capped at tau_cap = {tau_cap:g})" if numbers["tau_horizon_cap_hit"] else "")
        )
    return Outcome(
        "undetermined",
        f"the shape neither settles nor recurs within tau = {numbers['tau_horizon']:g}" + slow,
        numbers,
    )


def _real_time_check(continuation: Continuation, run: Run) -> Outcome | None:
    """Hand a shape-space near-singularity back to real time.

    When an arc vanishes relative to the reference (rho_tilde < 1e-5) the
    rescaled-time flow turns stiff; in real time it is not, unless the arc
    really closes. Simulate from the last state for 20 times the shortest
    real arc length and report a collision if one happens.
    """
    y = run.w[-1]
    _, log_rho = continuation.lengths(y[None, :])
    closest = float(np.exp(log_rho.min()))
    if closest > 1e3 * np.exp(continuation.log_dc):
        return None
    nf = continuation.nf
    state = state_from_similarity(continuation.system, y[: 2 * nf], y[2 * nf :])
    horizon = min(20.0 * closest, 2000.0)
    traj = simulate(
        continuation.system,
        state,
        np.linspace(0.0, horizon, 401),
        collision_distance=float(np.exp(continuation.log_dc)),
    )
    if traj.status != "collision":
        return None
    c = traj.collision
    return Outcome(
        "collision",
        f"collision ahead: agent {c.agents[0]} reaches agent {c.agents[1]} after the "
        f"simulated run (rescaled time tau + {run.tau_collision:.3g}, then "
        f"{c.time:.4g} more time units)",
        {"tau": run.tau_collision, "agents": list(c.agents), "extra_time": c.time},
    )


CANDIDATE_AGENTS = 1000
"""Largest formation whose equilibria are looked up to adapt the horizon (dense spectra)."""


def _needed_horizon(continuation: Continuation, run: Run, shape_tol: float, numbers: dict):
    """Rescaled time the candidate equilibria need to settle (0: no candidate).

    Per component that has not settled: the nearest linearly stable
    equilibrium the run moved towards over `run`; the time its slowest mode
    needs to shrink the deviation below `shape_tol` over a last quarter (module
    docstring). Records ``candidate`` and ``slowest_rate_tau`` in `numbers`.
    Formations of more than `CANDIDATE_AGENTS` agents get no candidate.
    """
    system = continuation.system
    n = system.n
    if n > CANDIDATE_AGENTS:
        return 0.0
    need, best = 0.0, None
    for comp in system.graph.components:
        idx = np.asarray(comp.agents)
        cols = np.concatenate([idx, n + idx, 2 * n + idx])
        if run.drift(cols) < shape_tol:
            continue  # settled
        c = _nearest_stable(continuation.candidates, system, comp, run.first[cols], run.last[cols])
        if c is None:
            return 0.0
        d = c.distance(run.last[cols])
        need = max(need, 4.0 / 3.0 * math.log(max(10.0 * d / shape_tol, 1.0)) / c.rate)
        best = c if best is None or c.rate < best.rate else best
    if best is not None:
        numbers["candidate"] = best.name
        numbers["slowest_rate_tau"] = best.rate
    return need


@dataclass(frozen=True)
class _Candidate:
    """An equilibrium of one component, in the run's feature layout."""

    name: str
    agents: tuple  # the component's agent indices in the full system
    cos: np.ndarray
    sin: np.ndarray
    rho_tilde: np.ndarray | None  # None: rectilinear (the side lengths are a continuum)
    rate: float  # slowest decay rate, -max_real (1 / tau); nan until looked up

    def distance(self, f: np.ndarray) -> float:
        """Max-norm distance of features ``[cos; sin; rho_tilde]`` (component's arcs)."""
        m = self.cos.size
        d = max(np.max(np.abs(f[:m] - self.cos)), np.max(np.abs(f[m : 2 * m] - self.sin)))
        if self.rho_tilde is not None:
            d = max(d, np.max(np.abs(f[2 * m :] - self.rho_tilde)))
        return float(d)


def _nearest_stable(cache: dict, system, comp, first, last) -> _Candidate | None:
    """The nearest linearly stable equilibrium of `comp` the run moved towards, or None.

    Equilibria are tried nearest first and each one's stability (exact
    Jacobians, a dense spectrum) is looked up once, when first reached.
    """
    if "all" not in cache:
        cache["all"] = [e for e in equilibria(system) if e.exists]
    agents = tuple(comp.agents)
    near = []
    for e in cache["all"]:
        if (
            e.details.get("same_as_circling")
            or tuple(system.graph.components[e.component].agents) != agents
        ):
            continue
        c = _candidate(e, system)
        d = c.distance(last)
        if d < c.distance(first):  # moving towards it
            near.append((d, len(near), e, c))
    for _, _, e, c in sorted(near, key=lambda x: x[:2]):
        key = (e.component, e.kind, e.k)
        if key not in cache:
            rep = stability(e)
            cache[key] = -rep.max_real if rep.verdict == "stable" else None
        if cache[key] is not None:
            return dataclasses.replace(c, rate=cache[key])
    return None


def _candidate(e, system) -> _Candidate:
    name = e.kind + (f" k={e.k}" if e.kind == "pure_shape" else "")
    if len(system.graph.components) > 1:
        name += f" (component {e.component})"
    rt = None if e.kind == "rectilinear" else np.asarray(e.rho_tilde, dtype=float)
    theta = np.asarray(e.theta, dtype=float)
    agents = tuple(system.graph.components[e.component].agents)
    return _Candidate(name, agents, np.cos(theta), np.sin(theta), rt, math.nan)


def decide(
    run: Run, numbers: dict, shape_tol: float, rate_tol: float, periodic_tol: float
) -> Outcome | None:
    """The outcome of one continuation horizon `run`, or None if it settles nothing yet.

    Records ``shape_drift``, ``lambda_dot``, ``heading_spread`` and
    ``turn_rate_tau`` in `numbers` (and the periodicity numbers of a periodic
    run); the tolerances are `classify`'s.
    """
    drift = run.drift()
    numbers.update(
        {
            "shape_drift": drift,
            "lambda_dot": run.lambda_dot,
            "heading_spread": run.heading_spread,
            "turn_rate_tau": run.omega,
        }
    )
    if drift < shape_tol:
        if abs(run.lambda_dot) < rate_tol:
            if run.heading_spread < rate_tol:
                return Outcome(
                    "rectilinear",
                    "rectilinear relative equilibrium: all headings aligned, shape fixed",
                    numbers,
                )
            return Outcome(
                "circling",
                "circling relative equilibrium: every agent on one "
                f"circle, turning at {run.omega:+.4g} rad per unit tau",
                numbers,
            )
        sense = "expanding" if run.lambda_dot > 0 else "contracting"
        return Outcome(
            "pure_shape",
            f"shape-preserving {sense} spiral: d rho_ref/dt = {run.lambda_dot:+.4g}",
            numbers,
        )
    periodic = _periodicity(run, periodic_tol)
    if periodic is not None:
        numbers.update(periodic)
        return Outcome(
            "periodic", f"periodic shape with tau-period {periodic['period_tau']:.6g}", numbers
        )
    return None


def _periodicity(run: Run, tol: float) -> dict | None:
    """Return-map test on the last half: consistent periods and return states.

    The feature with the largest range over the last half is followed through
    its mean level (half-way between its extremes); at each upward crossing the
    whole feature row is interpolated linearly. Read chunk by chunk, keeping the
    crossing times and the column-wise extremes of the crossing rows.
    """
    lo, hi = run.half
    ranges = hi - lo
    j = int(np.argmax(ranges))
    amplitude = float(ranges[j])
    if amplitude < 1e-6:
        return None
    level = 0.5 * (hi[j] + lo[j])
    times, rows, prev = [], [], None
    for th, f in run.half_chunks():
        if prev is not None:  # the crossing between two chunks (two rows, not a chunk's copy)
            pair = np.append(prev[0], th[:1]), np.vstack([prev[1], f[:1]])
            _crossings(*pair, j, level, times, rows)
        _crossings(th, f, j, level, times, rows)
        prev = (th[-1:], f[-1:])
    low = np.min([r.min(axis=0) for r in rows], axis=0) if rows else None
    high = np.max([r.max(axis=0) for r in rows], axis=0) if rows else None
    times = np.concatenate(times) if times else np.zeros(0)
    if times.size < 4:
        return None
    periods = np.diff(times)
    period = float(np.mean(periods))
    period_spread = float(np.ptp(periods) / period)
    state_spread = float(np.max(high - low) / max(amplitude, 1e-12))
    if period_spread > tol or state_spread > 10 * tol:
        return None
    return {
        "period_tau": period,
        "period_spread": period_spread,
        "return_spread": state_spread,
        "amplitude": amplitude,
        "returns": int(times.size),
    }


def _crossings(th: np.ndarray, f: np.ndarray, j: int, level: float, times: list, rows: list):
    """Upward crossings of feature `j` through `level` in samples ``(th, f)``.

    Appends their times and their feature rows (linearly interpolated) to
    `times` and `rows`.
    """
    y = f[:, j] - level
    up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    if not up.size:
        return
    s = -y[up] / (y[up + 1] - y[up])
    times.append(th[up] + s * (th[up + 1] - th[up]))
    rows.append(f[up] + s[:, None] * (f[up + 1] - f[up]))
