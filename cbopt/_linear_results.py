"""The result types of `cbopt.linear`'s analyses (re-exported there).

`DampingTable` (`cbopt.linear.damping_table`) and `Controllability` with its
per-agent `AgentControllability` (`cbopt.linear.controllability`): frozen, with
read-only arrays and mappings.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ._results import freeze_arrays
from .graph import Label

__all__ = ["AgentControllability", "Controllability", "DampingTable"]


@dataclass(frozen=True)
class DampingTable:
    """Natural frequency, damping ratio and time constant of every pole (read-only).

    As `control.damp` defines them: ``wn = |p|`` and ``zeta = -Re(p)/|p|`` (``nan`` for a pole
    at 0); ``time_constant = -1/Re(p)`` in the table's time unit: > 0 for a
    decaying mode (its e-folding time), < 0 for a growing one, ``inf`` when
    ``Re(p) = 0``.

    Attributes
    ----------
    poles : ndarray of complex
    wn, zeta, time_constant : ndarray of float
        One entry per pole, in the order of `poles`.
    time : {"tau", "t"}
        The time unit (rescaled or real time).
    """

    poles: np.ndarray
    wn: np.ndarray
    zeta: np.ndarray
    time_constant: np.ndarray
    time: str

    def __post_init__(self) -> None:
        freeze_arrays(self, "poles", "wn", "zeta", "time_constant")

    def __len__(self) -> int:
        return len(self.poles)

    def rows(self) -> list[dict]:
        """One row ``{"pole": complex, "wn", "zeta", "time_constant"}`` per pole."""
        return [
            {"pole": complex(p), "wn": float(w), "zeta": float(z), "time_constant": float(tc)}
            for p, w, z, tc in zip(self.poles, self.wn, self.zeta, self.time_constant, strict=True)
        ]


@dataclass(frozen=True)
class AgentControllability:
    """Controllability of one branch agent's own pair by its own alpha.

    Attributes
    ----------
    label : Label
    rank : int
        Rank of the 2x2 controllability matrix ``[B_b, A_b B_b]``.
    controllable : bool
        ``rank == 2``.
    ctrb_det : float
        Its determinant (``2 sin(alpha_b) / rho_tilde_b^2`` on a circling equilibrium).
    """

    label: Label
    rank: int
    controllable: bool
    ctrb_det: float

    def as_dict(self) -> dict:
        """JSON form ``{"rank", "controllable", "ctrb_det"}``."""
        return {"rank": self.rank, "controllable": self.controllable, "ctrb_det": self.ctrb_det}


@dataclass(frozen=True)
class Controllability:
    """Controllability of a linear model and of each branch agent's own block.

    Attributes
    ----------
    rank : int
        Rank of `control.ctrb` of ``(A, B)``.
    n_states : int
    controllable : bool
        ``rank == n_states``.
    uncontrollable_states : int
        ``n_states - rank``.
    agents : mapping
        Label -> `AgentControllability` of every branch agent among the inputs
        (read-only).
    """

    rank: int
    n_states: int
    controllable: bool
    uncontrollable_states: int
    agents: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "agents", MappingProxyType(dict(self.agents)))

    def as_dict(self) -> dict:
        """JSON form with the attributes, agents as ``{label: {"rank", ...}}``."""
        out = {k: getattr(self, k) for k in ("rank", "n_states", "controllable")}
        out["uncontrollable_states"] = self.uncontrollable_states
        out["agents"] = {lab: a.as_dict() for lab, a in self.agents.items()}
        return out
