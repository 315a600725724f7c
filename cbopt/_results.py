"""The vocabulary every cbopt result shares (private module).

A result that can fail has, on top of its domain fields, ``success`` (bool),
``message`` (str) and ``stats``, a read-only mapping of how it was obtained
(solver settings, counts, timings). Results are frozen dataclasses with
read-only arrays; their mappings are made read-only here (`read_only`, nested
mappings too) and turned back into plain dicts for JSON (`plain`).
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

__all__ = ["brief", "freeze_arrays", "graph_text", "plain", "read_only"]


def read_only(mapping: Mapping | None) -> MappingProxyType:
    """A read-only copy of `mapping` (nested mappings read-only too).

    Examples
    --------
    >>> m = read_only({"rtol": 1e-8, "integrator": {"method": "cvodes"}})
    >>> m["integrator"]["method"]
    'cvodes'
    >>> m["rtol"] = 1.0
    Traceback (most recent call last):
    ...
    TypeError: 'mappingproxy' object does not support item assignment
    """
    if mapping is None:
        return MappingProxyType({})
    return MappingProxyType(
        {k: read_only(v) if isinstance(v, Mapping) else v for k, v in mapping.items()}
    )


def plain(value: Any) -> Any:
    """`value` with every mapping (read-only ones too) a plain dict, for JSON.

    Examples
    --------
    >>> plain(read_only({"a": {"b": 1}}))
    {'a': {'b': 1}}
    """
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, list):
        return [plain(v) for v in value]
    return value


def freeze_arrays(obj: object, *names: str) -> None:
    """Replace the named numpy array attributes of `obj` by read-only views.

    Views, so an array the caller passed in stays writable for the caller.
    For frozen dataclasses, in ``__post_init__``.
    """
    for name in names:
        value = getattr(obj, name)
        if isinstance(value, np.ndarray):
            view = value.view()
            view.flags.writeable = False
            object.__setattr__(obj, name, view)


def brief(name: str, **fields: object) -> str:
    """A short repr ``Name(key=value, ...)``: long text cut to 60 characters.

    Examples
    --------
    >>> brief("Trajectory", status="success", samples=11)
    "Trajectory(status='success', samples=11)"
    """
    parts = []
    for key, value in fields.items():
        if isinstance(value, str):
            shown = repr(value if len(value) <= 60 else value[:57] + "...")
        elif isinstance(value, float):
            shown = f"{value:.6g}"
        else:
            shown = repr(value)
        parts.append(f"{key}={shown}")
    return f"{name}({', '.join(parts)})"


def graph_text(graph) -> str:
    """A `cbopt.graph.PursuitGraph` for a repr: its arcs up to 12 agents, else its size."""
    return graph.to_string() if graph.n <= 12 else f"{graph.n} agents"
