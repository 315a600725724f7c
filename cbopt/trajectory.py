"""Results of a simulation: `Trajectory` (one run) and `Collision` (where it stopped).

Arrays follow the layout of `cbopt.models` (agent i's state is x, y, heading phi;
world frame; real time). Shape variables and controls are computed from the
states on first access.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from .errors import SimulationError
from .graph import Label, PursuitGraph
from .models import shape_controls_numeric
from .system import CBSystem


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


@dataclass(frozen=True)
class Trajectory:
    """A simulated run of one `CBSystem` (arrays are read-only).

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
    stats : dict
        Integrator choice, tolerances, number of refinements.

    The shape variables `kappa`, `theta`, `rho` and the steering `controls`
    are computed from `states` on first access (then kept).
    """

    system: CBSystem
    time: np.ndarray
    states: np.ndarray
    status: str
    message: str
    collision: Collision | None = None
    stats: dict = field(default_factory=dict)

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
        """The samples with ``t0 <= time <= t1`` as a new Trajectory (same run)."""
        keep = (self.time >= t0) & (self.time <= t1)
        if keep.sum() < 2:
            raise SimulationError(f"fewer than 2 samples in [{t0:g}, {t1:g}]")
        arrays = {k: getattr(self, k)[keep] for k in ("time", "states")}
        cut = self.collision if self.collision and self.collision.time <= t1 else None
        status = self.status if cut or self.status != "collision" else "success"
        return Trajectory(
            self.system,
            status=status,
            message=self.message,
            collision=cut,
            stats=self.stats,
            **arrays,
        )

    def agent(self, label: Label) -> np.ndarray:
        """Samples (K, 3) of one agent: x, y, phi."""
        return self.states[:, self.graph.index(label), :]
