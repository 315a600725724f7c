"""Results of steering a branch agent: `SteeringResult` (open loop) and `FeedbackResult`.

Both are frozen, with read-only arrays and read-only `stats`, and share cbopt's
result vocabulary (`success`, `message`, `stats`); ``as_dict`` gives the JSON form.
Conventions (station error, real time, radians) are those of `cbopt.steering`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from .._results import brief, freeze_arrays, plain, read_only
from ..graph import Label
from ..simulate import Trajectory
from ..system import CBSystem
from .stations import BranchStation, station_error

__all__ = ["FeedbackResult", "SteeringResult", "clearance", "simulated_samples"]


@dataclass(frozen=True, repr=False)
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
    stats : mapping
        IPOPT status, iterations, wall time, largest shooting gap, integrators,
        the NLP's own max ``|u_b|``, min rho and min clearance (read-only).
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
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stats", read_only(self.stats))
        freeze_arrays(self, "segment_times", "alpha", "predicted_time", "predicted_states")
        freeze_arrays(self, "predicted_u")

    def __repr__(self) -> str:
        return brief(
            "SteeringResult",
            label=self.label,
            success=self.success,
            simulated_error=self.simulated_error,
            message=self.message,
        )

    @property
    def label(self) -> Label:
        """The steered agent."""
        return self.station.label

    def simulated_samples(self) -> dict:
        """The independent run as arrays: time, states, u_b, rho, clearance, error.

        Segment boundaries appear twice (end of one run, start of the next).
        """
        return simulated_samples(self.station, self.simulated)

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
            stats=plain(self.stats),
        )
        return out


def simulated_samples(station: BranchStation, runs: Sequence[Trajectory]) -> dict:
    """Consecutive runs as arrays: time, states, u_b, rho, clearance, station error."""
    g = station.equilibrium.system.graph
    b = g.index(station.label)
    states = np.concatenate([t.states for t in runs])
    return {
        "time": np.concatenate([t.time for t in runs]),
        "states": states,
        "u": np.concatenate([t.controls[:, b] for t in runs]),
        "rho": np.concatenate([t.rho for t in runs]),
        "clearance": clearance(states, b),
        "error": station_error(station, states),
    }


def clearance(states: np.ndarray, b: int) -> np.ndarray:
    """Distance from agent b to its nearest other agent, states (K, n, 3) -> (K,)."""
    pos = states[..., :2]
    others = [j for j in range(states.shape[1]) if j != b]
    return np.linalg.norm(pos[:, others] - pos[:, b : b + 1], axis=-1).min(axis=1)


@dataclass(frozen=True, repr=False)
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
    stats : mapping
        Integrator settings, saturation, the closed loop's largest ``|u_b|``
        (read-only).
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
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stats", read_only(self.stats))
        freeze_arrays(self, *(f.name for f in dataclasses.fields(self)))

    def __repr__(self) -> str:
        return brief(
            "FeedbackResult",
            label=self.station.label,
            design=self.design,
            success=self.success,
            final_error=self.final_error,
            message=self.message,
        )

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
            stats=plain(self.stats),
        )
        return out
