"""Parameter values in study files: kinds, expressions, ranges, distributions.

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

Expressions use the grammar of `cbopt.angles` and may name *study variables*
(``var.s`` in ``[fixed]`` or a sweep is ``s`` in an expression): the value is
substituted as a parenthesised exact literal before parsing, so nothing is
ever passed to ``eval``. Sweep lists may be written ``"linspace(a, b, n)"``
(angles and numbers) or ``"range(a, b[, step])"`` (integers); random sweeps draw
from ``"uniform(lo, hi)"``, ``"normal(m, s)"``, ``"integers(lo, hi)"`` (hi
excluded) or ``"choice([v1, v2, ...])"``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..angles import parse_angle, parse_number
from ..errors import ParameterError
from .errors import StudyError

if TYPE_CHECKING:
    from .registry import Param

MAX_CASES = 5_000_000
"""Most cases of one sweep (and values of one axis), checked before any list is built."""
SCALAR_KINDS = ("angle", "number", "int", "bool", "str", "label", "graph")
VECTOR_KINDS = ("angles", "numbers")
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
_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_RESERVED = frozenset({"pi", "deg", "rad"})
_CALL = re.compile(r"^\s*([a-z]+)\s*\((.*)\)\s*$", re.DOTALL)


def noun(kind: str, plural: bool = False) -> str:
    """How error messages name a value of this kind."""
    return _NOUNS[kind][1 if plural else 0]


def show(value: object) -> str:
    """A short TOML-like rendering of a bad value for an error message."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, dict):
        return "a table"
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def check_var_name(name: str) -> bool:
    """True if `name` can be a study variable (an identifier other than pi, deg, rad)."""
    return bool(_NAME.fullmatch(name)) and name not in _RESERVED


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _non_finite(v: object) -> bool:
    return isinstance(v, float) and not math.isfinite(v)


# ------------------------------------------------------------------ forms
def check_form(kind: str, raw: object, path: str, choices: Sequence[str] = ()) -> str | None:
    """Why `raw` cannot be a value of `kind` (None if its form is fine).

    Numbers must be finite: TOML's ``nan`` and ``inf`` are refused here.
    """
    expected = f"expected {noun(kind)}, got {show(raw)}"
    if _non_finite(raw):
        return f"expected a finite number, got {show(raw)}"
    if kind in ("angle", "number"):
        return None if _is_number(raw) or isinstance(raw, str) else expected
    if kind == "int":
        return None if isinstance(raw, int) and not isinstance(raw, bool) else expected
    if kind == "bool":
        return None if isinstance(raw, bool) else expected
    if kind in ("str", "graph"):
        if not isinstance(raw, str):
            return expected
        if choices and raw not in choices:
            return f"expected one of {', '.join(map(repr, choices))}, got {raw!r}"
        return None
    if kind == "label":
        ok = (isinstance(raw, int) and not isinstance(raw, bool)) or isinstance(raw, str)
        return None if ok else expected
    # per-agent sets
    entries = (
        enumerate(raw) if isinstance(raw, list) else raw.items() if isinstance(raw, dict) else ()
    )
    for key, v in entries:
        where = f"entry {key}" if isinstance(raw, list) else f"agent {key}"
        if not (_is_number(v) or isinstance(v, str)):
            return f"{where}: expected a number or string, got {show(v)}"
        if _non_finite(v):
            return f"{where}: expected a finite number, got {show(v)}"
    if isinstance(raw, list | dict):
        return None
    return None if _is_number(raw) or isinstance(raw, str) else expected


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


def check_literal(param: Param, raw: object, name: str, path: str) -> str | None:
    """`check_form`, then `check_bounds` for a number written as a number."""
    problem = check_form(param.kind, raw, path, param.choices)
    if problem is None and _is_number(raw) and param.kind in ("angle", "number", "int"):
        problem = check_bounds(param, raw, name)
    return problem


# ------------------------------------------------------------ evaluation
def _substitute(text: str, variables: Mapping[str, float]) -> str:
    if not variables:
        return text
    return _NAME.sub(
        lambda m: f"({variables[m.group()]!r})" if m.group() in variables else m.group(), text
    )


def evaluate_expr(text: str, kind: str, variables: Mapping[str, float], path: str) -> float:
    """An angle or number expression with study variables substituted."""
    parse = parse_angle if kind == "angle" else parse_number
    try:
        return parse(_substitute(text, variables))
    except ParameterError as exc:
        hint = ""
        if "unknown name" in str(exc):
            names = ", ".join(sorted(variables)) or "none"
            hint = f" (study variables: {names})"
        raise StudyError(f"{path}: {exc}{hint}") from exc


def evaluate_scalar(
    kind: str, raw: object, path: str, variables: Mapping[str, float]
) -> float | int | bool | str:
    """The value of a scalar parameter (forms already checked)."""
    if kind in ("angle", "number"):
        return float(raw) if _is_number(raw) else evaluate_expr(raw, kind, variables, path)
    return raw  # type: ignore[return-value]


# ------------------------------------------------------------ sweep lists
def _split_args(text: str) -> list[str]:
    parts, depth, start = [], 0, 0
    for i, ch in enumerate(text):
        depth += ch in "(["
        depth -= ch in ")]"
        if ch == "," and depth == 0:
            parts.append(text[start:i].strip())
            start = i + 1
    parts.append(text[start:].strip())
    return parts


def _call(raw: object) -> tuple[str, list[str]] | None:
    if not isinstance(raw, str):
        return None
    m = _CALL.match(raw)
    return (m.group(1), _split_args(m.group(2))) if m else None


def _int_arg(text: str, path: str, what: str) -> int:
    if not re.fullmatch(r"[+-]?[0-9]{1,30}", text.strip()):
        raise StudyError(f"{path}: {what} must be an integer, got {show(text)}")
    return int(text)


