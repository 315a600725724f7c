"""Results of station placement: `Placement` (one agent), `MultiPlacement` (k agents).

Frozen, with read-only mappings and arrays, and cbopt's result vocabulary
(`success`, `message`, read-only `stats`); ``as_dict`` is the JSON form the
CLI prints. Angles in radians, margins in 1 / tau (docs: theory, stations).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .._results import brief, plain, read_only
from ..graph import Label
from ..system import CBSystem

__all__ = ["AgentTable", "Candidate", "MultiPlacement", "PlacedAgent", "Placement"]


@dataclass(frozen=True)
class Candidate:
    """One parent tried for a single placement.

    Attributes
    ----------
    parent : Label
    alpha : float
        The NLP's bearing via this parent (radians).
    lag_error : float
        Station error at that alpha (circling: wrapped lag error, rad; pure shape: residual).
    margin : float
        Margin at that alpha (rescaled time, 1/tau).
    feasible : bool
        Existence, alpha bounds and ``margin >= min_margin`` hold at the solution.
    status : str
        IPOPT return status.
    exact_alpha, exact_margin : float or None
        The alpha that holds the station exactly via this parent and its margin (None if
        no circling bearing does).
    """

    parent: Label
    alpha: float
    lag_error: float
    margin: float
    feasible: bool
    status: str
    exact_alpha: float | None = None
    exact_margin: float | None = None

    def as_dict(self) -> dict:
        """JSON form with every attribute."""
        return dict(self.__dict__)


@dataclass(frozen=True, repr=False)
class Placement:
    """Where one new agent goes: its parent, bearing, station and margin.

    Attributes
    ----------
    success : bool
        The station is held (exactly, or as a least-squares optimum for pure shape) with
        every constraint met.
    message : str
        What was placed, or which constraint binds and what would work.
    label, pursues : Label
        The new agent and its parent (the best compromise when not successful).
    alpha, margin : float
        Bearing (radians) and margin (rescaled time).
    kind : str
        ``"circling"``, ``"pure_shape"`` or ``"rectilinear"``.
    station, target : dict
        Achieved and requested station: circling ``lag`` (behind the parent) and
        ``lag_ref`` (behind the reference), radians; pure shape ``rho_tilde``, ``theta``;
        rectilinear ``theta``. The target also names ``behind``.
    error : float
        Circling: wrapped lag error (rad); pure shape: least-squares residual.
    sensitivities : dict
        d(station value)/d(alpha) and ``margin`` = d(margin)/d(alpha), from AD.
    candidates : tuple of Candidate
    system : CBSystem
        The collective with the new agent.
    stats : dict
        ``status`` (of the chosen solve), ``iterations`` and ``time`` (s) summed over all
        solves, ``solves``.
    """

    success: bool
    message: str
    label: Label
    pursues: Label
    alpha: float
    margin: float
    kind: str
    station: dict
    target: dict
    error: float
    sensitivities: dict
    candidates: tuple[Candidate, ...]
    system: CBSystem
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("station", "target", "sensitivities", "stats"):
            object.__setattr__(self, name, read_only(getattr(self, name)))

    def __repr__(self) -> str:
        return brief(
            "Placement",
            label=self.label,
            pursues=self.pursues,
            kind=self.kind,
            success=self.success,
            message=self.message,
        )

    @property
    def lag(self) -> float | None:
        """Lag behind the parent (circling), radians."""
        return self.station.get("lag")

    @property
    def lag_ref(self) -> float | None:
        """Lag behind the reference agent (circling), radians."""
        return self.station.get("lag_ref")

    def as_dict(self) -> dict:
        """JSON form: the CLI contract keys plus station, target and candidates."""
        return {
            "success": self.success,
            "message": self.message,
            "agents": {self.label: _agent_entry(self)},
            "solver": {k: self.stats.get(k) for k in ("status", "iterations", "time")},
            "kind": self.kind,
            "target": plain(self.target),
            "error": self.error,
            "candidates": [c.as_dict() for c in self.candidates],
            "graph": self.system.graph.to_string(),
        }


@dataclass(frozen=True)
class PlacedAgent:
    """One agent of a multi-placement (angles in radians, margin in 1/tau)."""

    label: Label
    pursues: Label
    alpha: float
    lag: float
    lag_ref: float
    target_lag_ref: float | None
    lag_error: float
    margin: float
    d_lag_d_alpha: float
    d_margin_d_alpha: float


class AgentTable(Mapping):
    """Read-only ``label -> PlacedAgent`` view over per-agent numpy arrays.

    A multi-placement of 100,000 agents keeps its per-agent results as arrays; the
    `PlacedAgent` of one label is built when it is looked up. `columns` gives the
    arrays themselves (read-only, in the order of `labels`).

    Parameters
    ----------
    labels, pursues : sequence of Label
        The new agents (request order) and the agent each pursues.
    columns : mapping of str to ndarray
        ``alpha``, ``lag``, ``lag_ref`` (radians), ``target_lag_ref`` (radians, or None
        for coverage), ``lag_error`` (rad), ``margin`` (1/tau), ``d_lag_d_alpha``,
        ``d_margin_d_alpha``: one value per agent.
    """

    _FIELDS = (
        "alpha",
        "lag",
        "lag_ref",
        "target_lag_ref",
        "lag_error",
        "margin",
        "d_lag_d_alpha",
        "d_margin_d_alpha",
    )

    def __init__(self, labels: Sequence[Label], pursues: Sequence[Label], columns: Mapping):
        self.labels = tuple(labels)
        self.pursues = tuple(pursues)
        cols = {}
        for name in self._FIELDS:
            col = columns.get(name)
            if col is not None:
                col = np.array(col, dtype=float).reshape(-1)
                col.flags.writeable = False
                if len(col) != len(self.labels):
                    raise ValueError(f"column {name}: {len(col)} values for {len(self.labels)}")
            cols[name] = col
        self.columns = cols

    @cached_property
    def _index(self) -> dict:
        return {lab: j for j, lab in enumerate(self.labels)}

    def __getitem__(self, label: Label) -> PlacedAgent:
        j = self._index[label]
        c = self.columns
        tgt = c["target_lag_ref"]
        return PlacedAgent(
            self.labels[j],
            self.pursues[j],
            *(float(c[k][j]) for k in ("alpha", "lag", "lag_ref")),
            None if tgt is None else float(tgt[j]),
            *(float(c[k][j]) for k in self._FIELDS[4:]),
        )

    def __iter__(self) -> Iterator[Label]:
        return iter(self.labels)

    def __len__(self) -> int:
        return len(self.labels)

    def __repr__(self) -> str:
        return f"AgentTable({len(self)} agents)"


@dataclass(frozen=True, repr=False)
class MultiPlacement:
    """k new agents placed by one NLP.

    Attributes
    ----------
    success : bool
    message : str
    agents : AgentTable
        Label -> `PlacedAgent` (a read-only mapping; ``agents.columns`` holds the
        per-agent arrays).
    system : CBSystem
        The collective with every new agent.
    smallest_gap : float
        Smallest phase gap between consecutive agents of the whole collective (rad).
    tried : tuple of dict
        Every parent assignment solved (rule, parents changed, status, errors, margins).
    stats : dict
        ``status``, ``iterations``, ``time`` (s, all solves), ``build_time`` (s), ...
    """

    success: bool
    message: str
    agents: Mapping
    system: CBSystem
    smallest_gap: float
    tried: tuple[Mapping, ...]
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tried", tuple(read_only(t) for t in self.tried))
        object.__setattr__(self, "stats", read_only(self.stats))

    def __repr__(self) -> str:
        return brief(
            "MultiPlacement",
            agents=len(self.agents),
            success=self.success,
            smallest_gap=self.smallest_gap,
            message=self.message,
        )

    def as_dict(self) -> dict:
        """JSON form: the CLI contract keys plus gaps and passes tried."""
        return {
            "success": self.success,
            "message": self.message,
            "agents": {lab: _agent_entry(a) for lab, a in self.agents.items()},
            "solver": {k: self.stats.get(k) for k in ("status", "iterations", "time")},
            "smallest_gap": self.smallest_gap,
            "tried": plain(list(self.tried)),
            "stats": plain(self.stats),
            "graph": self.system.graph.to_string(),
        }


def _agent_entry(a) -> dict:
    if isinstance(a, Placement):
        out = {"pursues": a.pursues, "alpha": a.alpha, "lag": a.lag_ref, "margin": a.margin}
        return out | {"station": plain(a.station), "sensitivities": plain(a.sensitivities)}
    return {
        "pursues": a.pursues,
        "alpha": a.alpha,
        "lag": a.lag_ref,
        "margin": a.margin,
        "lag_behind_parent": a.lag,
        "target_lag": a.target_lag_ref,
        "lag_error": a.lag_error,
        "sensitivities": {"lag": a.d_lag_d_alpha, "margin": a.d_margin_d_alpha},
    }
