"""The expression grammar of cbopt: a tokenizer and a parser to a typed tree.

Private module. Its users are `cbopt.angles` (angles and numbers on the command
line) and `cbopt.study.values` (values in study files): both parse with
`parse_expression` and evaluate with `evaluate`, so an angle means the same
everywhere. Nothing is ever passed to ``eval``; the only names are ``pi`` (``π``)
and the names a caller binds (a study's variables), the only calls those a caller
whitelists (a study's ``linspace``, ``range`` and distributions). The grammar::

    value    := call | quantity             (a study sweep value)
    call     := NAME "(" [arg ("," arg)*] ")"
    arg      := quantity | STRING | "[" [item ("," item)*] "]"
    item     := quantity | STRING
    quantity := expr [unit]                 unit := "deg" | "°" | "rad"
    expr     := term (("+" | "-") term)*
    term     := factor (("*" | "/") factor)*
    factor   := ("+" | "-") factor | atom
    atom     := NUMBER | NAME | "(" expr ")"

A unit applies to the whole expression before it and only angles take one. The
tree and its one evaluator, `evaluate` (re-exported here), are in
`cbopt._expr_tree`.
"""

from __future__ import annotations

import math
import re
from typing import NamedTuple

from ._expr_tree import PI_NAMES as PI_NAMES
from ._expr_tree import UNITS as UNITS
from ._expr_tree import (
    Call,
    Chain,
    Context,
    Expression,
    Items,
    Name,
    Negate,
    Node,
    Number,
    String,
    unknown_name,
)
from ._expr_tree import evaluate as evaluate
from ._limits import short_text
from .errors import ParameterError

__all__ = ["MAX_NESTING", "evaluate", "is_bindable", "parse_call", "parse_expression"]

MAX_NESTING = 100
"""Deepest parenthesis nesting the parser accepts (guards the recursion)."""

_NUMBER_RE = re.compile(r"(?:[0-9]+\.[0-9]*|\.[0-9]+|[0-9]+)(?:[eE][+-]?[0-9]+)?")
_NAME_RE = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_STRING_RE = re.compile(r"'[^']*'|\"[^\"]*\"")
_OPERATORS = "+-*/()"
_CALL_PUNCTUATION = ",[]"
_ENDS = ("end", ",", ")", "]")  # what may follow a quantity inside a call (kinds or ops)


# ---------------------------------------------------------------------------
# Tokenizer
# ---------------------------------------------------------------------------


class _Token(NamedTuple):
    """One lexical token: ``kind`` is num, name, unit, op, str, one of ``,[]``, or end."""

    kind: str
    text: str
    pos: int
    end: int


def _tokenize(ctx: Context, calls: bool) -> list[_Token]:
    """Split ``ctx.text`` into tokens, ending with an ``end`` token.

    Commas, brackets and quoted strings are tokens only where `calls` are parsed.
    """
    text, tokens, i = ctx.text, [], 0
    while i < len(text):
        ch = text[i]
        if ch.isspace():
            i += 1
        elif match := _NUMBER_RE.match(text, i):
            tokens.append(_Token("num", match.group(), i, match.end()))
            i = match.end()
        elif match := _NAME_RE.match(text, i):
            name = match.group()
            if name not in UNITS and name[:2] in PI_NAMES and name[2:] in UNITS:
                tokens.append(_Token("name", name[:2], i, i + 2))  # "pideg" is "pi deg"
                tokens.append(_Token("unit", name[2:], i + 2, match.end()))
            else:
                tokens.append(_Token("unit" if name in UNITS else "name", name, i, match.end()))
            i = match.end()
        elif ch in PI_NAMES or ch in UNITS:
            tokens.append(_Token("name" if ch in PI_NAMES else "unit", ch, i, i + 1))
            i += 1
        elif ch in _OPERATORS:
            if text.startswith("**", i):
                raise ctx.error("'**' (power) is not supported", "; write the product out")
            tokens.append(_Token("op", ch, i, i + 1))
            i += 1
        elif calls and ch in _CALL_PUNCTUATION:
            tokens.append(_Token(ch, ch, i, i + 1))
            i += 1
        elif calls and (match := _STRING_RE.match(text, i)):
            tokens.append(_Token("str", match.group(), i, match.end()))
            i = match.end()
        else:
            raise ctx.error(f"unexpected character {ch!r} at position {i + 1}")
    tokens.append(_Token("end", "", len(text), len(text)))
    return tokens


