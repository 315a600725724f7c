"""Closed-form boundaries drawn over study maps.

A boundary is a function ``f(x, y)`` of the map's two axes whose zero set is
the boundary, plus what the axes must mean for it to apply: before drawing,
the report checks on the stored cases that the map's x and y really are the
boundary's quantities (so the curve is never overlaid on the wrong plane).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from ..angles import wrap

__all__ = [
    "BOUNDARIES",
    "Boundary",
]


@dataclass(frozen=True)
class Boundary:
    """A closed-form boundary ``f(x, y) = 0``.

    Attributes
    ----------
    name : str
        What ``boundary = "..."`` in a plot table names.
    label : str
        Legend text.
    graph : str
        The graph it is derived for.
    f : callable
        ``f(x, y)`` on arrays (the boundary is ``f = 0``).
    x_of, y_of : callable
        A case's x and y (from its resolved parameters) as the boundary means them.
    periodic : bool
        x and y are angles: compare them modulo 2 pi.
    note : str
        Which side is which.
    """

    name: str
    label: str
    graph: str
    f: Callable[[np.ndarray, np.ndarray], np.ndarray]
    x_of: Callable[[Mapping[str, float]], float]
    y_of: Callable[[Mapping[str, float]], float]
    periodic: bool = True
    note: str = ""

    def mismatch(self, params: list[Mapping], x: str, y: str) -> str | None:
        """Why this boundary does not fit a map of `x` against `y` (None if it does)."""
        for p in params:
            if p.get("graph") != self.graph:
                return f"it holds for graph {self.graph}, not {p.get('graph')}"
            for axis, want in ((x, self.x_of(p)), (y, self.y_of(p))):
                d = float(p[axis]) - want
                if self.periodic:
                    d = wrap(d)
                if abs(d) > 1e-9:
                    return f"{axis} is not the boundary's axis quantity"
        return None


def _prop41(s: np.ndarray, a3: np.ndarray) -> np.ndarray:
    return 2.0 * np.cos(s - a3) + np.cos(a3)


BOUNDARIES: dict[str, Boundary] = {
    "prop4.1": Boundary(
        "prop4.1",
        "Prop 4.1: 2cos(α1+α2−α3) + cos α3 = 0",
        "1>2,2>1,3>1",
        _prop41,
        lambda p: p["alpha.1"] + p["alpha.2"],
        lambda p: p["alpha.3"],
        note="the pure-shape equilibrium is stable where 2cos(α1+α2−α3) + cos α3 < 0",
    ),
}
