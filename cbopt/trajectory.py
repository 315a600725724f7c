"""Results of simulations: `Trajectory` (one run), `Collision` (where it stopped), `BatchResult`.

Arrays follow the layout of `cbopt.models` (agent i's state is x, y, heading phi;
world frame; real time). Shape variables and controls are computed from the
states on first access.
"""

from __future__ import annotations

import functools
from collections import Counter
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ._results import brief, freeze_arrays, graph_text, read_only
from ._shape_numeric import shape_controls_numeric
from .errors import SimulationError
from .graph import Label, PursuitGraph
from .system import CBSystem

__all__ = [
    "BatchResult",
    "Collision",
    "Trajectory",
]


@dataclass(frozen=True)
class Collision:
    """Where a run stopped: arc ``pursuer -> target`` reached the collision distance.

    Attributes
    ----------
    time : float
        Collision time (real time).
    agents : tuple of Label
        ``(pursuer, target)`` labels of the arc.
    distance : float
        The arc length at that time (the collision distance).
    """

    time: float
    agents: tuple[Label, Label]
    distance: float

    def as_dict(self) -> dict:
        """JSON-ready form ``{"time", "agents", "distance"}``."""
        return {"time": self.time, "agents": list(self.agents), "distance": self.distance}


@dataclass(frozen=True, repr=False)
class Trajectory:
    """A simulated run of one `CBSystem` (arrays and `stats` are read-only).

    Attributes
    ----------
    system : CBSystem
        What was simulated.
    time : ndarray, shape (K,)
        Sample times (real time). Ends at the collision time if one occurred.
    states : ndarray, shape (K, n, 3)
        Position x, position y and heading phi (radians, unwrapped) per agent.
    status : str
        ``"success"``, ``"collision"`` or ``"failed"`` (integrator failure).
    message : str
        Human-readable summary of how the run ended.
    collision : Collision or None
        Set when status is ``"collision"``.
    stats : mapping
        Integrator choice, tolerances, number of refinements (read-only).

    The shape variables `kappa`, `theta`, `rho` and the steering `controls`
    are computed from `states` on first access (then kept).
    """

    system: CBSystem
    time: np.ndarray
    states: np.ndarray
    status: str
    message: str
    collision: Collision | None = None
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stats", read_only(self.stats))
        freeze_arrays(self, "time", "states")

    @property
    def success(self) -> bool:
        """Whether the run reached its last time (no collision, no integrator failure)."""
        return self.status == "success"

    def __repr__(self) -> str:
        return brief(
            "Trajectory",
            graph=graph_text(self.graph),
            status=self.status,
            samples=len(self.time),
            t_final=self.t_final,
            message=self.message,
        )

    @functools.cached_property
    def _shape_controls(self) -> tuple[np.ndarray, ...]:
        out = shape_controls_numeric(
            self.states, np.asarray(self.graph.targets), self.system.alpha, self.system.mu
        )
        for a in out:
            a.setflags(write=False)
        return out

    @property
    def kappa(self) -> np.ndarray:
        """Angle from each pursuer's heading to its line of sight, (K, n), in (-pi, pi]."""
        return self._shape_controls[0]

    @property
    def theta(self) -> np.ndarray:
        """Angle from the target's heading to the reversed line of sight, (K, n), in (-pi, pi]."""
        return self._shape_controls[1]

    @property
    def rho(self) -> np.ndarray:
        """Arc lengths, (K, n), named by the pursuer."""
        return self._shape_controls[2]

    @property
    def controls(self) -> np.ndarray:
        """CB steering u (rad per unit time), (K, n)."""
        return self._shape_controls[3]

    @property
    def graph(self) -> PursuitGraph:
        """The pursuit graph."""
        return self.system.graph

    @property
    def positions(self) -> np.ndarray:
        """Positions, shape (K, n, 2)."""
        return self.states[..., :2]

    @property
    def t_final(self) -> float:
        """Last sample time."""
        return float(self.time[-1])

    @property
    def final_state(self) -> np.ndarray:
        """Flat full state (3n,) at the last sample."""
        return self.states[-1].reshape(-1).copy()

    def window(self, t0: float, t1: float) -> Trajectory:
        """The samples with ``t0 <= time <= t1`` as a new Trajectory (same run).

        A window that ends before the run's collision is a success (the
        collision lies outside it); its message says so.
        """
        keep = (self.time >= t0) & (self.time <= t1)
        if keep.sum() < 2:
            raise SimulationError(f"fewer than 2 samples in [{t0:g}, {t1:g}]")
        time, states = self.time[keep], self.states[keep]
        status, message, collision = self.status, self.message, self.collision
        if self.collision is not None and self.collision.time > time[-1]:
            status, collision = "success", None
            message = (
                f"samples t = {time[0]:.6g} to {time[-1]:.6g} (the run collides later, at "
                f"t = {self.collision.time:.6g})"
            )
        return Trajectory(
            system=self.system,
            time=time,
            states=states,
            status=status,
            message=message,
            collision=collision,
            stats=self.stats,
        )

    def agent(self, label: Label) -> np.ndarray:
        """Samples (K, 3) of one agent: x, y, phi."""
        return self.states[:, self.graph.index(label), :]


@dataclass(frozen=True, repr=False)
class BatchResult:
    """The runs of `simulate_batch` (arrays and mappings are read-only).

    Attributes
    ----------
    system : CBSystem
        The system every case shares (its graph; per-case parameters below).
    alpha, mu : ndarray, shape (C, n)
        Bearing angles (radians) and gains of every case.
    time : ndarray, shape (K,)
        Output times (real time).
    states : ndarray, shape (C, K, n, 3)
        Position x, position y and heading (radians, unwrapped) of every agent
        of every case; after a case's collision its rows repeat the state at the
        collision (see `end_time`).
    status : tuple of str
        Per case: ``"success"``, ``"collision"`` or ``"failed"``.
    end_time : ndarray, shape (C,)
        Time each case ended (``time[-1]`` unless it collided or failed).
    runs : mapping
        Case index -> `Trajectory` for the cases finished on their own (they came
        close to a collision), from the time they left the stack, with the
        collision details.
    stats : mapping
        Stacked runs, cases re-run, integrator settings, workers.
    """

    system: CBSystem
    alpha: np.ndarray
    mu: np.ndarray
    time: np.ndarray
    states: np.ndarray
    status: tuple[str, ...]
    end_time: np.ndarray
    runs: Mapping = field(default_factory=dict)
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "runs", MappingProxyType(dict(self.runs)))
        object.__setattr__(self, "stats", read_only(self.stats))
        freeze_arrays(self, "alpha", "mu", "time", "states", "end_time")

    @property
    def graph(self) -> PursuitGraph:
        """The graph every case shares."""
        return self.system.graph

    @property
    def success(self) -> bool:
        """Whether every case reached the last time (no collision, no failure)."""
        return all(s == "success" for s in self.status)

    @property
    def message(self) -> str:
        """How the cases ended, counted."""
        counts = Counter(self.status)
        parts = [f"{counts[k]} {k}" for k in ("success", "collision", "failed") if counts[k]]
        return f"{len(self.status)} cases to t = {self.time[-1]:.6g}: {', '.join(parts)}"

    @property
    def final_states(self) -> np.ndarray:
        """States at each case's end, shape (C, n, 3)."""
        return self.states[:, -1]

    def __repr__(self) -> str:
        return brief(
            "BatchResult",
            graph=graph_text(self.graph),
            cases=len(self.status),
            samples=len(self.time),
            message=self.message,
        )
