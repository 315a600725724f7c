"""The result types of `cbopt.equilibria`: `Station` and `Equilibrium` (re-exported there)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ._results import brief, graph_text, read_only
from .graph import Label
from .initial import state_from_shape
from .system import CBSystem

__all__ = ["Equilibrium", "Station"]


@dataclass(frozen=True)
class Station:
    """Where one agent sits at an equilibrium (its arc's shape values).

    Attributes
    ----------
    label, pursues : Label
        The agent and its target.
    theta : float
        The paper's theta_ji of the arc ``label -> pursues`` (radians, (-pi, pi]).
    rho_tilde : float
        Arc length over the reference arc's (scale-free).
    lag : float or None
        Circling only: central angle the agent travels, in the direction of
        motion, to reach its target's position, [0, 2 pi).
    lag_ref : float or None
        Circling only: the same behind the component's reference agent.
    tier : int
        0 on the cycle, 1 for agents pursuing the cycle, ...
    """

    label: Label
    pursues: Label
    theta: float
    rho_tilde: float
    lag: float | None
    lag_ref: float | None
    tier: int

    def as_dict(self) -> dict:
        """JSON form ``{"pursues", "theta", "rho_tilde", "lag", ...}``."""
        out = {
            "pursues": self.pursues,
            "theta": self.theta,
            "rho_tilde": self.rho_tilde,
            "tier": self.tier,
        }
        if self.lag is not None:
            out["lag"] = self.lag
            out["lag_ref"] = self.lag_ref
        return out


@dataclass(frozen=True, repr=False)
class Equilibrium:
    """One special solution of one component, or why it does not exist.

    Attributes
    ----------
    kind : str
        ``"rectilinear"``, ``"circling"`` or ``"pure_shape"``.
    k : int or None
        Winding number (circling) or the index of tau_k (pure shape).
    exists : bool
    reason : str
        Empty when it exists; otherwise the failed condition, naming the agent.
    system : CBSystem
        The component's own system (its agents, labels and alphas).
    component : int
        Index of the component in the full graph.
    tau : float or None
        tau_k (pure shape; 0 for circling), radians.
    lambda_dot : float
        Growth rate d ln rho_ref / d tau = d rho_ref / dt (0 for relative equilibria).
    theta, rho_tilde : ndarray, shape (n_c,)
        Per arc of the component (its own agent order); rectilinear ``rho_tilde``
        is one representative of the continuum.
    stations : mapping
        Label -> `Station` (read-only).
    details : mapping
        Read-only kind-specific numbers: circling ``radius_tilde`` (R / rho_ref),
        ``turn_rate_tau`` (d phi / d tau), ``sense`` ("ccw" or "cw"); rectilinear
        ``continuum_dim`` (free side-length directions besides the scale) and
        ``collinear``; pure shape ``same_as_circling``.
    """

    kind: str
    k: int | None
    exists: bool
    reason: str
    system: CBSystem
    component: int = 0
    tau: float | None = None
    lambda_dot: float = 0.0
    theta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    rho_tilde: np.ndarray = field(default_factory=lambda: np.zeros(0))
    stations: Mapping = field(default_factory=dict)
    details: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stations", MappingProxyType(dict(self.stations)))
        object.__setattr__(self, "details", read_only(self.details))
        for name in ("theta", "rho_tilde"):
            value = np.array(getattr(self, name), dtype=float)
            value.flags.writeable = False
            object.__setattr__(self, name, value)

    @property
    def success(self) -> bool:
        """Whether the equilibrium exists (`exists`)."""
        return self.exists

    @property
    def message(self) -> str:
        """Why it does not exist (`reason`), or that it does."""
        k = "" if self.k is None else f" (k = {self.k})"
        return self.reason or f"the {self.kind} equilibrium{k} exists"

    @property
    def stats(self) -> Mapping:
        """The kind-specific numbers (`details`, read-only)."""
        return self.details

    def __repr__(self) -> str:
        return brief(
            "Equilibrium",
            kind=self.kind,
            k=self.k,
            exists=self.exists,
            graph=graph_text(self.system.graph),
            message=self.message,
        )

    def full_state(
        self, scale: float = 1.0, frame: tuple[float, float, float] = (0.0, 0.0, 0.0)
    ) -> np.ndarray:
        """A full state (3 n_c,) on this equilibrium, reference arc of length `scale`."""
        if not self.exists:
            raise ValueError(f"the {self.kind} equilibrium does not exist: {self.reason}")
        return state_from_shape(self.system, self.theta, scale * self.rho_tilde, frame=frame)

    def as_dict(self) -> dict:
        """JSON form with at least kind, k, exists, reason, agents."""
        out = {
            "kind": self.kind,
            "k": self.k,
            "exists": self.exists,
            "reason": self.reason,
            "component": self.component,
        }
        if self.exists:
            out["tau"] = self.tau
            out["lambda_dot"] = self.lambda_dot
            out["agents"] = {lab: st.as_dict() for lab, st in self.stations.items()}
        else:
            out["agents"] = {}
        out.update(self.details)
        return out
