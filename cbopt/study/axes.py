"""Sweep values: the axes of a grid or zip sweep and the distributions of a random one.

A ``grid`` or ``zip`` axis is a TOML list of values, ``"linspace(start, stop, count)"``
(angles and numbers; both ends included) or ``"range([start,] stop[, step])"``
(integers; stop excluded). A random sweep draws each parameter from
``"uniform(lo, hi)"``, ``"normal(mean, std)"``, ``"integers(lo, hi)"`` (hi
excluded) or ``"choice([v1, v2, ...])"``. Calls are parsed by the expression
grammar of `cbopt.angles` (`cbopt._angle_expr.parse_call`), with only these
names; their arguments are constant expressions. Each is parsed once into an
`Axis` or a `Distribution` whose size is known without building any list, and
an axis is checked against `MAX_CASES` and its parameter's range before any of
its values is made.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .._angle_expr import parse_call, parse_expression
from .._expr_tree import Call, Expression, Items, String, evaluate
from ..errors import ParameterError
from .errors import StudyError
from .values import (
    MAX_CASES,
    SCALAR_KINDS,
    Scalar,
    Value,
    check_bounds,
    check_form,
    failed,
    is_number,
    noun,
    parse_value,
    show,
    word,
)

if TYPE_CHECKING:
    from .registry import Param

__all__ = [
    "AXIS_CALLS",
    "DISTRIBUTIONS",
    "Axis",
    "Distribution",
    "IntRange",
    "Linspace",
    "Listed",
    "parse_axis",
    "parse_distribution",
]

AXIS_CALLS = {"linspace": ("angle", "number"), "range": ("int",)}
"""Functions that write a sweep axis, and the parameter kinds they give."""
DISTRIBUTIONS = {
    "uniform": ("angle", "number"),
    "normal": ("angle", "number"),
    "integers": ("int",),
    "choice": SCALAR_KINDS,
}
"""Distributions of a random sweep, and the parameter kinds they draw."""


def _call(raw: object, kind: str, path: str) -> Call | None:
    try:
        return parse_call(raw, word(kind))  # type: ignore[arg-type]
    except ParameterError as exc:
        raise failed(path, exc) from None


def _constant(arg: object, raw: object, path: str, usage: str) -> float:
    """The value of a constant expression argument."""
    if not isinstance(arg, Expression):
        raise StudyError(f"{path}: {usage}, got {raw!r}")
    try:
        return evaluate(arg)
    except ParameterError as exc:
        raise failed(path, exc) from None


def _integer(arg: object, path: str, what: str) -> int:
    value = arg.integer if isinstance(arg, Expression) else None
    if value is None:
        raise StudyError(f"{path}: {what} must be an integer, got {show(arg.text)}")  # type: ignore[union-attr]
    return value


def _span(n: int, lo: float, hi: float) -> str:
    return f"{n} values from {lo:.6g} to {hi:.6g}"


def describe(values: list) -> str:
    """A short description of an axis's values for the report and the manifest."""
    if len(values) > 3 and all(is_number(v) for v in values):
        return _span(len(values), min(values), max(values))
    return ", ".join(show(v) for v in values[:8]) + (", ..." if len(values) > 8 else "")


# ------------------------------------------------------------------ axes
@dataclass(frozen=True)
class Listed:
    """A TOML list of values (every axis has `path`, `size`, `values` and `describe`)."""

    path: str
    items: tuple[Value, ...] = ()

    @property
    def size(self) -> int:
        """Number of values."""
        return len(self.items)

    def values(self) -> list[Value]:
        """The values, each with its key path (``<path>[i]``)."""
        return list(self.items)

    def describe(self) -> str:
        """A short description (``"73 values from 0 to 6.28319"``)."""
        return describe([v.raw for v in self.items])


@dataclass(frozen=True)
class Linspace:
    """``linspace(start, stop, count)``: `count` evenly spaced numbers, both ends included."""

    path: str
    kind: str = "number"
    start: float = 0.0
    stop: float = 0.0
    count: int = 1

    @property
    def size(self) -> int:
        return self.count

    def numbers(self) -> list[float]:
        """The values as numbers (`numpy.linspace`)."""
        return np.linspace(self.start, self.stop, self.count).tolist()

    def values(self) -> list[Value]:
        return [Scalar(self.kind, v, f"{self.path}[{i}]") for i, v in enumerate(self.numbers())]

    def describe(self) -> str:
        if self.count > 3:
            return _span(self.count, min(self.start, self.stop), max(self.start, self.stop))
        return describe(self.numbers())


