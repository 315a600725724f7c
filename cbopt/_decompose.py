"""Cycle and branch-tier decomposition of pursuit graphs.

Private module; the public API is `cbopt.graph`.

Every agent pursues exactly one other, so each weakly connected component holds one
directed cycle plus branches leading into it. This module builds the pursuer lists,
finds the cycles and computes each agent's tier, attach point and component
(iteratively, O(n log n)). `cbopt.graph` re-exports `Component`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


def pursuer_lists(targets: Sequence[int]) -> tuple[tuple[int, ...], ...]:
    """Per agent index, the indices of the agents that pursue it (ascending)."""
    lists: list[list[int]] = [[] for _ in targets]
    for i, t in enumerate(targets):
        lists[t].append(i)
    return tuple(tuple(chasers) for chasers in lists)


@dataclass(frozen=True)
class Component:
    """One weakly connected component of a pursuit graph.

    All entries are agent indices (see `PursuitGraph.labels` for the labels).

    Attributes
    ----------
    agents : tuple of int
        The component's agents in graph order (ascending index).
    cycle : tuple of int
        The directed cycle, starting at the reference agent, with
        ``cycle[k + 1] == target(cycle[k])``.
    reference : int
        ``cycle[0]``, the first-given cycle agent; its arc is the reference arc.
    branch_order : tuple of int
        The non-cycle agents in tier order (tier 1 first), ties by index.
    """

    agents: tuple[int, ...]
    cycle: tuple[int, ...]
    reference: int
    branch_order: tuple[int, ...]


@dataclass(frozen=True)
class Decomposition:
    """Per-agent tier, attach point and component, plus the components."""

    tier: tuple[int, ...]
    attach: tuple[int, ...]
    component_of: tuple[int, ...]
    components: tuple[Component, ...]


def _find_cycles(targets: Sequence[int]) -> list[list[int]]:
    """Every directed cycle of a functional graph, each in pursuit order."""
    walk = [0] * len(targets)
    cycles = []
    for start in range(len(targets)):
        v = start
        while not walk[v]:
            walk[v] = start + 1
            v = targets[v]
        if walk[v] == start + 1:  # this walk closed on itself: a new cycle through v
            members = [v]
            u = targets[v]
            while u != v:
                members.append(u)
                u = targets[u]
            cycles.append(members)
    return cycles


def decompose(targets: Sequence[int], pursuers: Sequence[Sequence[int]]) -> Decomposition:
    """Split a functional graph into cycles and branch tiers (iterative, O(n log n))."""
    n = len(targets)
    cycles = _find_cycles(targets)
    raw = [-1] * n
    for k, members in enumerate(cycles):
        for v in members:
            raw[v] = k
    on_cycle = [r >= 0 for r in raw]
    tier = [0] * n
    attach = list(range(n))
    queue = [i for i in range(n) if on_cycle[i]]
    head = 0
    while head < len(queue):  # breadth first from the cycles, against the arcs
        v = queue[head]
        head += 1
        for p in pursuers[v]:
            if not on_cycle[p]:
                tier[p], attach[p], raw[p] = tier[v] + 1, attach[v], raw[v]
                queue.append(p)
    rank: dict[int, int] = {}
    for r in raw:  # components ordered by their smallest agent index
        rank.setdefault(r, len(rank))
    component_of = [rank[r] for r in raw]
    agents: list[list[int]] = [[] for _ in cycles]
    branches: list[list[int]] = [[] for _ in cycles]
    for i in range(n):
        agents[component_of[i]].append(i)
    for i in sorted((i for i in range(n) if not on_cycle[i]), key=tier.__getitem__):
        branches[component_of[i]].append(i)
    components = []
    for members in sorted(cycles, key=lambda c: rank[raw[c[0]]]):
        k = members.index(min(members))
        ordered = tuple(members[k:] + members[:k])
        c = rank[raw[ordered[0]]]
        components.append(Component(tuple(agents[c]), ordered, ordered[0], tuple(branches[c])))
    return Decomposition(tuple(tier), tuple(attach), tuple(component_of), tuple(components))