def expand_list(kind: str, raw: object, path: str, choices: Sequence[str] = ()) -> list:
    """The values of a sweep axis: a list, ``linspace(a, b, n)`` or ``range(a, b[, s])``."""
    call = _call(raw)
    if call and call[0] == "linspace":
        if kind not in ("angle", "number"):
            raise StudyError(
                f"{path}: linspace(...) needs angles or numbers, not {noun(kind, True)}"
            )
        args = call[1]
        if len(args) != 3:
            raise StudyError(f"{path}: linspace takes (start, stop, count), got {raw!r}")
        lo, hi = (evaluate_expr(a, kind, {}, path) for a in args[:2])
        n = _int_arg(args[2], path, "the count of linspace")
        if not 1 <= n <= MAX_CASES:
            raise StudyError(f"{path}: linspace count must be in 1..{MAX_CASES}, got {n}")
        return np.linspace(lo, hi, n).tolist()
    if call and call[0] == "range":
        if kind != "int":
            raise StudyError(f"{path}: range(...) needs integers, not {noun(kind, True)}")
        args = [_int_arg(a, path, "range bounds") for a in call[1]]
        if not 1 <= len(args) <= 3 or (len(args) == 3 and args[2] == 0):
            raise StudyError(f"{path}: range takes (stop), (start, stop) or (start, stop, step)")
        span = range(*args)
        if not span:
            raise StudyError(f"{path}: {show(raw)} is empty")
        if len(span) > MAX_CASES:
            raise StudyError(f"{path}: {show(raw)} has {len(span)} values (at most {MAX_CASES})")
        return list(span)
    if not isinstance(raw, list):
        forms = " or 'linspace(a, b, n)'" if kind in ("angle", "number") else ""
        forms = " or 'range(a, b)'" if kind == "int" else forms
        raise StudyError(f"{path}: expected a list of {noun(kind, True)}{forms}, got {show(raw)}")
    if not raw:
        raise StudyError(f"{path}: the list is empty")
    for i, v in enumerate(raw):
        problem = check_form(kind, v, path, choices)
        if problem:
            raise StudyError(f"{path}[{i}]: {problem}")
    return list(raw)


# ------------------------------------------------------------ distributions
@dataclass(frozen=True)
class Distribution:
    """A random-sweep distribution: ``uniform``, ``normal``, ``integers`` or ``choice``."""

    name: str
    args: tuple

    def sample(self, rng: np.random.Generator, n: int) -> list:
        """`n` draws (Python scalars) from `rng`."""
        if self.name == "uniform":
            return rng.uniform(self.args[0], self.args[1], n).tolist()
        if self.name == "normal":
            return rng.normal(self.args[0], self.args[1], n).tolist()
        if self.name == "integers":
            return [int(v) for v in rng.integers(self.args[0], self.args[1], n)]
        picks = rng.integers(0, len(self.args), n)
        return [self.args[int(i)] for i in picks]


_DISTRIBUTIONS = {
    "uniform": ("angle", "number"),
    "normal": ("angle", "number"),
    "integers": ("int",),
    "choice": SCALAR_KINDS,
}


def _choice_items(text: str, kind: str, path: str, choices: Sequence[str]) -> tuple:
    text = text.strip()
    if not (text.startswith("[") and text.endswith("]")):
        raise StudyError(f"{path}: choice takes a list, e.g. choice([1, 2, 3]), got {text!r}")
    items = [s for s in _split_args(text[1:-1]) if s]
    if not items:
        raise StudyError(f"{path}: choice([...]) is empty")
    out = []
    for item in items:
        if len(item) >= 2 and item[0] == item[-1] and item[0] in "'\"":
            value: object = item[1:-1]
        elif kind in ("int", "label") and re.fullmatch(r"[+-]?[0-9]+", item):
            value = int(item)
        elif kind == "bool" and item in ("true", "false"):
            value = item == "true"
        elif kind in ("angle", "number"):
            value = evaluate_expr(item, kind, {}, path)
        else:
            value = item
        problem = check_form(kind, value, path, choices)
        if problem:
            raise StudyError(f"{path}: in choice: {problem}")
        out.append(value)
    return tuple(out)


def parse_distribution(kind: str, raw: object, path: str, choices=()) -> Distribution:
    """Read a random-sweep entry such as ``"uniform(0, pi)"``."""
    call = _call(raw)
    names = ", ".join(f"{d}(...)" for d, kinds in _DISTRIBUTIONS.items() if kind in kinds)
    if call is None or call[0] not in _DISTRIBUTIONS:
        raise StudyError(f"{path}: expected a distribution ({names}), got {show(raw)}")
    name, args = call
    if kind not in _DISTRIBUTIONS[name]:
        raise StudyError(f"{path}: {name}(...) cannot draw {noun(kind, True)}; use {names}")
    if name == "choice":
        return Distribution(name, _choice_items(",".join(args), kind, path, choices))
    if len(args) != 2:
        raise StudyError(f"{path}: {name} takes two arguments, got {raw!r}")
    if name == "integers":
        lo, hi = (_int_arg(a, path, "integers bounds") for a in args)
        if hi <= lo:
            raise StudyError(f"{path}: integers(lo, hi) needs hi > lo, got {raw!r}")
        return Distribution(name, (lo, hi))
    a, b = (evaluate_expr(s, kind, {}, path) for s in args)
    if name == "uniform" and b < a:
        raise StudyError(f"{path}: uniform(lo, hi) needs hi >= lo, got {raw!r}")
    if name == "normal" and b < 0:
        raise StudyError(f"{path}: normal(mean, std) needs std >= 0, got {raw!r}")
    return Distribution(name, (a, b))