@dataclass(frozen=True)
class IntRange:
    """``range(start, stop, step)``: integers from `start`, `stop` excluded."""

    path: str
    start: int = 0
    stop: int = 0
    step: int = 1

    @property
    def size(self) -> int:
        if self.step > 0:
            return max(0, (self.stop - self.start + self.step - 1) // self.step)
        return max(0, (self.start - self.stop - self.step - 1) // -self.step)

    @property
    def last(self) -> int:
        """The last value (the range is not empty)."""
        return self.start + (self.size - 1) * self.step

    def values(self) -> list[Value]:
        span = range(self.start, self.stop, self.step)
        return [Scalar("int", v, f"{self.path}[{i}]") for i, v in enumerate(span)]

    def describe(self) -> str:
        if self.size > 3:
            return _span(self.size, min(self.start, self.last), max(self.start, self.last))
        return describe([v.raw for v in self.values()])


Axis = Listed | Linspace | IntRange
"""The values of one swept parameter."""


def parse_axis(param: Param, raw: object, path: str, name: str) -> Axis:
    """The axis `raw` writes for `param`: a list, ``linspace(...)`` or ``range(...)``.

    Its size and the range of its values are checked here (`name` is how range
    errors name the parameter), without building any list.
    """
    call = _call(raw, param.kind, path)
    if call is not None and call.name in AXIS_CALLS:
        if param.kind not in AXIS_CALLS[call.name]:
            needs = "angles or numbers" if call.name == "linspace" else "integers"
            raise StudyError(
                f"{path}: {call.name}(...) needs {needs}, not {noun(param.kind, True)}"
            )
        axis = (
            _linspace(param, call, raw, path)
            if call.name == "linspace"
            else _range(call, raw, path)
        )
        _check_axis(param, axis, name)
        return axis
    if not isinstance(raw, list):
        forms = " or 'linspace(a, b, n)'" if param.kind in ("angle", "number") else ""
        forms = " or 'range(a, b)'" if param.kind == "int" else forms
        raise StudyError(
            f"{path}: expected a list of {noun(param.kind, True)}{forms}, got {show(raw)}"
        )
    if not raw:
        raise StudyError(f"{path}: the list is empty")
    return Listed(
        path, tuple(parse_value(param, v, f"{path}[{i}]", name) for i, v in enumerate(raw))
    )


def _linspace(param: Param, call: Call, raw: object, path: str) -> Linspace:
    if len(call.args) != 3:
        raise StudyError(f"{path}: linspace takes (start, stop, count), got {raw!r}")
    usage = "linspace takes (start, stop, count)"
    lo, hi = (_constant(a, raw, path, usage) for a in call.args[:2])
    n = _integer(call.args[2], path, "the count of linspace")
    if not 1 <= n <= MAX_CASES:
        raise StudyError(f"{path}: linspace count must be in 1..{MAX_CASES}, got {n}")
    return Linspace(path, param.kind, lo, hi, n)


def _range(call: Call, raw: object, path: str) -> IntRange:
    args = [_integer(a, path, "range bounds") for a in call.args]
    if not 1 <= len(args) <= 3 or (len(args) == 3 and args[2] == 0):
        raise StudyError(f"{path}: range takes (stop), (start, stop) or (start, stop, step)")
    axis = IntRange(path, *([0, *args] if len(args) == 1 else args))
    if not axis.size:
        raise StudyError(f"{path}: {show(raw)} is empty")
    if axis.size > MAX_CASES:
        raise StudyError(f"{path}: {show(raw)} has {axis.size} values (at most {MAX_CASES})")
    return axis


def _check_axis(param: Param, axis: Linspace | IntRange, name: str) -> None:
    """Refuse values out of `param`'s range: the ends decide (the values are monotone)."""
    ends = (axis.start, axis.stop) if isinstance(axis, Linspace) else (axis.start, axis.last)
    if all(check_bounds(param, v, name) is None for v in ends):
        return
    for value in axis.values():  # the first value out of range, to name its index
        problem = check_bounds(param, value.raw, name)  # type: ignore[arg-type]
        if problem:
            raise StudyError(f"{value.path}: {problem}")


# ---------------------------------------------------------- distributions
@dataclass(frozen=True)
class Distribution:
    """A random-sweep distribution: ``uniform``, ``normal``, ``integers`` or ``choice``.

    Attributes
    ----------
    name : str
    args : tuple
        ``(lo, hi)``, ``(mean, std)``, ``(lo, hi)``, or the `Scalar` choices.
    kind : str
        The kind of the values drawn.
    text : str
        The distribution as written.
    path : str
        Its key path.
    """

    name: str
    args: tuple
    kind: str = "number"
    text: str = ""
    path: str = ""

    def sample(self, rng: np.random.Generator, n: int) -> list:
        """`n` draws from `rng`: Python numbers, or the chosen `Scalar` values."""
        if self.name == "uniform":
            return rng.uniform(self.args[0], self.args[1], n).tolist()
        if self.name == "normal":
            return rng.normal(self.args[0], self.args[1], n).tolist()
        if self.name == "integers":
            return [int(v) for v in rng.integers(self.args[0], self.args[1], n)]
        picks = rng.integers(0, len(self.args), n)
        return [self.args[int(i)] for i in picks]


def parse_distribution(param: Param, raw: object, path: str) -> Distribution:
    """Read a random-sweep entry such as ``"uniform(0, pi)"``."""
    kind = param.kind
    call = _call(raw, kind, path)
    names = ", ".join(f"{d}(...)" for d, kinds in DISTRIBUTIONS.items() if kind in kinds)
    if call is None or call.name not in DISTRIBUTIONS:
        raise StudyError(f"{path}: expected a distribution ({names}), got {show(raw)}")
    if kind not in DISTRIBUTIONS[call.name]:
        raise StudyError(f"{path}: {call.name}(...) cannot draw {noun(kind, True)}; use {names}")
    if call.name == "choice":
        return Distribution("choice", _choices(param, call, path), kind, str(raw), path)
    if len(call.args) != 2:
        raise StudyError(f"{path}: {call.name} takes two arguments, got {raw!r}")
    if call.name == "integers":
        lo, hi = (_integer(a, path, "integers bounds") for a in call.args)
        if hi <= lo:
            raise StudyError(f"{path}: integers(lo, hi) needs hi > lo, got {raw!r}")
        return Distribution("integers", (lo, hi), kind, str(raw), path)
    usage = f"{call.name} takes two numbers"
    a, b = (_constant(arg, raw, path, usage) for arg in call.args)
    if call.name == "uniform" and b < a:
        raise StudyError(f"{path}: uniform(lo, hi) needs hi >= lo, got {raw!r}")
    if call.name == "normal" and b < 0:
        raise StudyError(f"{path}: normal(mean, std) needs std >= 0, got {raw!r}")
    return Distribution(call.name, (a, b), kind, str(raw), path)


def _choices(param: Param, call: Call, path: str) -> tuple[Scalar, ...]:
    if len(call.args) != 1 or not isinstance(call.args[0], Items):
        given = ", ".join(a.text for a in call.args)
        raise StudyError(f"{path}: choice takes a list, e.g. choice([1, 2, 3]), got {given!r}")
    items = call.args[0].items
    if not items:
        raise StudyError(f"{path}: choice([...]) is empty")
    return tuple(_choice(param, item, path) for item in items)


def _choice(param: Param, item: Expression | String, path: str) -> Scalar:
    """One choice: a string, an integer, true/false, a constant expression, or a word."""
    kind = param.kind
    value: object = item.value if isinstance(item, String) else item.text
    if isinstance(item, String) and kind in ("angle", "number"):
        try:
            expr = parse_expression(item.value, kind, names=True)
        except ParameterError as exc:
            raise failed(path, exc) from None
        return Scalar(kind, item.value, path, expr)
    if isinstance(item, Expression):
        if kind in ("int", "label") and item.integer is not None:
            value = item.integer
        elif kind == "bool" and item.text in ("true", "false"):
            value = item.text == "true"
        elif kind in ("angle", "number"):
            value = _constant(item, item.text, path, "choice takes values")
    problem = check_form(kind, value, param.choices)
    if problem:
        raise StudyError(f"{path}: in choice: {problem}")
    return Scalar(kind, value, path)  # its range is checked per case, as every draw's