def _check_nesting(tokens: list[_Token], ctx: Context) -> None:
    """Raise if parentheses or brackets do not balance or nest too deep."""
    depth = 0
    for token in tokens:
        if token.text in "([" and token.kind in ("op", "["):
            depth += 1
            if depth > MAX_NESTING:
                raise ctx.error(f"parentheses nested more than {MAX_NESTING} deep")
        elif token.text in ")]" and token.kind in ("op", "]"):
            depth -= 1
            if depth < 0:
                raise ctx.error(
                    f"unbalanced parentheses (unmatched {token.text!r} at position {token.pos + 1})"
                )
    if depth > 0:
        raise ctx.error(f"unbalanced parentheses ({depth} missing ')')")


# ---------------------------------------------------------------------------
# Parser
# ---------------------------------------------------------------------------


class _Parser:
    """Build the tree of a token list by recursive descent; one instance per text."""

    def __init__(self, tokens: list[_Token], ctx: Context, names: bool) -> None:
        self.tokens = tokens
        self.ctx = ctx
        self.names = names  # other names than pi may be bound at evaluation
        self.i = 0

    @property
    def token(self) -> _Token:
        return self.tokens[self.i]

    def take(self) -> _Token:
        token = self.tokens[self.i]
        self.i += 1
        return token

    def at_op(self, ops: str) -> bool:
        return self.token.kind == "op" and self.token.text in ops

    def at_end(self, ends: tuple[str, ...]) -> bool:
        """Whether the token is one of `ends` (token kinds, or ``")"``)."""
        token = self.token
        return token.kind in ends or (token.kind == "op" and token.text in ends)

    def unexpected(self, expected: str, hint: str = "") -> ParameterError:
        token = self.token
        where = (
            "at the end" if token.kind == "end" else f"at {token.text!r} (position {token.pos + 1})"
        )
        return self.ctx.error("bad syntax", f": expected {expected} {where}{hint}")

    def chain(self, ops: str, operand) -> Node:
        first = operand()
        rest = []
        while self.at_op(ops):
            op = self.take().text
            rest.append((op, operand()))
        return Chain(first, tuple(rest)) if rest else first

    def expr(self) -> Node:
        return self.chain("+-", self.term)

    def term(self) -> Node:
        return self.chain("*/", self.factor)

    def factor(self) -> Node:
        negate = False
        while self.at_op("+-"):
            negate ^= self.take().text == "-"
        atom = self.atom()
        return Negate(atom) if negate else atom

    def atom(self) -> Node:
        token = self.token
        if token.kind == "num":
            self.take()
            value = float(token.text)
            if not math.isfinite(value):
                raise self.ctx.error(f"number {token.text!r} is too large (not finite)")
            return Number(value, token.text)
        if token.kind == "name":
            if not (self.names or token.text in PI_NAMES):
                raise unknown_name(self.ctx, token.text, None)  # nothing else can be bound
            self.take()
            return Name(token.text, token.pos)
        if self.at_op("("):
            self.take()
            inner = self.expr()
            if not self.at_op(")"):
                raise self.unexpected("an operator or ')'")
            self.take()
            return inner
        if token.kind == "unit":
            raise self.ctx.error(f"unit {token.text!r} without a value before it")
        raise self.unexpected("a number, 'pi' or '('")

    def quantity(self, ends: tuple[str, ...]) -> Expression:
        """``expr [unit]``, followed by one of the token kinds `ends`."""
        start = self.token.pos
        body = self.expr()
        token, unit = self.token, None
        if token.kind == "unit":
            if self.ctx.kind != "angle":
                raise self.ctx.error(f"unit {token.text!r} not allowed", "; give a plain number")
            unit = self.take().text
            if self.token.kind == "unit":
                raise self.ctx.error("more than one unit")
            if not self.at_end(ends):
                raise self.ctx.error(
                    f"unit {token.text!r} must come last, after the whole expression"
                )
        elif not self.at_end(ends):
            raise self.trailing(token)
        text = self.ctx.text[start : self.tokens[self.i - 1].end]
        return Expression(body, unit, text, self.ctx.kind)

    def trailing(self, token: _Token) -> ParameterError:
        """The error for a token where an operator or the end was expected."""
        if token.kind == "name" and token.text not in PI_NAMES:
            if not self.names or token.text.lower() in PI_NAMES | UNITS:
                return unknown_name(self.ctx, token.text, None if not self.names else {})
        previous = self.tokens[self.i - 1]
        if token.text == "(" and previous.kind == "name" and previous.end == token.pos:
            return self.ctx.error(f"unknown function {previous.text!r}", "; write + - * / only")
        hint = ""
        if token.kind in ("num", "name") or token.text == "(":
            hint = "; implicit multiplication is not supported, write e.g. '2*pi'"
        return self.unexpected("an operator", hint)

    def call(self) -> Call:
        start, name = self.token.pos, self.take().text
        self.take()  # "("
        args: list[Expression | String | Items] = []
        while not self.at_op(")"):
            if args:
                if self.token.kind != ",":
                    raise self.unexpected("',' or ')'")
                self.take()
            args.append(self.argument(lists=True))
        self.take()
        if self.token.kind != "end":
            raise self.unexpected(f"the end after {name}(...)")
        return Call(name, tuple(args), self.ctx.text[start : self.tokens[self.i - 1].end])

    def argument(self, lists: bool) -> Expression | String | Items:
        token = self.token
        if token.kind == "str":
            self.take()
            if not self.at_end(_ENDS):
                raise self.unexpected("',' after the string")
            return String(token.text[1:-1], token.text)
        if token.kind == "[" and lists:
            self.take()
            items: list[Expression | String] = []
            while self.token.kind != "]":
                if items:
                    if self.token.kind != ",":
                        raise self.unexpected("',' or ']'")
                    self.take()
                items.append(self.argument(lists=False))  # type: ignore[arg-type]
            end = self.take().end
            return Items(tuple(items), self.ctx.text[token.pos : end])
        return self.quantity(_ENDS)


