"""Pursuit graphs: who pursues whom in a constant-bearing collective.

Conventions
-----------
- Agent *labels* are the user's and are kept exactly: non-negative ints (the paper's
  agents are 1-based) or names matching ``[A-Za-z_][A-Za-z0-9_.-]*``. A string of digits
  such as ``"4"`` always means the int label ``4`` (when parsing, looking up or adding an
  agent), so a graph never holds both ``4`` and ``"4"``.
- Agent *indices* ``0..n-1`` follow the order in which agents first appear as pursuers in
  the input. Every state vector in cbopt uses this order.
- Every agent pursues exactly one other agent, so each weakly connected component holds
  exactly one directed cycle (length ``m >= 2``) plus branches leading into it.
- ``tier[i]`` is the number of pursuit steps from agent ``i`` to its component's cycle
  (0 on the cycle); ``attach[i]`` is the cycle agent reached.
- A component's *reference agent* is its first-given cycle agent; its arc to its target is
  the component's reference arc.

All algorithms are iterative and O(n) or O(n log n), so graphs of 1e5 agents (long cycles,
deep chains) build and decompose in a fraction of a second.

This module holds `PursuitGraph` and the constructors `cycle`, `cycle_with_branches`,
`chain` and `random_graph`; it re-exports `Label` and `parse_label` (from
`cbopt._graph_parse`, label and arc parsing: the one label grammar, used for every label
cbopt reads) and `Component` (from `cbopt._decompose`, the cycle/tier decomposition).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ._decompose import Component as Component
from ._decompose import Decomposition, decompose, pursuer_lists
from ._graph_parse import (
    EMPTY_GRAPH,
    arrays_of_arcs,
    arrays_without,
    as_label,
    checked_arrays,
    checked_count,
    checked_label,
    edge_labels,
    format_labels,
    parse_arc,
)
from ._graph_parse import Label as Label
from ._graph_parse import parse_label as parse_label
from .errors import GraphError

__all__ = [
    "Component",
    "Label",
    "PursuitGraph",
    "chain",
    "cycle",
    "cycle_with_branches",
    "parse_label",
    "random_graph",
]


@dataclass(frozen=True)
class PursuitGraph:
    """A pursuit graph: agent ``i`` pursues agent ``targets[i]``.

    Prefer the constructors `from_string`, `from_edges`, `cycle`, `cycle_with_branches`,
    `chain` and `random_graph`. Construction validates the graph and converts `labels`
    and `targets` to tuples; the decomposition (`components`, `tier`, ...) is computed on
    first use.

    Parameters
    ----------
    labels : tuple of Label
        The agents' labels in agent-index order (unique).
    targets : tuple of int
        ``targets[i]`` is the index of the agent that agent ``i`` pursues (``!= i``).

    Raises
    ------
    GraphError
        If the graph is empty, a label is invalid or repeated, or a target index is out of
        range or points at the agent itself.

    Examples
    --------
    >>> g = PursuitGraph((1, 2, 3), (1, 2, 0))
    >>> str(g)
    '1>2,2>3,3>1'
    """

    labels: tuple[Label, ...]
    targets: tuple[int, ...]

    def __post_init__(self) -> None:
        labels, targets = checked_arrays(self.labels, self.targets)
        object.__setattr__(self, "labels", labels)
        object.__setattr__(self, "targets", targets)

    @classmethod
    def from_string(cls, spec: str) -> PursuitGraph:
        """Parse a graph written as comma-separated ``pursuer>target`` arcs.

        Digit tokens become int labels, other tokens must be names matching
        ``[A-Za-z_][A-Za-z0-9_.-]*``. Whitespace around tokens is ignored. Agents are
        indexed in the order they first appear as pursuers.

        Parameters
        ----------
        spec : str
            For example ``"1>2,2>3,3>1,4>1"``.

        Returns
        -------
        PursuitGraph

        Raises
        ------
        GraphError
            On an empty spec, a malformed arc or label, self pursuit, an agent with two
            targets, a repeated arc, or an agent that is pursued but has no target.

        Examples
        --------
        >>> g = PursuitGraph.from_string("1>2, 2>3, 3>1, 4>1")
        >>> g.labels, g.targets
        ((1, 2, 3, 4), (1, 2, 0, 0))
        """
        if not isinstance(spec, str):
            raise GraphError(f"a pursuit graph string is needed, got {type(spec).__name__}")
        if not spec.strip():
            raise GraphError(EMPTY_GRAPH)
        return cls._from_pairs([parse_arc(token) for token in spec.split(",")])

    @classmethod
    def from_edges(cls, edges: Iterable[tuple[Label, Label]]) -> PursuitGraph:
        """Build a graph from ``(pursuer, target)`` pairs.

        Labels are kept as given (ints stay ints); validation is as in `from_string`.

        Parameters
        ----------
        edges : iterable of (Label, Label)
            One pair per agent, in the agent order to use.

        Returns
        -------
        PursuitGraph

        Examples
        --------
        >>> PursuitGraph.from_edges([("a", "b"), ("b", "a"), ("c", "a")]).labels
        ('a', 'b', 'c')
        """
        if isinstance(edges, str):
            raise GraphError(
                "from_edges takes (pursuer, target) pairs; use PursuitGraph.from_string "
                f"for {edges!r}"
            )
        return cls._from_pairs([edge_labels(edge) for edge in edges])

    @classmethod
    def _from_pairs(cls, pairs: Sequence[tuple[Label, Label]]) -> PursuitGraph:
        """Validate checked ``(pursuer, target)`` label pairs and build the graph."""
        return cls(*arrays_of_arcs(pairs))

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.labels)

    @cached_property
    def _index(self) -> dict[Label, int]:
        return {label: i for i, label in enumerate(self.labels)}

    @cached_property
    def _pursuers(self) -> tuple[tuple[int, ...], ...]:
        return pursuer_lists(self.targets)

    @cached_property
    def _decomposition(self) -> Decomposition:
        return decompose(self.targets, self._pursuers)

    def index(self, label: Label) -> int:
        """Agent index of `label` (``"4"`` also finds the int label ``4``).

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,2>1,4>1").index("4")
        2
        """
        key = as_label(label.strip() if isinstance(label, str) else label)
        i = None if key is None else self._index.get(key)
        if i is None:
            raise GraphError(f"unknown agent {label!r} (agents: {format_labels(self.labels)})")
        return i

    def label(self, i: int) -> Label:
        """Label of the agent with index `i`.

        Examples
        --------
        >>> PursuitGraph.from_string("a>b,b>a").label(1)
        'b'
        """
        i = checked_count(i, "agent index")
        if not 0 <= i < self.n:
            raise GraphError(f"agent index {i} out of range 0..{self.n - 1}")
        return self.labels[i]

    def target_of(self, label: Label) -> Label:
        """Label of the agent that `label` pursues.

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,2>1,3>1").target_of(3)
        1
        """
        return self.labels[self.targets[self.index(label)]]

    def pursuers_of(self, label: Label) -> tuple[Label, ...]:
        """Labels of the agents that pursue `label`, in agent order.

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,2>1,3>1").pursuers_of(1)
        (2, 3)
        """
        return tuple(self.labels[p] for p in self._pursuers[self.index(label)])

    @cached_property
    def components(self) -> tuple[Component, ...]:
        """Weakly connected components, ordered by their smallest agent index.

        Examples
        --------
        >>> g = PursuitGraph.from_string("1>2,2>1,3>4,4>3,5>3")
        >>> [c.reference for c in g.components]
        [0, 2]
        """
        return self._decomposition.components

    @property
    def is_connected(self) -> bool:
        """True if the graph has a single component.

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,2>1,3>4,4>3").is_connected
        False
        """
        return len(self.components) == 1

    @cached_property
    def tier(self) -> tuple[int, ...]:
        """Per agent index, the pursuit steps to the cycle (0 on the cycle).

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,2>3,3>1,4>1,5>4").tier
        (0, 0, 0, 1, 2)
        """
        return self._decomposition.tier

    @cached_property
    def attach(self) -> tuple[int, ...]:
        """Per agent index, the cycle agent its branch leads to (itself on the cycle).

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,2>3,3>1,4>2,5>4").attach
        (0, 1, 2, 1, 1)
        """
        return self._decomposition.attach

    @cached_property
    def component_of(self) -> tuple[int, ...]:
        """Per agent index, the index of its component in `components`.

        Examples
        --------
        >>> PursuitGraph.from_string("1>2,3>4,2>1,4>3").component_of
        (0, 1, 0, 1)
        """
        return self._decomposition.component_of

    @cached_property
    def depth_order(self) -> tuple[int, ...]:
        """All agent indices: per component its cycle, then its branches by tier.

        Every branch agent comes after its target.

        Examples
        --------
        >>> PursuitGraph.from_string("5>1,1>2,2>1,4>5").depth_order
        (1, 2, 0, 3)
        """
        return tuple(i for c in self.components for i in (*c.cycle, *c.branch_order))

    def to_string(self) -> str:
        """The graph as ``pursuer>target`` arcs in agent order (inverse of `from_string`).

        Examples
        --------
        >>> PursuitGraph.from_edges([(2, 1), (1, 2)]).to_string()
        '2>1,1>2'
        """
        return ",".join(f"{self.labels[i]}>{self.labels[t]}" for i, t in enumerate(self.targets))

    def __str__(self) -> str:
        return self.to_string()

    def __repr__(self) -> str:
        """The graph in the user's labels, ``PursuitGraph.from_string('1>2,2>1')``.

        Long graphs show their first arcs and the count of agents.

        Examples
        --------
        >>> PursuitGraph((1, 2, 3), (1, 0, 0))
        PursuitGraph.from_string('1>2,2>1,3>1')
        """
        text = self.to_string()
        if len(text) <= 80:
            return f"PursuitGraph.from_string({text!r})"
        return f"<PursuitGraph of {self.n} agents: {text[:60].rsplit(',', 1)[0]!r}, ...>"

    def add_agent(self, label: Label, target: Label) -> PursuitGraph:
        """A new graph with agent `label` pursuing `target`, appended last.

        Examples
        --------
        >>> str(PursuitGraph.from_string("1>2,2>1").add_agent(3, "1"))
        '1>2,2>1,3>1'
        """
        new = checked_label(label)
        if new in self._index:
            raise GraphError(f"agent {new} already exists; choose a new label")
        if as_label(target) == new:
            raise GraphError(f"agent {new} pursues itself")
        return PursuitGraph((*self.labels, new), (*self.targets, self.index(target)))

    def remove_agent(self, label: Label, retarget: str = "reject") -> PursuitGraph:
        """A new graph without agent `label`.

        Parameters
        ----------
        label : Label
            The agent to remove.
        retarget : {"reject", "target"}
            What happens to agents pursuing the removed one: ``"reject"`` raises, and
            ``"target"`` makes them pursue the removed agent's own target (a cycle through
            the removed agent shortens by one).

        Raises
        ------
        GraphError
            If the agent is unknown, is pursued and ``retarget="reject"``, or retargeting
            would make an agent pursue itself (the agent is on a 2-cycle).

        Examples
        --------
        >>> g = PursuitGraph.from_string("1>2,2>3,3>1,4>1")
        >>> str(g.remove_agent(4))
        '1>2,2>3,3>1'
        >>> str(g.remove_agent(1, retarget="target"))
        '2>3,3>2,4>2'
        """
        r = self.index(label)
        return PursuitGraph(
            *arrays_without(self.labels, self.targets, self._pursuers[r], r, retarget)
        )

    def subgraph(self, component: int) -> PursuitGraph:
        """Component number `component` as its own graph (labels and order kept).

        Examples
        --------
        >>> str(PursuitGraph.from_string("1>2,2>1,3>4,4>3,5>3").subgraph(1))
        '3>4,4>3,5>3'
        """
        k = checked_count(component, "component")
        if not 0 <= k < len(self.components):
            raise GraphError(f"component {k} out of range 0..{len(self.components) - 1}")
        agents = self.components[k].agents
        local = {a: j for j, a in enumerate(agents)}
        return PursuitGraph(
            tuple(self.labels[a] for a in agents), tuple(local[self.targets[a]] for a in agents)
        )


def cycle(m: int, labels: Sequence[Label] | None = None) -> PursuitGraph:
    """The cyclic pursuit graph ``1>2, 2>3, ..., m>1``.

    Parameters
    ----------
    m : int
        Number of agents, at least 2.
    labels : sequence of Label, optional
        The agents' labels in cycle order (default ``1..m``).

    Examples
    --------
    >>> str(cycle(3))
    '1>2,2>3,3>1'
    >>> str(cycle(2, ["a", "b"]))
    'a>b,b>a'
    """
    m = checked_count(m, "m")
    if m < 2:
        raise GraphError(f"a pursuit cycle needs m >= 2 agents, got m={m}")
    names = tuple(range(1, m + 1)) if labels is None else tuple(labels)
    if len(names) != m:
        raise GraphError(f"cycle({m}) needs {m} labels, got {len(names)}")
    return PursuitGraph(names, tuple((k + 1) % m for k in range(m)))


def cycle_with_branches(m: int, branches: Sequence[Label]) -> PursuitGraph:
    """A cycle ``1..m`` plus agents ``m+1, m+2, ...`` pursuing ``branches[0], ...``.

    A branch may pursue an earlier branch agent, which makes chains.

    Examples
    --------
    >>> str(cycle_with_branches(3, [1, 4]))
    '1>2,2>3,3>1,4>1,5>4'
    """
    targets = list(cycle(m).targets)
    for t in branches:
        k = len(targets) + 1
        head = as_label(t)
        if not isinstance(head, int) or not 1 <= head < k:
            raise GraphError(f"branch agent {k} cannot pursue {t!r}: agents so far are 1..{k - 1}")
        targets.append(head - 1)
    return PursuitGraph(tuple(range(1, len(targets) + 1)), tuple(targets))


def chain(m: int, length: int, attach: Label = 1) -> PursuitGraph:
    """A cycle ``1..m`` plus a chain of `length` agents whose head pursues `attach`.

    Examples
    --------
    >>> str(chain(3, 3))
    '1>2,2>3,3>1,4>1,5>4,6>5'
    """
    m, length = checked_count(m, "m"), checked_count(length, "length")
    if length < 0:
        raise GraphError(f"chain length must be >= 0, got {length}")
    head = as_label(attach)
    if not isinstance(head, int) or not 1 <= head <= m:
        raise GraphError(f"chain attach point {attach!r} is not a cycle agent 1..{m}")
    return cycle_with_branches(m, [head, *range(m + 1, m + length)] if length else [])


def random_graph(
    n: int, m: int, rng: np.random.Generator, max_tier: int | None = None
) -> PursuitGraph:
    """A random connected graph: cycle ``1..m`` plus branch agents ``m+1..n``.

    Each branch agent pursues an earlier agent drawn uniformly among those whose tier is
    below `max_tier` (all earlier agents if `max_tier` is None).

    Examples
    --------
    >>> g = random_graph(8, 3, np.random.default_rng(0), max_tier=2)
    >>> g.n, g.is_connected, max(g.tier) <= 2
    (8, True, True)
    """
    n, m = checked_count(n, "n"), checked_count(m, "m")
    if m < 2 or n < m:
        raise GraphError(f"random_graph needs 2 <= m <= n, got n={n}, m={m}")
    if max_tier is not None and checked_count(max_tier, "max_tier") < 1 and n > m:
        raise GraphError(f"max_tier must be >= 1 when n > m, got {max_tier}")
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator, e.g. np.random.default_rng(0)")
    targets = [(k + 1) % m for k in range(m)]
    tier = [0] * m
    eligible = list(range(m))
    for k in range(m, n):
        t = eligible[int(rng.integers(len(eligible)))]
        targets.append(t)
        tier.append(tier[t] + 1)
        if max_tier is None or tier[k] < max_tier:
            eligible.append(k)
    return PursuitGraph(tuple(range(1, n + 1)), tuple(targets))
