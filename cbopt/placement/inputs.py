"""Checking multi-placement input: requests, new labels and fixed parents (vectorised).

Every check raises a cbopt error (`GraphError`, `ParameterError`) naming the offending
agent and what to change; nothing here loops over agents more than once in Python, so
100,000 requests are checked in a fraction of a second.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import CBoptError, GraphError, ParameterError
from ..graph import Label, PursuitGraph
from ..system import CBSystem
from ._common import TWO_PI, Circle

__all__ = [
    "fixed_parents",
    "new_graph",
    "parse_requests",
]


def parse_requests(
    circ: Circle, system: CBSystem, requests: Mapping | Sequence
) -> tuple[list, np.ndarray]:
    """New labels and target lags behind the reference agent (radians, in [0, 2 pi)).

    Parameters
    ----------
    circ : Circle
        The collective's circling equilibrium.
    system : CBSystem
    requests : mapping or sequence
        ``{label: lag}`` or ``(label, lag)`` / ``(label, lag, behind)`` tuples; lags in
        radians behind `behind` (default the reference agent).

    Raises
    ------
    ParameterError
        No requests, a malformed request, or a lag that is not a finite number.
    """
    if isinstance(requests, Mapping):
        labels, values, behind = list(requests.keys()), list(requests.values()), None
    else:
        items = list(requests)
        bad = [it for it in items if not 2 <= _length(it) <= 3]
        if bad:
            raise ParameterError(
                f"bad request {bad[0]!r}: use (label, lag) or (label, lag, behind)"
            )
        labels = [it[0] for it in items]
        values = [it[1] for it in items]
        behind = [it[2] if len(it) == 3 else None for it in items]
    if not labels:
        raise ParameterError("no placement requests")
    lags = _floats(labels, values)
    if behind is not None and any(b is not None for b in behind):
        offsets = {}
        g = system.graph
        for b in set(behind) - {None}:
            offsets[b] = circ.lag_ref[g.label(g.index(b))]
        lags = lags + np.array([0.0 if b is None else offsets[b] for b in behind])
    return labels, np.mod(lags, TWO_PI)


def _length(item) -> int:
    try:
        return len(item)
    except TypeError:
        return -1


def _floats(labels: list, values: list) -> np.ndarray:
    try:
        out = np.array(values, dtype=float)
    except (TypeError, ValueError):
        out = None
    if out is None or out.shape != (len(labels),):
        for lab, v in zip(labels, values, strict=True):
            if not isinstance(v, int | float | np.floating | np.integer):
                raise ParameterError(
                    f"lag of new agent {lab!r} must be a number (radians), got {v!r}"
                )
        raise ParameterError("lags must be numbers (radians)")
    bad = np.flatnonzero(~np.isfinite(out))
    if bad.size:
        j = int(bad[0])
        raise ParameterError(
            f"lag of new agent {labels[j]!r} is not finite ({values[j]!r}): give a finite angle "
            f"in radians ({bad.size} non-finite in all)"
        )
    return out


def new_graph(system: CBSystem, labels: Sequence[Label]) -> PursuitGraph:
    """The graph with the new labels appended (validated once; targets filled later)."""
    g = system.graph
    old = {str(x) for x in g.labels}
    clash = [lab for lab in labels if str(lab) in old]
    if clash:
        raise GraphError(f"agent {clash[0]} already exists; choose a new label")
    return PursuitGraph((*g.labels, *labels), (*g.targets, *(0,) * len(labels)))


def fixed_parents(graph: PursuitGraph, n_e: int, parents: Mapping | None) -> dict[int, int]:
    """``{new agent's offset j: parent's agent index}``; rejects unknowns and cycles.

    Parameters
    ----------
    graph : PursuitGraph
        The graph with the new agents appended (`new_graph`).
    n_e : int
        Number of existing agents (new agent j has index ``n_e + j``).
    parents : mapping, optional
        ``{new label: parent label}``.

    Raises
    ------
    ParameterError
        A key that is not a new agent, an unknown parent, a new agent pursuing itself, or
        new agents pursuing each other in a cycle.
    """
    if not parents:
        return {}
    if not isinstance(parents, Mapping):
        raise ParameterError("parents must be a mapping {new label: parent label}")
    index = {lab: i for i, lab in enumerate(graph.labels)}
    out = {}
    for child, par in parents.items():
        i = index.get(child)
        if i is None:
            i = _lookup(graph, child, "a key of parents")
        if i < n_e:
            raise ParameterError(f"parents: agent {child} is not a new agent")
        p = index.get(par)
        if p is None:
            p = _lookup(graph, par, f"the parent given for new agent {child}")
        if p == i:
            raise ParameterError(f"parents: new agent {child} cannot pursue itself")
        out[i - n_e] = p
    _reject_cycles(graph, n_e, out)
    return out


def _lookup(graph: PursuitGraph, label, what: str) -> int:
    try:
        return graph.index(label)
    except CBoptError:
        raise ParameterError(
            f"parents: unknown agent {label!r} ({what}); use an agent of the collective "
            "or one of the new agents"
        ) from None


def _reject_cycles(graph: PursuitGraph, n_e: int, fixed: dict[int, int]) -> None:
    """Pointer doubling over the new-to-new arcs: O(k log depth), no per-step loop."""
    k = graph.n - n_e
    ptr = np.full(k, -1)  # parent offset among new agents, -1 = existing / unfixed
    if fixed:
        js = np.fromiter(fixed.keys(), int, len(fixed))
        ps = np.fromiter(fixed.values(), int, len(fixed)) - n_e
        ptr[js] = np.where(ps >= 0, ps, -1)
    for _ in range(max(1, math.ceil(math.log2(max(k, 2)))) + 1):
        live = ptr >= 0
        if not live.any():
            return
        ptr = np.where(live, ptr[np.where(live, ptr, 0)], -1)
    j = int(np.flatnonzero(ptr >= 0)[0])
    raise ParameterError(f"parents: new agents form a cycle through {graph.label(n_e + j)}")
