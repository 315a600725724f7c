"""Parse, wrap and format CB bearing angles and other scalar parameters.

Conventions
-----------
Angles are in radians. :func:`wrap` maps them to the half-open interval
``(-pi, pi]``; the parsers return the value as written, *not* wrapped, so the
caller decides when wrapping is wanted.

Expression grammar
------------------
User input such as a CLI ``--alpha`` value is read by a small recursive-descent
parser into a typed tree, then evaluated; nothing is ever passed to ``eval``. The
same parser and evaluator read the values of study files (`cbopt.study.values`),
so an angle means the same on the command line and in a study. The grammar is::

    angle  := expr [unit]          unit := "deg" | "°" | "rad"
    number := expr
    expr   := term (("+" | "-") term)*
    term   := factor (("*" | "/") factor)*
    factor := ("+" | "-") factor | atom
    atom   := NUMBER | "pi" | "π" | "(" expr ")"

``NUMBER`` is a decimal literal with an optional exponent (``1``, ``0.5``,
``.5``, ``1e-3``). A unit applies to the whole expression: ``"pi/6 deg"`` is
``(pi/6) * pi/180``. Unary minus binds tighter than ``*`` and ``/`` (as in
Python), and ``-`` and ``/`` associate to the left. Evaluation is ordinary IEEE
double arithmetic in that order, so ``"0.1+0.2"`` equals ``0.1 + 0.2`` exactly.
(Study files add names, their variables, and sweep calls such as ``linspace``.)

Per-agent lists
---------------
``--alpha`` and ``--mu`` give one value per agent, as assignments
``"1=pi/3,2=4*pi/3"`` or as a list in agent order ``"pi/3,4*pi/3"``; commas
inside parentheses do not split. They follow the one per-agent rule of cbopt
(`cbopt.system.cb_system` and study files too): a key names the agent it reads
as (``04`` is agent 4), every agent exactly once; a list has one value per agent.
Agent labels are kept as the user gave them (the paper's agents are 1-based):
:func:`parse_angle_list` maps text keys back to the graph's own label objects.

The tokenizer, parser and evaluator live in `cbopt._angle_expr`; this module holds
the public parsers, :func:`wrap`, :func:`format_angle` and the per-agent list parsers
(`MAX_NESTING` is re-exported here).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import TypeVar, overload

import numpy as np

from ._angle_expr import MAX_NESTING as MAX_NESTING
from ._angle_expr import evaluate, parse_expression
from ._limits import short_text
from ._per_agent import per_agent
from .errors import ParameterError

__all__ = [
    "format_angle",
    "parse_angle",
    "parse_angle_list",
    "parse_assignments",
    "parse_number",
    "wrap",
    "wrap_smooth",
]

TAU = 2.0 * math.pi

L = TypeVar("L")


# ---------------------------------------------------------------------------
# Angle and number expressions
# ---------------------------------------------------------------------------


def parse_angle(text: str) -> float:
    """Parse an angle expression such as ``"4*pi/3"`` or ``"30 deg"``.

    Parameters
    ----------
    text : str
        An arithmetic expression of numbers and ``pi`` using ``+ - * /``,
        unary signs and parentheses (see the module docstring), optionally
        followed by a unit: ``deg`` or ``°`` for degrees, ``rad`` for
        radians (the default). A unit applies to the whole expression.

    Returns
    -------
    float
        The angle in radians, not wrapped.

    Raises
    ------
    ParameterError
        If the text is empty, names anything but ``pi``, is not valid
        syntax, has unbalanced parentheses, divides by zero or overflows.

    Examples
    --------
    >>> parse_angle("pi/3") == math.pi / 3
    True
    >>> parse_angle("-45 deg") == -math.pi / 4
    True
    >>> parse_angle("2 * (pi - 1)/3")
    1.4277284357265287
    >>> parse_angle("x/2")
    Traceback (most recent call last):
    ...
    cbopt.errors.ParameterError: unknown name 'x' in angle 'x/2' (the only name allowed is 'pi')
    """
    return evaluate(parse_expression(text, "angle"))


def parse_number(text: str) -> float:
    """Parse a unit-free number expression such as ``"2*pi"`` or ``"0.5"``.

    Same grammar as :func:`parse_angle` without the unit suffix; meant for
    gains ``mu``, times and other scalars.

    Parameters
    ----------
    text : str
        An arithmetic expression of numbers and ``pi``.

    Returns
    -------
    float
        The value of the expression.

    Raises
    ------
    ParameterError
        As for :func:`parse_angle`, and also if a unit is given.

    Examples
    --------
    >>> parse_number("1")
    1.0
    >>> parse_number("2*pi") == 2 * math.pi
    True
    """
    return evaluate(parse_expression(text, "number"))


# ---------------------------------------------------------------------------
# Wrapping and formatting
# ---------------------------------------------------------------------------


def _wrap_float(angle: float) -> float:
    # fmod is exact, and the one correction is exact too (Sterbenz), so an
    # angle already in (-pi, pi] comes back unchanged bit for bit.
    if not math.isfinite(angle):
        return math.nan
    r = math.fmod(angle, TAU)
    if r > math.pi:
        r -= TAU
    elif r <= -math.pi:
        r += TAU
    return r


def _wrap_array(angle: np.ndarray) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        r = np.fmod(angle, TAU)
    r = np.where(r > np.pi, r - TAU, r)
    return np.where(r <= -np.pi, r + TAU, r)


@overload
def wrap(angle: float) -> float: ...
@overload
def wrap(angle: np.ndarray) -> np.ndarray: ...
def wrap(angle):
    """Wrap angles to the interval ``(-pi, pi]``.

    The result is exact: it differs from ``angle`` by an integer multiple of
    the double ``2*pi``, and angles already inside ``(-pi, pi]`` are returned
    unchanged (so ``wrap`` is idempotent). Non-finite input gives ``nan``.

    Parameters
    ----------
    angle : float or array_like
        Angle(s) in radians.

    Returns
    -------
    float or numpy.ndarray
        A Python ``float`` for a Python number, a NumPy scalar for a NumPy
        scalar, and a float64 array of the same shape for array input.

    Examples
    --------
    >>> wrap(-math.pi) == math.pi
    True
    >>> wrap(3 * math.pi) == math.pi
    True
    >>> wrap(np.array([0.0, 2 * np.pi, -np.pi / 2]))
    array([ 0.        ,  0.        , -1.57079633])
    """
    if isinstance(angle, bool | np.bool_):
        raise ParameterError(f"cannot wrap a boolean ({angle!r}); give an angle in radians")
    if isinstance(angle, int | float) and not isinstance(angle, np.generic):
        return _wrap_float(float(angle))
    if isinstance(angle, np.floating):  # a NumPy scalar: the same arithmetic, without an array
        return np.float64(_wrap_float(float(angle)))
    array = np.asarray(angle)
    if array.dtype.kind not in "iuf":
        raise ParameterError(f"cannot wrap {type(angle).__name__} of dtype {array.dtype}")
    result = _wrap_array(array.astype(np.float64))
    if isinstance(angle, np.generic):
        return result[()]
    return result


def wrap_smooth(angle, ops):
    """Wrap symbolic angles: ``atan2(sin angle, cos angle)``, in ``[-pi, pi]``.

    The version of `wrap` for expressions (CasADi SX or MX in models and NLP
    constraints): smooth away from the odd multiples of pi, with derivative 1,
    and built from the back end's own functions. Equal to `wrap` up to rounding
    (``-pi`` may come back as ``-pi``).

    Parameters
    ----------
    angle
        Angle expression(s) in radians.
    ops
        The back end's math namespace, with ``sin``, ``cos`` and ``atan2``
        (`numpy` works too, through an object with ``atan2 = numpy.arctan2``).

    Examples
    --------
    >>> class Ops:
    ...     sin, cos, atan2 = staticmethod(np.sin), staticmethod(np.cos), staticmethod(np.arctan2)
    >>> round(float(wrap_smooth(np.float64(3 * math.pi / 2), Ops)), 12)
    -1.570796326795
    """
    return ops.atan2(ops.sin(angle), ops.cos(angle))


def _trimmed(value: float, decimals: int) -> str:
    """Fixed-point text with trailing zeros (and a bare '-0') removed."""
    text = f"{value:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text == "-0" else text


def format_angle(rad: float, unit: str = "deg") -> str:
    """Format an angle in radians for a human-readable message.

    Degrees are shown with up to 3 decimals, radians with up to 4, trailing
    zeros trimmed. The angle is not wrapped. The output parses back with
    :func:`parse_angle` (to the shown precision).

    Parameters
    ----------
    rad : float
        Angle in radians.
    unit : {"deg", "rad"}
        Unit to display.

    Returns
    -------
    str
        For example ``"60 deg"`` or ``"1.0472 rad"``.

    Examples
    --------
    >>> format_angle(math.pi / 3)
    '60 deg'
    >>> format_angle(math.radians(12.5))
    '12.5 deg'
    >>> format_angle(math.pi / 3, "rad")
    '1.0472 rad'
    """
    if unit == "deg":
        return f"{_trimmed(float(rad) * 180.0 / math.pi, 3)} deg"
    if unit == "rad":
        return f"{_trimmed(float(rad), 4)} rad"
    raise ParameterError(f"unit must be 'deg' or 'rad', got {unit!r}")


# ---------------------------------------------------------------------------
# Lists of per-agent values
# ---------------------------------------------------------------------------


def _split_top_level(text: str) -> list[str]:
    """Split on commas outside parentheses; raise on unbalanced parentheses."""
    parts: list[str] = []
    depth = 0
    start = 0
    for i, ch in enumerate(text):
        if ch == "(":
            depth += 1
        elif ch == ")":
            depth -= 1
            if depth < 0:
                raise ParameterError(
                    f"unbalanced parentheses (unmatched ')' at position {i + 1}) in "
                    f"{short_text(text)}"
                )
        elif ch == "," and depth == 0:
            parts.append(text[start:i])
            start = i + 1
    if depth > 0:
        raise ParameterError(f"unbalanced parentheses ({depth} missing ')') in {short_text(text)}")
    parts.append(text[start:])
    return parts


def _value_word(parse: Callable[[str], float]) -> str:
    """Noun for what ``parse`` reads, used in error messages."""
    if parse is parse_angle:
        return "angle"
    if parse is parse_number:
        return "number"
    return "value"


def _items(text: str, what: str) -> list[str]:
    """Top-level comma-separated items of a non-empty list."""
    if not isinstance(text, str):
        raise ParameterError(f"{what} must be given as a string, got {type(text).__name__}")
    if not text.strip():
        raise ParameterError(f"{what} {short_text(text)} is empty")
    items = _split_top_level(text)
    for number, item in enumerate(items, start=1):
        if not item.strip():
            raise ParameterError(f"entry {number} of {short_text(text)} is empty (stray comma?)")
    return items


def _parse_value(item: str, agent: object, parse: Callable[[str], float]) -> float:
    try:
        return parse(item)
    except ValueError as exc:
        raise ParameterError(f"bad {_value_word(parse)} for agent {agent}: {exc}") from exc


def parse_assignments(text: str, parse: Callable[[str], float] = parse_angle) -> dict[str, float]:
    """Parse ``"label=value,label=value,..."`` into a dictionary.

    Parameters
    ----------
    text : str
        Comma-separated ``key=expression`` entries. Commas inside
        parentheses do not split, so ``"1=(pi/3),2=pi"`` has two entries.
    parse : callable, optional
        Parser for each value; :func:`parse_angle` (default) or
        :func:`parse_number`.

    Returns
    -------
    dict of str to float
        Stripped key text to parsed value, in input order. Keys are not
        matched to graph labels here (see :func:`parse_angle_list`).

    Raises
    ------
    ParameterError
        On an empty list or entry, an entry without ``=``, an empty or
        repeated key, or a value ``parse`` rejects (the message names the key).

    Examples
    --------
    >>> d = parse_assignments("1=pi/3, 2=4*pi/3, 3=90deg")
    >>> list(d), d["3"] == math.pi / 2
    (['1', '2', '3'], True)
    """
    result: dict[str, float] = {}
    for item in _items(text, "assignment list"):
        key, sep, value = item.partition("=")
        key = key.strip()
        entry = short_text(item.strip(), 30)
        if not sep:
            raise ParameterError(
                f"missing '=' in entry {entry} of {short_text(text)}; write agent=value"
            )
        if not key:
            raise ParameterError(f"empty agent label in entry {entry} of {short_text(text)}")
        if key in result:
            shown = key if len(key) <= 30 else short_text(key, 30)
            raise ParameterError(f"agent {shown} given twice in {short_text(text)}")
        result[key] = _parse_value(value, key, parse)
    return result


def parse_angle_list(
    text: str,
    labels: Sequence[L],
    parse: Callable[[str], float] = parse_angle,
    *,
    name: str = "alpha",
) -> dict[L, float]:
    """Parse a per-agent CLI value such as ``--alpha`` for the given agents.

    Two forms are accepted: assignments ``"1=pi/3,2=4*pi/3"`` (any order,
    every agent exactly once) or a plain list ``"pi/3,4*pi/3"`` giving one
    value per agent in the order of ``labels``.

    Parameters
    ----------
    text : str
        The option value.
    labels : sequence
        The graph's agent labels (ints or strings). A key matches a label
        when ``str(label) == key``.
    parse : callable, optional
        Parser for each value; :func:`parse_angle` (default) or
        :func:`parse_number` (e.g. for gains ``mu``).
    name : str, optional
        Option name used in error messages (``"alpha"`` -> ``--alpha``).

    Returns
    -------
    dict
        The graph's own label objects to values, in the order of ``labels``.

    Raises
    ------
    ParameterError
        On an unknown or missing agent, a wrong count in a plain list, or
        any error of :func:`parse_assignments` or ``parse``.

    Examples
    --------
    >>> parse_angle_list("pi/2,pi", [1, 2]) == {1: math.pi / 2, 2: math.pi}
    True
    >>> parse_angle_list("b=0, a=90deg", ["a", "b"]) == {"a": math.pi / 2, "b": 0.0}
    True
    """
    where = f"--{name}"
    items = _items(text, where)
    if any("=" in item for item in items):
        return per_agent(parse_assignments(text, parse), labels, name=name, where=where)  # type: ignore[return-value]
    texts = per_agent(items, labels, noun=_value_word(parse), where=where)
    return {label: _parse_value(str(item), label, parse) for label, item in texts.items()}
