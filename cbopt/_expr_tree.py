"""The typed tree of cbopt's expressions and its one evaluator.

Private module: `cbopt._angle_expr` parses text into this tree, and
`evaluate` gives its value. An `Expression` (a quantity: an arithmetic
expression and its unit) is built of `Number`, `Name`, `Negate` and `Chain`
nodes; a study's sweep calls add `Call`, `Items` and `String`. Evaluation is
IEEE double arithmetic, left to right, exactly as written; the only names are
``pi`` (``π``) and those the caller binds.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping
from dataclasses import dataclass
from typing import NamedTuple

from ._limits import short_text
from .errors import ParameterError

__all__ = [
    "Call",
    "Chain",
    "Context",
    "Expression",
    "Items",
    "Name",
    "Negate",
    "Node",
    "Number",
    "String",
    "evaluate",
    "free_names",
    "unknown_name",
]

PI_NAMES = frozenset({"pi", "π"})
UNITS = frozenset({"deg", "°", "rad"})
_INTEGER_RE = re.compile(r"[0-9]+")


class Context(NamedTuple):
    """What is being parsed, for error messages."""

    text: str
    kind: str

    def error(self, problem: str, hint: str = "") -> ParameterError:
        """A one-line error naming the problem and quoting the input."""
        return ParameterError(f"{problem} in {self.kind} {short_text(self.text)}{hint}")


# ---------------------------------------------------------------------------
# The tree
# ---------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class Number:
    """A decimal literal as written (``text``) and its value."""

    value: float
    text: str


@dataclass(frozen=True, slots=True)
class Name:
    """``pi``, ``π`` or a name the caller binds (a study variable)."""

    name: str
    pos: int


@dataclass(frozen=True, slots=True)
class Negate:
    """An odd number of unary minus signs (even ones cancel when parsed)."""

    operand: Node


@dataclass(frozen=True, slots=True)
class Chain:
    """``first op1 x1 op2 x2 ...``, left-associative (ops of one precedence level)."""

    first: Node
    rest: tuple[tuple[str, Node], ...]


Node = Number | Name | Negate | Chain


@dataclass(frozen=True, slots=True)
class Expression:
    """A quantity: an arithmetic expression and its unit.

    Attributes
    ----------
    body : Node
    unit : str or None
        ``"deg"``, ``"°"``, ``"rad"``, or None (radians for an angle).
    text : str
        The quantity as written.
    kind : str
        ``"angle"`` or ``"number"`` (what error messages call it).
    """

    body: Node
    unit: str | None
    text: str
    kind: str

    @property
    def integer(self) -> int | None:
        """The value if the quantity is an integer literal (``7``, ``-3``), else None."""
        body, sign = self.body, 1
        if isinstance(body, Negate):
            body, sign = body.operand, -1
        if self.unit is None and isinstance(body, Number) and _INTEGER_RE.fullmatch(body.text):
            return sign * int(body.text)
        return None


@dataclass(frozen=True, slots=True)
class String:
    """A quoted string argument (``'random'``)."""

    value: str
    text: str


@dataclass(frozen=True, slots=True)
class Items:
    """A bracketed list argument (``[1, 2, 3]``)."""

    items: tuple[Expression | String, ...]
    text: str


@dataclass(frozen=True, slots=True)
class Call:
    """``name(arg, ...)``: a sweep function or distribution of a study value."""

    name: str
    args: tuple[Expression | String | Items, ...]
    text: str


def free_names(expr: Expression) -> tuple[str, ...]:
    """The names other than pi that `expr` uses, in order of appearance.

    Examples
    --------
    >>> s, d = Name("s", 1), Name("d", 5)
    >>> free_names(Expression(Chain(s, (("+", d), ("-", s))), None, "s + d - s", "angle"))
    ('s', 'd')
    """
    out: dict[str, None] = {}
    stack: list[Node] = [expr.body]
    while stack:
        node = stack.pop()
        if isinstance(node, Name) and node.name not in PI_NAMES:
            out[node.name] = None
        elif isinstance(node, Negate):
            stack.append(node.operand)
        elif isinstance(node, Chain):
            stack += [x for _, x in reversed(node.rest)] + [node.first]
    return tuple(out)


# ---------------------------------------------------------------------------
# The evaluator
# ---------------------------------------------------------------------------


def unknown_name(ctx: Context, name: str, names: Mapping[str, float] | None) -> ParameterError:
    """The error for a name that is neither pi nor bound."""
    if name.lower() in PI_NAMES | UNITS:
        hint = f"; did you mean {name.lower()!r}?"
    else:
        hint = " (the only name allowed is 'pi')" if names is None else ""
    return ctx.error(f"unknown name {name!r}", hint)


def evaluate(expr: Expression, names: Mapping[str, float] | None = None) -> float:
    """The value of `expr` (radians for an angle), with `names` bound.

    Parameters
    ----------
    expr : Expression
        From `cbopt._angle_expr.parse_expression`, or an argument of a call.
    names : mapping of str to float, optional
        Values of the names `expr` may use besides pi (None: pi only).

    Raises
    ------
    ParameterError
        On a name that is neither pi nor in `names` (checked first:
        `free_names` lists them), division by zero or a result that is not finite.

    Examples
    --------
    >>> degrees = Expression(Chain(Name("s", 1), (("+", Number(1.0, "1")),)), "deg", "", "angle")
    >>> evaluate(degrees, {"s": 29.0}) == math.pi / 6
    True
    """
    ctx = Context(expr.text, expr.kind)
    for name in free_names(expr):  # an unbound name is the error, whatever else there is
        if names is None or name not in names:
            raise unknown_name(ctx, name, names)
    value = _value(expr.body, ctx, names)
    if expr.unit in ("deg", "°"):
        value = _finite(value * math.pi / 180.0, ctx)
    return float(value)


def _finite(value: float, ctx: Context) -> float:
    if not math.isfinite(value):
        raise ctx.error("result is not finite (overflow)")
    return value


def _value(node: Node, ctx: Context, names: Mapping[str, float] | None) -> float:
    if isinstance(node, Number):
        return node.value
    if isinstance(node, Name):
        if node.name in PI_NAMES:
            return math.pi
        return names[node.name]  # type: ignore[index]  (bound: checked in `evaluate`)
    if isinstance(node, Negate):
        return -_value(node.operand, ctx, names)
    value = _value(node.first, ctx, names)
    for op, operand in node.rest:
        rhs = _value(operand, ctx, names)
        if op == "+":
            value = value + rhs
        elif op == "-":
            value = value - rhs
        elif op == "*":
            value = value * rhs
        elif rhs == 0.0:
            raise ctx.error("division by zero")
        else:
            value = value / rhs
        value = _finite(value, ctx)
    return value
