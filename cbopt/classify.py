"""Outcome classification of a simulated run, on scale-free shape variables.

Expanding spirals converge in the rescaled time tau (paper eq. 12), which grows
only like log t, so a real-time run alone cannot settle them (ERRATA: Fig 2c's
deviation decays like t^-0.26). Once a run is on the CB manifold, the
classifier therefore continues it in rescaled time with the similarity-coordinate
model (`CBModel.similarity_dynamics`, closure by construction), and decides on
the continued shape: ``(cos theta, sin theta, rho_tilde)`` of every arc.

Kinds: ``rectilinear``, ``circling``, ``pure_shape`` (shape-preserving spiral,
growing or shrinking), ``periodic``, ``collision``, ``undetermined``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .angles import wrap
from .models import GraphStructure, model_for
from .simulate import IntegratorMethod, Trajectory, call_integrator, integrator_for

KINDS = ("rectilinear", "circling", "pure_shape", "periodic", "collision", "undetermined")


@dataclass(frozen=True)
class Outcome:
    """What a run does, with the numbers behind the verdict.

    Attributes
    ----------
    kind : str
        One of `KINDS`.
    message : str
        One sentence a person can read.
    numbers : dict
        ``manifold_error`` (max |kappa - alpha| at the end of the run, rad),
        ``shape_drift`` (max change of the shape over the last quarter of the
        continuation), ``lambda_dot`` (d ln rho_ref / d tau = d rho_ref / dt),
        ``heading_spread`` (max |x_i - x_ref| of unit velocities),
        ``turn_rate_tau`` (reference arc's turn rate in tau), ``tau_horizon``,
        and for periodic runs ``period_tau``, ``period_spread``, ``amplitude``;
        for collisions ``time`` / ``tau`` and ``agents``.
    """

    kind: str
    message: str
    numbers: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return {"kind": self.kind, "message": self.message, "numbers": dict(self.numbers)}


def classify(
    traj: Trajectory,
    *,
    tau_horizon: float = 200.0,
    max_extensions: int = 2,
    manifold_tol: float = 1e-4,
    shape_tol: float = 1e-6,
    rate_tol: float = 1e-6,
    periodic_tol: float = 2e-3,
) -> Outcome:
    """Classify a run (see the module docstring).

    Parameters
    ----------
    traj : Trajectory
        A run from `cbopt.simulate`.
    tau_horizon : float
        Rescaled time to continue for, per extension.
    max_extensions : int
        How many more horizons to try when the shape neither settles nor recurs.
    manifold_tol : float
        Max |kappa - alpha| (rad) at the run's end to continue on the manifold.
    shape_tol : float
        A shape that changes less than this over the last quarter is settled.
    rate_tol : float
        |lambda_dot| and heading spread below this count as zero.
    periodic_tol : float
        Relative spread of return times and return states of a periodic orbit.

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system, manifold_state, simulate
    >>> s = cb_system("1>2,2>1", alpha=[np.pi / 3, 2 * np.pi / 3])
    >>> traj = simulate(s, manifold_state(s, seed=0), np.linspace(0, 20, 201))
    >>> classify(traj).kind
    'circling'
    """
    if traj.status == "collision":
        c = traj.collision
        return Outcome(
            "collision",
            traj.message,
            {"time": c.time, "agents": list(c.agents), "distance": c.distance},
        )
    if traj.status != "success":
        return Outcome("undetermined", f"the run did not finish: {traj.message}", {})
    system = traj.system
    alpha = np.asarray(system.alpha)
    manifold_error = float(np.max(np.abs(wrap(traj.kappa[-1] - alpha))))
    numbers: dict = {"manifold_error": manifold_error}
    if manifold_error > manifold_tol:
        return Outcome(
            "undetermined",
            f"not on the CB manifold by t = {traj.t_final:g} (|kappa - alpha| = "
            f"{manifold_error:.2g}); simulate longer",
            numbers,
        )
    continuation = _Continuation(traj)
    w = continuation.start
    for extension in range(max_extensions + 1):
        run = continuation.run(w, tau_horizon)
        numbers["tau_horizon"] = tau_horizon * (extension + 1)
        if run.collided:
            numbers.update({"tau": run.tau_collision, "agents": run.agents})
            return Outcome(
                "collision",
                f"collision ahead: agent {run.agents[0]} reaches agent {run.agents[1]} "
                f"in rescaled time (after the simulated run)",
                numbers,
            )
        verdict = _decide(run, numbers, shape_tol, rate_tol, periodic_tol)
        if verdict is not None:
            return verdict
        w = run.w[-1]
    return Outcome(
        "undetermined",
        f"the shape neither settles nor recurs within tau = {numbers['tau_horizon']:g}",
        numbers,
    )


@dataclass(frozen=True)
class _Run:
    tau: np.ndarray
    w: np.ndarray  # (K, 2 nf)
    features: np.ndarray  # (K, 3n)
    lambda_dot: float
    omega: float
    heading_spread: float
    collided: bool = False
    tau_collision: float = 0.0
    agents: tuple = ()


class _Continuation:
    """Rescaled-time continuation of a run in similarity coordinates."""

    def __init__(self, traj: Trajectory) -> None:
        self.system = traj.system
        self.structure = GraphStructure.of(traj.graph)
        self.model = model_for(traj.graph)
        n = self.system.n
        self.samples = int(min(20_000, max(2_000, 2e6 / n)))
        self.method = IntegratorMethod("cvodes", 1e-10, 1e-12, 200_000, 1)
        w0 = np.asarray(self.model.similarity_from_full(traj.final_state))
        self.start = w0.reshape(-1, order="F")
        self.alpha = np.asarray(self.system.alpha)

    def _integrate(self, w0: np.ndarray, horizon: float, k: int) -> np.ndarray:
        grid = tuple(np.linspace(0.0, 1.0, k + 1)[1:].tolist())
        f = integrator_for(self.structure, "similarity", self.method, grid)
        out = call_integrator(f, w0, np.append(self.alpha, horizon), k)
        return np.vstack([w0, out])

    def run(self, w0: np.ndarray, horizon: float) -> _Run:
        k = self.samples
        try:
            w = self._integrate(w0, horizon, k)
            if not np.all(np.isfinite(w)):
                raise RuntimeError("non-finite")
        except RuntimeError:
            return self._collision(w0, horizon)
        tau = np.linspace(0.0, horizon, k + 1)
        return self._summarise(tau, w)

    def _shape(self, w: np.ndarray):
        nf = self.structure.free.size
        f = self.model.similarity_shape.map(w.shape[0])
        wm = w.reshape(w.shape[0], nf, 2).transpose(2, 1, 0).reshape(2, -1, order="F")
        theta, rt, heading = f(wm, np.tile(self.alpha[:, None], w.shape[0]))
        return np.asarray(theta).T, np.asarray(rt).T, np.asarray(heading)

    def _summarise(self, tau: np.ndarray, w: np.ndarray) -> _Run:
        theta, rt, _ = self._shape(w)
        features = np.hstack([np.cos(theta), np.sin(theta), rt])
        nf = self.structure.free.size
        _, lam, om = self.model.similarity_dynamics(w[-1].reshape(2, nf, order="F"), self.alpha)
        _, _, heading = self.model.similarity_shape(w[-1].reshape(2, nf, order="F"), self.alpha)
        heading = np.asarray(heading)
        refs = list(self.structure.references)
        comp = np.asarray(self.structure.component)
        spread = float(np.max(np.linalg.norm(heading - heading[:, refs][:, comp], axis=0)))
        lam_arr, om_arr = np.asarray(lam).ravel(), np.asarray(om).ravel()
        return _Run(
            tau,
            w,
            features,
            float(np.max(np.abs(lam_arr)) * np.sign(lam_arr[0])),
            float(om_arr[0]),
            spread,
        )

    def _collision(self, w0: np.ndarray, horizon: float) -> _Run:
        """Locate the first failing chunk: a collision in shape space (or a failure)."""
        chunks, w, tau0 = 50, w0, 0.0
        for _ in range(chunks):
            try:
                seg = self._integrate(w, horizon / chunks, 200)
                if not np.all(np.isfinite(seg)):
                    raise RuntimeError("non-finite")
            except RuntimeError:
                break
            w, tau0 = seg[-1], tau0 + horizon / chunks
        _, rt, _ = self._shape(w[None, :])
        arc = int(np.argmin(rt[0]))
        g = self.system.graph
        agents = (g.label(arc), g.label(g.targets[arc]))
        return _Run(
            np.array([tau0]), w[None, :], np.zeros((1, 1)), 0.0, 0.0, 0.0, True, tau0, agents
        )


def _decide(run: _Run, numbers: dict, shape_tol: float, rate_tol: float, periodic_tol: float):
    f = run.features
    k = len(run.tau)
    last = f[int(0.75 * k) :]
    drift = float(np.max(np.abs(last - f[-1])))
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
    periodic = _periodicity(run.tau, f, periodic_tol)
    if periodic is not None:
        numbers.update(periodic)
        return Outcome(
            "periodic", f"periodic shape with tau-period {periodic['period_tau']:.6g}", numbers
        )
    return None


def _periodicity(tau: np.ndarray, f: np.ndarray, tol: float) -> dict | None:
    """Return-map test on the last half: consistent periods and return states."""
    half = f[len(f) // 2 :]
    th = tau[len(f) // 2 :]
    ranges = np.ptp(half, axis=0)
    j = int(np.argmax(ranges))
    amplitude = float(ranges[j])
    if amplitude < 1e-6:
        return None
    y = half[:, j] - 0.5 * (half[:, j].max() + half[:, j].min())
    up = np.nonzero((y[:-1] < 0) & (y[1:] >= 0))[0]
    if up.size < 4:
        return None
    s = -y[up] / (y[up + 1] - y[up])
    times = th[up] + s * (th[up + 1] - th[up])
    states = half[up] + s[:, None] * (half[up + 1] - half[up])
    periods = np.diff(times)
    period = float(np.mean(periods))
    period_spread = float(np.ptp(periods) / period)
    state_spread = float(np.max(np.ptp(states, axis=0)) / max(amplitude, 1e-12))
    if period_spread > tol or state_spread > 10 * tol:
        return None
    return {
        "period_tau": period,
        "period_spread": period_spread,
        "return_spread": state_spread,
        "amplitude": amplitude,
        "returns": int(up.size),
    }
