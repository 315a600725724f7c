"""A CB pursuit system: a pursuit graph plus bearing angles and gains.

Conventions
-----------
- Agents are indexed ``0..n-1`` in the order the graph was given; labels are the
  user's and are used in every output.
- ``alpha[i]`` is agent i's constant bearing angle (radians, any real value; the
  dynamics only see it through sin and cos). ``mu[i] > 0`` is its CB gain
  (paper eq. 6).
- The parameter vector handed to every CasADi model is ``p = [alpha; mu]``
  (length 2n).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ._per_agent import per_agent
from .errors import ParameterError
from .graph import Label, PursuitGraph

__all__ = [
    "CBSystem",
    "cb_system",
]


@dataclass(frozen=True)
class CBSystem:
    """A pursuit graph with one CB bearing angle and gain per agent.

    Parameters
    ----------
    graph : PursuitGraph
        Who pursues whom.
    alpha : tuple of float
        Bearing angle of each agent in graph order, radians.
    mu : tuple of float
        CB control gain of each agent in graph order (> 0, 1/time).

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1,4>1", alpha=[1.0, 0.8, 1.3, 0.5])
    >>> s.n
    4
    """

    graph: PursuitGraph
    alpha: tuple[float, ...]
    mu: tuple[float, ...]

    def __post_init__(self) -> None:
        n = self.graph.n
        if len(self.alpha) != n or len(self.mu) != n:
            raise ParameterError(
                f"need {n} alphas and gains (agents {_label_list(self.graph)}), "
                f"got {len(self.alpha)} and {len(self.mu)}"
            )
        for i, (a, m) in enumerate(zip(self.alpha, self.mu, strict=True)):
            label = self.graph.label(i)
            if not math.isfinite(a):
                raise ParameterError(f"alpha for agent {label} is not finite ({a})")
            if not (math.isfinite(m) and m > 0):
                raise ParameterError(f"gain mu for agent {label} must be finite and > 0, got {m}")

    def __repr__(self) -> str:
        """Graph in the user's labels, alphas and gains (long lists cut short).

        Examples
        --------
        >>> from cbopt import cb_system
        >>> cb_system("1>2,2>1", alpha=[1.0, 2.0])
        CBSystem(PursuitGraph.from_string('1>2,2>1'), alpha=(1, 2), mu=(1, 1))
        """

        def values(v: tuple[float, ...]) -> str:
            return f"({', '.join(f'{x:.6g}' for x in v[:6])}{', ...' if len(v) > 6 else ''})"

        return f"CBSystem({self.graph!r}, alpha={values(self.alpha)}, mu={values(self.mu)})"

    @property
    def n(self) -> int:
        """Number of agents."""
        return self.graph.n

    @property
    def p(self) -> np.ndarray:
        """Model parameter vector ``[alpha; mu]`` (length 2n)."""
        return np.concatenate([self.alpha, self.mu])

    def alpha_of(self, label: Label) -> float:
        """Bearing angle of the agent with this label (radians)."""
        return self.alpha[self.graph.index(label)]

    def with_alpha(self, values: Mapping[Label, float]) -> CBSystem:
        """Return a copy with some agents' alphas replaced."""
        alpha = list(self.alpha)
        for label, value in values.items():
            alpha[self.graph.index(label)] = float(value)
        return CBSystem(self.graph, tuple(alpha), self.mu)

    def with_agent(self, label: Label, target: Label, alpha: float, mu: float = 1.0) -> CBSystem:
        """Return a copy with a new agent `label` pursuing `target`."""
        graph = self.graph.add_agent(label, target)
        return CBSystem(graph, (*self.alpha, float(alpha)), (*self.mu, float(mu)))

    def without_agent(self, label: Label, retarget: str = "reject") -> CBSystem:
        """Return a copy with agent `label` removed (see `PursuitGraph.remove_agent`)."""
        graph = self.graph.remove_agent(label, retarget=retarget)
        keep = [self.graph.index(lab) for lab in graph.labels]
        return CBSystem(graph, tuple(self.alpha[i] for i in keep), tuple(self.mu[i] for i in keep))


def cb_system(
    graph: PursuitGraph | str,
    alpha: Mapping[Label, float] | Sequence[float] | float,
    mu: Mapping[Label, float] | Sequence[float] | float = 1.0,
) -> CBSystem:
    """Build a `CBSystem` from a graph (or its string) and per-agent values.

    Parameters
    ----------
    graph : PursuitGraph or str
        The graph, or a spec like ``"1>2,2>3,3>1,4>1"``.
    alpha : mapping, sequence or float
        Bearing angles in radians: ``{label: value}`` covering every agent, a
        sequence in graph order, or one value for all (the per-agent rule of
        `cbopt.angles` and study files).
    mu : mapping, sequence or float, default 1.0
        CB gains, same forms as `alpha`.

    Examples
    --------
    >>> import math
    >>> s = cb_system("1>2,2>1,3>1", {1: math.pi / 3, 2: 2 * math.pi / 3, 3: 0.2})
    >>> round(s.alpha_of(3), 3)
    0.2
    """
    if isinstance(graph, str):
        graph = PursuitGraph.from_string(graph)
    return CBSystem(graph, _per_agent(graph, alpha, "alpha"), _per_agent(graph, mu, "mu"))


def _per_agent(
    graph: PursuitGraph, values: Mapping[Label, float] | Sequence[float] | float, name: str
) -> tuple[float, ...]:
    given = per_agent(values, graph.labels, name=name, where=name)
    return tuple(_as_float(value, name, label) for label, value in given.items())


def _as_float(value: object, name: str, label: object) -> float:
    try:
        out = float(value)  # type: ignore[arg-type]
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} for agent {label} is not a number: {value!r}") from exc
    if not math.isfinite(out):
        raise ParameterError(f"{name} for agent {label} is not finite ({out})")
    return out


def _label_list(graph: PursuitGraph) -> str:
    labels = [str(lab) for lab in graph.labels]
    return ", ".join(labels[:8]) + (", ..." if len(labels) > 8 else "")
