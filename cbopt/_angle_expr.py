"""Tokenizer and evaluating parser for angle expressions.

Private module; the public API is `cbopt.angles`.

A small recursive-descent parser that evaluates as it parses; nothing is ever passed to
``eval``. The grammar and the unit rules are in the `cbopt.angles` module docstring.
`cbopt.angles` builds `parse_angle` and `parse_number` on `_evaluate` and re-exports
`MAX_NESTING`.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

from ._limits import short_text
from .errors import ParameterError

MAX_NESTING = 100
"""Deepest parenthesis nesting the parser accepts (guards the recursion)."""

_PI_NAMES = frozenset({"pi", "π"})
_UNITS = frozenset({"deg", "°", "rad"})
_NUMBER_RE = re.compile(r"(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_OPERATORS = "+-*/()"


# ---------------------------------------------------------------------------
# Tokenizer
# ---------------------------------------------------------------------------


class _Token(NamedTuple):
    """One lexical token: ``kind`` is num, name, unit, op or end."""

    kind: str
    text: str
    pos: int
    value: float = 0.0


class _Context(NamedTuple):
    """What is being parsed, for error messages."""

    text: str
    kind: str  # "angle" or "number"

    def error(self, problem: str, hint: str = "") -> ParameterError:
        """Build a one-line error naming the problem and quoting the input."""
        message = f"{problem} in {self.kind} {short_text(self.text)}"
        return ParameterError(f"{message}{hint}")


def _tokenize(ctx: _Context) -> list[_Token]:
    """Split ``ctx.text`` into tokens, ending with an ``end`` token."""
    text = ctx.text
    tokens: list[_Token] = []
    i = 0
    while i < len(text):
        ch = text[i]
        if ch.isspace():
            i += 1
            continue
        if match := _NUMBER_RE.match(text, i):
            literal = match.group()
            tokens.append(_Token("num", literal, i, float(literal)))
            i = match.end()
        elif match := _NAME_RE.match(text, i):
            name = match.group()
            if name not in _UNITS and name[:2] in _PI_NAMES and name[2:] in _UNITS:
                tokens.append(_Token("name", name[:2], i))  # "pideg" is "pi deg"
                tokens.append(_Token("unit", name[2:], i + 2))
            else:
                tokens.append(_Token("unit" if name in _UNITS else "name", name, i))
            i = match.end()
        elif ch in _PI_NAMES:
            tokens.append(_Token("name", ch, i))
            i += 1
        elif ch in _UNITS:
            tokens.append(_Token("unit", ch, i))
            i += 1
        elif ch in _OPERATORS:
            if text.startswith("**", i):
                raise ctx.error("'**' (power) is not supported", "; write the product out")
            tokens.append(_Token("op", ch, i))
            i += 1
        else:
            raise ctx.error(f"unexpected character {ch!r} at position {i + 1}")
    tokens.append(_Token("end", "", len(text)))
    return tokens


def _check_parentheses(tokens: list[_Token], ctx: _Context) -> None:
    """Raise if the parentheses in ``tokens`` do not balance."""
    depth = 0
    for token in tokens:
        if token.text == "(" and token.kind == "op":
            depth += 1
            if depth > MAX_NESTING:
                raise ctx.error(f"parentheses nested more than {MAX_NESTING} deep")
        elif token.text == ")" and token.kind == "op":
            depth -= 1
            if depth < 0:
                raise ctx.error(
                    f"unbalanced parentheses (unmatched ')' at position {token.pos + 1})"
                )
    if depth > 0:
        raise ctx.error(f"unbalanced parentheses ({depth} missing ')')")


# ---------------------------------------------------------------------------
# Recursive-descent parser (evaluates as it parses)
# ---------------------------------------------------------------------------


class _Parser:
    """Evaluate a token list by recursive descent; one instance per call."""

    def __init__(self, tokens: list[_Token], ctx: _Context) -> None:
        self.tokens = tokens
        self.ctx = ctx
        self.i = 0

    @property
    def token(self) -> _Token:
        return self.tokens[self.i]

    def _take(self) -> _Token:
        token = self.tokens[self.i]
        self.i += 1
        return token

    def _at_op(self, ops: str) -> bool:
        return self.token.kind == "op" and self.token.text in ops

    def _checked(self, value: float) -> float:
        if not math.isfinite(value):
            raise self.ctx.error("result is not finite (overflow)")
        return value

    def _unexpected(self, expected: str) -> ParameterError:
        token = self.token
        if token.kind == "end":
            where = "at the end"
        else:
            where = f"at {token.text!r} (position {token.pos + 1})"
        return self.ctx.error("bad syntax", f": expected {expected} {where}")

    def unknown_name(self, name: str) -> ParameterError:
        if name.lower() in _PI_NAMES | _UNITS:
            hint = f"; did you mean {name.lower()!r}?"
        else:
            hint = " (the only name allowed is 'pi')"
        return self.ctx.error(f"unknown name {name!r}", hint)

    def expr(self) -> float:
        value = self.term()
        while self._at_op("+-"):
            op = self._take().text
            rhs = self.term()
            value = self._checked(value + rhs if op == "+" else value - rhs)
        return value

    def term(self) -> float:
        value = self.factor()
        while self._at_op("*/"):
            op = self._take().text
            rhs = self.factor()
            if op == "*":
                value = self._checked(value * rhs)
            elif rhs == 0.0:
                raise self.ctx.error("division by zero")
            else:
                value = self._checked(value / rhs)
        return value

    def factor(self) -> float:
        negate = False
        while self._at_op("+-"):
            negate ^= self._take().text == "-"
        value = self.atom()
        return -value if negate else value

    def atom(self) -> float:
        token = self.token
        if token.kind == "num":
            self._take()
            if not math.isfinite(token.value):
                raise self.ctx.error(f"number {token.text!r} is too large (not finite)")
            return token.value
        if token.kind == "name":
            if token.text not in _PI_NAMES:
                raise self.unknown_name(token.text)
            self._take()
            return math.pi
        if self._at_op("("):
            self._take()
            value = self.expr()
            if not self._at_op(")"):
                raise self._unexpected("an operator or ')'")
            self._take()
            return value
        if token.kind == "unit":
            raise self.ctx.error(f"unit {token.text!r} without a value before it")
        raise self._unexpected("a number, 'pi' or '('")


def _evaluate(text: str, kind: str, allow_unit: bool) -> float:
    """Parse and evaluate ``text``; shared body of the public parsers."""
    if not isinstance(text, str):
        raise ParameterError(f"{kind} must be given as a string, got {type(text).__name__}")
    ctx = _Context(text, kind)
    if not text.strip():
        raise ParameterError(f"{kind} {short_text(text)} is empty")
    tokens = _tokenize(ctx)
    _check_parentheses(tokens, ctx)
    parser = _Parser(tokens, ctx)
    value = parser.expr()
    token = parser.token
    if token.kind == "unit":
        if not allow_unit:
            raise ctx.error(f"unit {token.text!r} not allowed", "; give a plain number")
        parser._take()
        if parser.token.kind == "unit":
            raise ctx.error("more than one unit")
        if parser.token.kind != "end":
            raise ctx.error(f"unit {token.text!r} must come last, after the whole expression")
        if token.text != "rad":
            value = parser._checked(value * math.pi / 180.0)
    elif token.kind == "name" and token.text not in _PI_NAMES:
        raise parser.unknown_name(token.text)
    elif token.kind != "end":
        error = parser._unexpected("an operator")
        if token.kind in ("num", "name") or token.text == "(":
            hint = "; implicit multiplication is not supported, write e.g. '2*pi'"
            error = ParameterError(f"{error}{hint}")
        raise error
    return float(value)
