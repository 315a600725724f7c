"""Parameter values in study files: kinds and the typed tree every value is parsed into.

Every parameter has a *kind* that says what a value may look like:

========== ==============================================================
kind        accepted values
========== ==============================================================
angle       a number (radians) or an angle string: ``"pi/3"``, ``"30deg"``
number      a number or a unit-free expression: ``"2*pi"``, ``"1e-3"``
int         an integer
bool        ``true`` / ``false``
str         a string (``choice`` kinds: one of a fixed set)
label       an agent label (integer or string)
graph       a graph string such as ``"1>2,2>3,3>1,4>1"``
angles      per-agent angles: a list in agent order, a table ``{label = angle}``,
            or one angle for every agent
numbers     per-agent numbers, same forms
========== ==============================================================

Each value is parsed once, when the file is read, into a typed value that keeps
its key path: a `Scalar` (a TOML literal, its form and range checked at once, or
an expression tree of the grammar of `cbopt.angles`, evaluated per case with the
*study variables* bound: ``var.s`` in ``[fixed]`` or a sweep is ``s`` in an
expression), or a `PerAgent` value (read by the one per-agent rule of cbopt,
`cbopt._per_agent`, once the case's graph is known). Nothing is ever passed to
``eval``. The sweep values of `cbopt.study.sweeps` are calls of the same grammar:
sweep lists may be written ``"linspace(a, b, n)"`` (angles and numbers) or
``"range(a, b[, step])"`` (integers); random sweeps draw from ``"uniform(lo, hi)"``,
``"normal(m, s)"``, ``"integers(lo, hi)"`` (hi excluded) or ``"choice([v1, v2, ...])"``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

from .._angle_expr import is_bindable, parse_expression
from .._expr_tree import Expression, evaluate, free_names
from ..errors import ParameterError
from .errors import StudyError

if TYPE_CHECKING:
    from .registry import Param

__all__ = [
    "MAX_CASES",
    "SCALAR_KINDS",
    "VECTOR_KINDS",
    "PerAgent",
    "Scalar",
    "Value",
    "check_bounds",
    "check_form",
    "noun",
    "parse_value",
    "show",
]

MAX_CASES = 5_000_000
"""Most cases of one sweep (and values of one axis), checked before any list is built."""
SCALAR_KINDS = ("angle", "number", "int", "bool", "str", "label", "graph")
VECTOR_KINDS = ("angles", "numbers")
NUMERIC_KINDS = ("angle", "number", "int")
ELEMENT_KIND = {"angles": "angle", "numbers": "number"}
_NOUNS = {
    "angle": ("an angle", "angles"),
    "number": ("a number", "numbers"),
    "int": ("an integer", "integers"),
    "bool": ("true or false", "booleans"),
    "str": ("a string", "strings"),
    "label": ("an agent label", "agent labels"),
    "graph": ("a graph string", "graph strings"),
    "angles": ("per-agent angles (list or table)", "per-agent angle sets"),
    "numbers": ("per-agent numbers (list or table)", "per-agent number sets"),
}
_WORD = {"angle": "angle", "number": "number", "int": "integer"}
"""How the expression grammar names a value of a kind in its messages."""


def noun(kind: str, plural: bool = False) -> str:
    """How error messages name a value of this kind."""
    return _NOUNS[kind][1 if plural else 0]


def word(kind: str) -> str:
    """How expression errors name a value of this kind (``angle``, ``number``, ...)."""
    return _WORD.get(kind, "value")


def show(value: object) -> str:
    """A short TOML-like rendering of a bad value for an error message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_var_name(name: str) -> bool:
    """True if `name` can be a study variable (a name of the grammar other than pi)."""
    return is_bindable(name)


def is_number(v: object) -> bool:
    """A TOML integer or float (not a boolean)."""
    return isinstance(v, int | float) and not isinstance(v, bool)


def is_int(v: object) -> bool:
    """A TOML integer (not a boolean)."""
    return isinstance(v, int) and not isinstance(v, bool)


def _non_finite(v: object) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


def failed(path: str, exc: Exception) -> StudyError:
    """A `StudyError` at `path` for a parse or evaluation error."""
    return StudyError(f"{path}: {exc}")