def _start(text: object, kind: str, calls: bool) -> tuple[Context, list[_Token]]:
    if not isinstance(text, str):
        raise ParameterError(f"{kind} must be given as a string, got {type(text).__name__}")
    if not text.strip():
        raise ParameterError(f"{kind} {short_text(text)} is empty")
    ctx = Context(text, kind)
    tokens = _tokenize(ctx, calls)
    _check_nesting(tokens, ctx)
    return ctx, tokens


def parse_expression(text: str, kind: str = "angle", *, names: bool = False) -> Expression:
    """The tree of a quantity (an angle with an optional unit, or a number).

    Parameters
    ----------
    text : str
        The expression.
    kind : {"angle", "number"}
        Only angles take a unit; messages name the kind.
    names : bool
        Names other than ``pi`` will be bound at evaluation (study variables);
        without, a name after a value is refused at once as unknown.

    Raises
    ------
    ParameterError
        On empty text, bad syntax, unbalanced parentheses or a misplaced unit.
    """
    ctx, tokens = _start(text, kind, calls=False)
    return _Parser(tokens, ctx, names).quantity(("end",))


def parse_call(text: str, kind: str) -> Call | None:
    """The tree of ``name(arg, ...)``, or None if `text` is not written as a call.

    The caller decides which names and calls it accepts (and binds no names in
    the arguments: `evaluate` them without `names`, or read a bare word as text).

    Raises
    ------
    ParameterError
        If `text` starts like a call but is not valid (message names `kind`).
    """
    if not isinstance(text, str) or not re.match(r"\s*[A-Za-z_][A-Za-z0-9_]*\s*\(", text):
        return None
    ctx, tokens = _start(text, kind, calls=True)
    return _Parser(tokens, ctx, names=True).call()


def is_bindable(name: str) -> bool:
    """True if `name` parses as one name other than pi (it can be bound to a value).

    Examples
    --------
    >>> is_bindable("s"), is_bindable("pi"), is_bindable("pideg"), is_bindable("deg")
    (True, False, False, False)
    """
    if not isinstance(name, str) or not _NAME_RE.fullmatch(name):
        return False
    tokens = _tokenize(Context(name, "name"), calls=False)
    return len(tokens) == 2 and tokens[0].kind == "name" and name not in PI_NAMES
