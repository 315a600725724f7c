"""JSON helpers shared by the planner, the workers and the exports.

Case ids hash *canonical* JSON: keys sorted, no whitespace, floats written by
``repr`` (shortest round-trip form), non-finite numbers refused.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Mapping

import numpy as np

__all__ = [
    "canonical",
    "case_id",
    "dumps",
    "flatten",
    "select",
    "to_jsonable",
]


_PLAIN = frozenset({str, int, bool, type(None)})
"""Types that are JSON as they are (the common case, checked first)."""


def to_jsonable(obj):
    """Plain JSON types: numpy scalars and arrays unwrapped, tuples as lists.

    Dictionary keys become strings; non-finite floats (``inf``, ``nan``) become
    ``None`` so the JSON is standard.
    """
    kind = type(obj)
    if kind is float:
        return obj if math.isfinite(obj) else None
    if kind in _PLAIN:
        return obj
    if kind is dict or isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, np.generic):
        return to_jsonable(obj.item())
    if isinstance(obj, complex):
        return [to_jsonable(obj.real), to_jsonable(obj.imag)]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def dumps(obj) -> str:
    """Compact JSON of `obj` (after `to_jsonable`), key order kept."""
    return json.dumps(to_jsonable(obj), separators=(",", ":"), allow_nan=False)


def canonical(obj) -> str:
    """Canonical JSON: sorted keys, compact, standard numbers only."""
    return json.dumps(to_jsonable(obj), sort_keys=True, separators=(",", ":"), allow_nan=False)


def case_id(task: str, version: str, params: Mapping[str, object]) -> str:
    """Stable id of a case: first 16 hex digits of sha256 of canonical JSON.

    The hash covers the task's name and version and the resolved parameters
    (metadata keys ``tag`` excluded).

    Examples
    --------
    >>> case_id("simulate", "1", {"seed": 0}) == case_id("simulate", "1", {"seed": 0})
    True
    >>> case_id("simulate", "1", {"seed": 0}) == case_id("simulate", "2", {"seed": 0})
    False
    """
    hashed = {k: v for k, v in params.items() if k != "tag"}
    text = canonical({"task": task, "version": str(version), "params": hashed})
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def flatten(obj: Mapping, prefix: str = "") -> dict:
    """Nested dictionaries to one level with dotted keys (lists are kept as values)."""
    out: dict = {}
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, Mapping) and value:
            out.update(flatten(value, name + "."))
        else:
            out[name] = value
    return out


def select(flat: Mapping[str, object], metrics: tuple[str, ...]) -> dict:
    """The entries of a flattened result named by `metrics` (a name or a prefix).

    ``"numbers"`` selects every ``numbers.*`` key. With no metrics, everything.
    """
    if not metrics:
        return dict(flat)
    out = {}
    for m in metrics:
        for key, value in flat.items():
            if key == m or key.startswith(m + "."):
                out[key] = value
    return out
