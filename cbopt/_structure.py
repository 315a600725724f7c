"""The integer structure of a pursuit graph that the symbolic models depend on.

`GraphStructure` (targets, components, references: what a CasADi model is built
from, so one model serves every graph of the same structure), `tree_prefix_sum`
(sums along the tree that cuts every reference arc) and `maybe_expand` (MX to SX
for small models). Re-exported by `cbopt.models`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from .graph import PursuitGraph

EXPAND_LIMIT = 64  # expand MX to SX below this size (SX VM wins only for small n)


@dataclass(frozen=True)
class GraphStructure:
    """The integer structure of a graph that the symbolic models depend on.

    Attributes
    ----------
    targets : tuple of int
        ``targets[i]`` is the index of agent i's target.
    component : tuple of int
        Component index of each agent.
    references : tuple of int
        Reference agent index of each component.
    """

    targets: tuple[int, ...]
    component: tuple[int, ...]
    references: tuple[int, ...]

    @classmethod
    def of(cls, graph: PursuitGraph) -> GraphStructure:
        """Extract the structure of `graph`."""
        return cls(
            tuple(graph.targets),
            tuple(graph.component_of),
            tuple(c.reference for c in graph.components),
        )

    @property
    def n(self) -> int:
        """Number of agents."""
        return len(self.targets)

    @property
    def n_components(self) -> int:
        """Number of weakly connected components."""
        return len(self.references)

    @cached_property
    def free(self) -> np.ndarray:
        """Agents whose similarity coordinate ``w`` is a state (not ref or its target)."""
        fixed = set(self.references) | {self.targets[r] for r in self.references}
        return np.array([i for i in range(self.n) if i not in fixed], dtype=int)

    @cached_property
    def tree_parent(self) -> np.ndarray:
        """Parent of each agent in the tree that cuts every reference arc.

        Reference agents are their own parent; every other agent's parent is its
        target, so following parents from any agent reaches its reference.
        """
        parent = np.asarray(self.targets, dtype=int).copy()
        refs = np.asarray(self.references, dtype=int)
        parent[refs] = refs
        return parent


def tree_prefix_sum(values: ca.MX | np.ndarray, parent: np.ndarray) -> ca.MX | np.ndarray:
    """Sum `values` along each agent's path to its root, by pointer jumping.

    ``out[i] = values[i] + values[parent[i]] + ...`` up to (excluding) the root,
    whose own value must be zero. Works on numpy arrays and on MX column
    vectors (or 2 x n MX rows summed column-wise) in ``ceil(log2(depth))``
    vectorised rounds: no Python loop over agents.
    """
    anc = parent.copy()
    out = values
    while True:
        if isinstance(out, np.ndarray):
            out = out + out[..., anc]
        elif out.size1() == 1 or out.size2() == 1:
            out = out + out[anc.tolist()]
        else:
            out = out + out[:, anc.tolist()]
        new = anc[anc]
        if np.array_equal(new, anc):
            return out
        anc = new


def maybe_expand(f: ca.Function, n: int) -> ca.Function:
    """`f` expanded to SX when it has at most `EXPAND_LIMIT` agents (n), else `f`."""
    return f.expand() if n <= EXPAND_LIMIT else f