# ------------------------------------------------------------------ forms
def check_form(kind: str, raw: object, choices: Sequence[str] = ()) -> str | None:
    """Why `raw` cannot be a value of `kind` (None if its form is fine).

    Numbers must be finite: TOML's ``nan`` and ``inf`` are refused here.
    """
    expected = f"expected {noun(kind)}, got {show(raw)}"
    if _non_finite(raw):
        return f"expected a finite number, got {show(raw)}"
    if kind in ("angle", "number"):
        return None if is_number(raw) or isinstance(raw, str) else expected
    if kind == "int":
        return None if is_int(raw) else expected
    if kind == "bool":
        return None if isinstance(raw, bool) else expected
    if kind in ("str", "graph"):
        if not isinstance(raw, str):
            return expected
        if choices and raw not in choices:
            return f"expected one of {', '.join(map(repr, choices))}, got {raw!r}"
        return None
    if kind == "label":
        return None if is_int(raw) or isinstance(raw, str) else expected
    entries = (
        enumerate(raw) if isinstance(raw, list) else raw.items() if isinstance(raw, dict) else ()
    )
    for key, v in entries:
        where = f"entry {key}" if isinstance(raw, list) else f"agent {key}"
        if not (is_number(v) or isinstance(v, str)):
            return f"{where}: expected a number or string, got {show(v)}"
        if _non_finite(v):
            return f"{where}: expected a finite number, got {show(v)}"
    if isinstance(raw, list | dict):
        return None
    return None if is_number(raw) or isinstance(raw, str) else expected


def check_bounds(param: Param, value: float | int, name: str) -> str | None:
    """Why the number `value` is out of `param`'s range (None if it is fine).

    Every number must be finite; ``positive`` means > 0; `minimum` and `maximum`
    are inclusive.
    """
    if not math.isfinite(value):
        return f"{name} must be finite, got {value}"
    if param.positive and not value > 0:
        return f"{name} must be > 0, got {value:g}"
    if param.minimum is not None and value < param.minimum:
        return f"{name} must be >= {param.minimum:g}, got {value:g}"
    if param.maximum is not None and value > param.maximum:
        return f"{name} must be <= {param.maximum:g}, got {value:g}"
    return None


def checked(param: Param, value: float | int, name: str, path: str) -> float | int:
    """`value` if it is finite and within `param`'s bounds (StudyError naming `path`)."""
    problem = check_bounds(param, value, name)
    if problem:
        raise StudyError(f"{path}: {problem}")
    return value


# ------------------------------------------------------------- the tree
@dataclass(frozen=True)
class Scalar:
    """One value of a scalar kind: a TOML literal, or an expression to evaluate per case.

    Attributes
    ----------
    kind : str
        One of `SCALAR_KINDS`.
    raw : object
        The value as written (a literal, or the expression's text).
    path : str
        Its key path in the study file.
    expr : Expression or None
        The parsed expression of an angle or number written as a string.
    """

    kind: str
    raw: object
    path: str
    expr: Expression | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """The study variables the value uses."""
        return () if self.expr is None else free_names(self.expr)

    def evaluate(self, variables: Mapping[str, float]) -> object:
        """The value with the study `variables` bound (StudyError naming the path)."""
        if self.expr is None:
            return float(self.raw) if self.kind in ("angle", "number") else self.raw  # type: ignore[arg-type]
        try:
            return evaluate(self.expr, variables)
        except ParameterError as exc:
            unbound = [n for n in self.names if n not in variables]
            hint = f" (study variables: {', '.join(sorted(variables)) or 'none'})"
            raise StudyError(f"{self.path}: {exc}{hint if unbound else ''}") from None


@dataclass(frozen=True)
class PerAgent:
    """A per-agent value as written: one `Scalar`, a tuple in agent order, or a table.

    `given` is read by the per-agent rule (`cbopt._per_agent.per_agent`) once the
    case's graph is known.
    """

    raw: object
    path: str
    given: Scalar | tuple[Scalar, ...] | Mapping[str, Scalar]


Value = Scalar | PerAgent


def element_param(param: Param) -> Param:
    """The `Param` of one agent's entry of a per-agent parameter."""
    return replace(param, kind=ELEMENT_KIND[param.kind], default=None, required=False)


def parse_value(param: Param, raw: object, path: str, name: str) -> Value:
    """The typed value of `raw` for `param` (StudyError naming `path` if it cannot be).

    Literals are checked for form and range here; expressions are parsed here
    and evaluated per case. `name` is how range errors name the parameter.
    """
    problem = check_form(param.kind, raw, param.choices)
    if problem:
        raise StudyError(f"{path}: {problem}")
    if param.kind in VECTOR_KINDS:
        entry = element_param(param)
        if isinstance(raw, list):
            given: object = tuple(
                parse_value(entry, v, f"{path}[{i}]", name) for i, v in enumerate(raw)
            )
        elif isinstance(raw, dict):
            given = {str(k): parse_value(entry, v, f"{path}.{k}", name) for k, v in raw.items()}
        else:
            given = parse_value(entry, raw, path, name)
        return PerAgent(raw, path, given)  # type: ignore[arg-type]
    if param.kind in ("angle", "number") and isinstance(raw, str):
        try:
            expr = parse_expression(raw, param.kind, names=True)
        except ParameterError as exc:
            raise failed(path, exc) from None
        return Scalar(param.kind, raw, path, expr)
    if param.kind in NUMERIC_KINDS:
        checked(param, raw, name, path)  # type: ignore[arg-type]
    return Scalar(param.kind, raw, path)
