"""Tests for cbopt.angles: the safe expression parser, wrap and formatting."""

from __future__ import annotations

import builtins
import math
from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from cbopt.angles import (
    MAX_NESTING,
    format_angle,
    parse_angle,
    parse_angle_list,
    parse_assignments,
    parse_number,
    wrap,
)
from cbopt.errors import ParameterError

PI = math.pi
TAU = 2 * math.pi
finite_floats = st.floats(allow_nan=False, allow_infinity=False)


# ---------------------------------------------------------------------------
# Independent expression trees: rendered to text, evaluated by plain Python
# ---------------------------------------------------------------------------

PRECEDENCE = {"+": 1, "-": 1, "*": 2, "/": 2}
ATOM = 4


@dataclass(frozen=True)
class Leaf:
    value: float | None  # None means the name ``pi``
    text: str

    def evaluate(self) -> float:
        return PI if self.value is None else self.value

    def precedence(self) -> int:
        return 3 if self.text.startswith("-") else ATOM  # "-1.5" is a unary minus


@dataclass(frozen=True)
class Unary:
    op: str
    operand: object

    def evaluate(self) -> float:
        value = self.operand.evaluate()
        return -value if self.op == "-" else +value

    def precedence(self) -> int:
        return 3


@dataclass(frozen=True)
class Binary:
    op: str
    left: object
    right: object

    def evaluate(self) -> float:
        a, b = self.left.evaluate(), self.right.evaluate()
        if self.op == "+":
            return a + b
        if self.op == "-":
            return a - b
        if self.op == "*":
            return a * b
        return a / b  # ZeroDivisionError is the test's signal

    def precedence(self) -> int:
        return PRECEDENCE[self.op]


@dataclass(frozen=True)
class Paren:
    inner: object

    def evaluate(self) -> float:
        return self.inner.evaluate()

    def precedence(self) -> int:
        return ATOM


def render(node, spaced: bool) -> str:
    """Text with the fewest parentheses that keep the tree's meaning."""
    if isinstance(node, Leaf):
        return node.text
    if isinstance(node, Paren):
        return f"({render(node.inner, spaced)})"
    if isinstance(node, Unary):
        inner = render(node.operand, spaced)
        return f"{node.op}({inner})" if node.operand.precedence() < 3 else f"{node.op}{inner}"
    p = node.precedence()
    left = render(node.left, spaced)
    right = render(node.right, spaced)
    if node.left.precedence() < p:
        left = f"({left})"
    if node.right.precedence() <= p:  # left-associative, and float + * are not associative
        right = f"({right})"
    sep = " " if spaced else ""
    return f"{left}{sep}{node.op}{sep}{right}"


# Magnitudes in [1e-3, 1e3] (or 0) keep every tree far from overflow.
leaf_values = st.one_of(
    st.just(0.0),
    st.floats(min_value=1e-3, max_value=1e3),
    st.floats(min_value=-1e3, max_value=-1e-3),
    st.integers(min_value=0, max_value=360).map(float),
)
leaves = st.one_of(
    leaf_values.map(lambda v: Leaf(v, repr(v))),
    st.integers(min_value=0, max_value=360).map(lambda n: Leaf(float(n), str(n))),
    st.just(Leaf(None, "pi")),
)
trees = st.recursive(
    leaves,
    lambda children: st.one_of(
        st.builds(Binary, st.sampled_from("+-*/"), children, children),
        st.builds(Unary, st.sampled_from("+-"), children),
        st.builds(Paren, children),
    ),
    max_leaves=12,
)


def expected_value(tree) -> float | None:
    """The tree's value by Python arithmetic, or None on division by zero."""
    try:
        return tree.evaluate()
    except ZeroDivisionError:
        return None


@given(trees, st.booleans())
def test_random_expressions_match_python_arithmetic(tree, spaced):
    text = render(tree, spaced)
    expected = expected_value(tree)
    if expected is None:
        with pytest.raises(ParameterError, match="division by zero"):
            parse_angle(text)
        return
    assert math.isclose(parse_angle(text), expected, rel_tol=1e-12, abs_tol=1e-12)
    assert math.isclose(parse_number(text), expected, rel_tol=1e-12, abs_tol=1e-12)


@given(trees)
def test_random_expressions_in_degrees(tree):
    text = render(tree, spaced=True)
    expected = expected_value(tree)
    assume(expected is not None)
    for suffix in (" deg", "deg", "°", " °"):
        got = parse_angle(text + suffix)
        assert math.isclose(got, expected * PI / 180, rel_tol=1e-12, abs_tol=1e-12)
    assert parse_angle(text + " rad") == parse_angle(text)


@given(finite_floats)
def test_repr_round_trips_exactly(x):
    for parse in (parse_angle, parse_number):
        got = parse(repr(x))
        assert got == x
        assert math.copysign(1.0, got) == math.copysign(1.0, x)  # -0.0 stays -0.0
        assert type(got) is float


@given(finite_floats)
def test_repr_with_whitespace_and_parentheses(x):
    assert parse_angle(f"  ( {x!r} )\t") == x


# ---------------------------------------------------------------------------
# parse_angle / parse_number: accepted inputs
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("1.2", 1.2),
        ("-0.5", -0.5),
        ("pi/3", PI / 3),
        ("4*pi/3", 4 * PI / 3),
        ("2 * (pi - 1)/3", 2 * (PI - 1) / 3),
        ("1e-3", 1e-3),
        ("1E+2", 100.0),
        (".5", 0.5),
        ("5.", 5.0),
        ("pi", PI),
        ("π/2", PI / 2),
        ("+pi", PI),
        ("--1", 1.0),
        ("2*-3", -6.0),
        ("8/4/2", 1.0),  # left-associative
        ("10-4-3", 3.0),
        ("-2*3+1", -5.0),
        ("1e-400", 0.0),  # underflow to zero is fine
        ("30deg", PI / 6),
        ("-45 deg", -PI / 4),
        ("180deg", PI),
        ("30°", PI / 6),
        ("pi/6 deg", PI / 6 * PI / 180),  # the unit applies to the whole expression
        ("(10 + 20) deg", PI / 6),
        ("-(10+20)deg", -PI / 6),
        ("1.0472 rad", 1.0472),
        ("720 deg", 4 * PI),  # not wrapped
        ("pideg", PI * PI / 180),
        ("2 * pi rad", TAU),
    ],
)
def test_parse_angle_values(text, expected):
    assert parse_angle(text) == pytest.approx(expected, rel=1e-15, abs=0)


@pytest.mark.parametrize(("text", "expected"), [("1", 1.0), ("0.5", 0.5), ("2*pi", TAU)])
def test_parse_number_values(text, expected):
    assert parse_number(text) == expected


def test_parsers_never_call_eval(monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("eval/exec/compile must not be used")

    for name in ("eval", "exec", "compile"):
        monkeypatch.setattr(builtins, name, forbidden)
    assert parse_angle("2 * (pi - 1)/3 deg") == pytest.approx(2 * (PI - 1) / 3 * PI / 180)
    assert parse_assignments("1=(pi/3),2=pi") == {"1": PI / 3, "2": PI}


def test_deep_nesting_within_limit():
    depth = MAX_NESTING
    assert parse_angle("(" * depth + "pi" + ")" * depth) == PI
    assert parse_angle("-" * 5000 + "1") == 1.0  # unary chains are not recursive


# ---------------------------------------------------------------------------
# parse_angle / parse_number: every error path
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "is empty"),
        ("   ", "is empty"),
        ("x/2", "unknown name 'x' in angle 'x/2'"),
        ("PI", "did you mean 'pi'"),
        ("e", "unknown name 'e'"),
        ("inf", "unknown name 'inf'"),
        ("nan", "unknown name 'nan'"),
        ("2pi", "implicit multiplication"),
        ("1 2", "bad syntax"),
        ("1+", "bad syntax.*at the end"),
        ("*2", "bad syntax"),
        ("2*/3", "bad syntax"),
        ("()", "bad syntax"),
        ("(1)(2)", "implicit multiplication"),
        ("2**3", r"'\*\*' \(power\) is not supported"),
        ("1,2", "unexpected character ','"),
        ("1;2", "unexpected character ';'"),
        ("1 = 2", "unexpected character '='"),
        ("(1+2", r"unbalanced parentheses \(1 missing '\)'\)"),
        ("((pi)", "unbalanced parentheses"),
        ("1+2)", "unbalanced parentheses.*unmatched"),
        (")(", "unbalanced parentheses.*unmatched"),
        ("1/0", "division by zero"),
        ("1/(pi-pi)", "division by zero"),
        ("0/0.0", "division by zero"),
        ("1e400", "not finite"),
        ("-1e400", "not finite"),
        ("1e308*10", "not finite"),
        ("1e308+1e308", "not finite"),
        ("1e308 deg", "not finite"),  # overflows in the degree conversion
        ("deg", "without a value"),
        ("2*deg", "without a value"),
        ("30deg+1", "must come last"),
        ("30 deg 2", "must come last"),
        ("30deg deg", "more than one unit"),
        ("30 Deg", "unknown name 'Deg'.*did you mean 'deg'"),
        ("2 x", "unknown name 'x'"),
        ("(" * (MAX_NESTING + 1) + "1" + ")" * (MAX_NESTING + 1), "nested more than"),
    ],
)
def test_parse_angle_errors(text, problem):
    with pytest.raises(ParameterError, match=problem) as info:
        parse_angle(text)
    message = str(info.value)
    assert "\n" not in message
    assert repr(text) in message or "nested" in message  # quotes the input


@pytest.mark.parametrize(
    "text",
    [
        "__import__('os')",
        "__import__",
        "os.system('ls')",
        "pi.real",
        "(1).__class__",
        "().__class__.__bases__",
        "pi()",
        "abs(-1)",
        "[1]",
        "{}",
        "'1'",
        '"pi"',
        "lambda: 1",
        "1 if 1 else 2",
        "x := 1",
        "2**3",
        "1 // 2",
        "1 % 2",
        "~1",
        "1 and 2",
        "True",
        "None",
        "math.pi",
        "\\x41",
        "0x10",
        "1_000",
        "1j",
    ],
)
def test_python_code_is_rejected(text):
    with pytest.raises(ParameterError):
        parse_angle(text)
    with pytest.raises(ParameterError):
        parse_number(text)


def test_newline_in_input_keeps_message_on_one_line():
    with pytest.raises(ParameterError) as info:
        parse_angle("1\n+x")
    assert "\n" not in str(info.value)
    assert "unknown name 'x'" in str(info.value)


@pytest.mark.parametrize("text", ["30deg", "30 °", "1 rad"])
def test_parse_number_rejects_units(text):
    with pytest.raises(ParameterError, match=r"unit .* not allowed in number"):
        parse_number(text)


def test_parse_number_names_the_kind():
    with pytest.raises(ParameterError, match="unknown name 'x' in number 'x/2'"):
        parse_number("x/2")


@pytest.mark.parametrize("value", [1.5, 2, None, b"pi"])
def test_non_string_input(value):
    with pytest.raises(ParameterError, match="must be given as a string"):
        parse_angle(value)


def test_parameter_error_is_a_value_error():
    with pytest.raises(ValueError):
        parse_angle("x")


# ---------------------------------------------------------------------------
# wrap
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("angle", "expected"),
    [
        (PI, PI),
        (-PI, PI),
        (3 * PI, PI),
        (-3 * PI, PI),
        (0.0, 0.0),
        (TAU, 0.0),
        (-PI / 2, -PI / 2),
        (3 * PI / 2, -PI / 2),
        (5, 5 - TAU),
        (1e-20, 1e-20),  # tiny angles are not rounded away
    ],
)
def test_wrap_values(angle, expected):
    assert wrap(angle) == expected
    assert type(wrap(angle)) is float


@given(st.floats(min_value=-1e6, max_value=1e6))
def test_wrap_properties(x):
    r = wrap(x)
    assert -PI < r <= PI
    turns = (r - x) / TAU
    assert abs(turns - round(turns)) < 1e-9
    assert wrap(r) == r  # idempotent, bit for bit


@given(st.floats(min_value=-PI, max_value=PI, exclude_min=True))
def test_wrap_leaves_wrapped_angles_unchanged(x):
    assert wrap(x) == x


@given(st.lists(st.floats(min_value=-1e6, max_value=1e6), min_size=1, max_size=20))
def test_wrap_arrays_match_scalars(values):
    array = np.array(values)
    result = wrap(array)
    assert isinstance(result, np.ndarray)
    assert result.shape == array.shape
    assert result.dtype == np.float64
    assert np.all((result > -np.pi) & (result <= np.pi))
    np.testing.assert_array_equal(result, [wrap(v) for v in values])


def test_wrap_array_shapes_and_types():
    grid = np.array([[-np.pi, np.pi], [3 * np.pi, -3 * np.pi]])
    np.testing.assert_array_equal(wrap(grid), np.full((2, 2), np.pi))
    np.testing.assert_array_equal(wrap(np.array([0, 7])), [0.0, 7 - TAU])  # int arrays
    assert wrap(np.array([])).shape == (0,)
    zero_d = wrap(np.array(-np.pi))
    assert isinstance(zero_d, np.ndarray)
    assert zero_d.shape == ()
    assert zero_d == np.pi
    scalar = wrap(np.float64(-np.pi))
    assert isinstance(scalar, np.float64)
    assert scalar == np.pi
    np.testing.assert_array_equal(wrap([0.0, TAU]), [0.0, 0.0])  # array_like


def test_wrap_does_not_modify_input():
    array = np.array([4.0, -4.0])
    wrap(array)
    np.testing.assert_array_equal(array, [4.0, -4.0])


def test_wrap_non_finite_gives_nan():
    assert math.isnan(wrap(math.inf))
    assert math.isnan(wrap(math.nan))
    assert np.isnan(wrap(np.array([np.inf, np.nan]))).all()


@pytest.mark.parametrize("bad", [True, np.array(["a"]), "1.0", np.array([1j])])
def test_wrap_rejects_non_real(bad):
    with pytest.raises(ParameterError, match="cannot wrap"):
        wrap(bad)


# ---------------------------------------------------------------------------
# format_angle
# ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("rad", "unit", "text"),
    [
        (PI / 3, "deg", "60 deg"),
        (math.radians(100), "deg", "100 deg"),
        (math.radians(12.5), "deg", "12.5 deg"),
        (math.radians(-45), "deg", "-45 deg"),
        (math.radians(1 / 3), "deg", "0.333 deg"),
        (0.0, "deg", "0 deg"),
        (-1e-9, "deg", "0 deg"),  # no "-0"
        (4 * PI, "deg", "720 deg"),  # not wrapped
        (PI / 3, "rad", "1.0472 rad"),
        (1.0, "rad", "1 rad"),
        (-1e-9, "rad", "0 rad"),
    ],
)
def test_format_angle(rad, unit, text):
    assert format_angle(rad, unit) == text


def test_format_angle_default_unit_is_degrees():
    assert format_angle(PI) == "180 deg"


@given(st.floats(min_value=-1e4, max_value=1e4))
def test_format_angle_parses_back(x):
    assert parse_angle(format_angle(x)) == pytest.approx(x, abs=math.radians(6e-4))
    assert parse_angle(format_angle(x, "rad")) == pytest.approx(x, abs=6e-5)


def test_format_angle_bad_unit():
    with pytest.raises(ParameterError, match="unit must be 'deg' or 'rad', got 'grad'"):
        format_angle(1.0, "grad")


# ---------------------------------------------------------------------------
# parse_assignments
# ---------------------------------------------------------------------------


def test_parse_assignments_example():
    got = parse_assignments("1=pi/3,2=4*pi/3,3=pi/3,4=pi/6")
    assert got == {"1": PI / 3, "2": 4 * PI / 3, "3": PI / 3, "4": PI / 6}
    assert list(got) == ["1", "2", "3", "4"]


def test_parse_assignments_whitespace_parentheses_and_parser():
    assert parse_assignments(" a = (pi/3) , b=pi ") == {"a": PI / 3, "b": PI}
    assert parse_assignments("1=(1+2)*(3),2=30deg") == {"1": 9.0, "2": PI / 6}
    assert parse_assignments("mu1=0.5,mu2=2*pi", parse=parse_number) == {"mu1": 0.5, "mu2": TAU}


def test_parse_assignments_comma_inside_parentheses_does_not_split():
    with pytest.raises(ParameterError, match=r"bad angle for agent 1: .*unexpected character ','"):
        parse_assignments("1=(pi,3),2=pi")


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ("", "is empty"),
        (" ", "is empty"),
        ("pi/3", "missing '=' in entry 'pi/3'"),
        ("1=pi/3,pi", "missing '=' in entry 'pi'"),
        ("=pi", "empty agent label"),
        (" =pi", "empty agent label"),
        ("1=pi,2=1,2=3", r"agent 2 given twice in '1=pi,2=1,2=3'"),
        ("1=pi, 1 =pi", "agent 1 given twice"),
        ("1=pi,2=pi,3=x", "bad angle for agent 3: unknown name 'x'"),
        ("1=", "bad angle for agent 1: angle '' is empty"),
        ("1=2=3", "bad angle for agent 1: unexpected character '='"),
        ("1=pi,,2=pi", "entry 2 .* is empty"),
        ("1=pi,", "entry 2 .* is empty"),
        ("1=(pi/3,2=pi", "unbalanced parentheses"),
        ("1=pi)/3,2=pi", "unbalanced parentheses"),
    ],
)
def test_parse_assignments_errors(text, problem):
    with pytest.raises(ParameterError, match=problem) as info:
        parse_assignments(text)
    assert "\n" not in str(info.value)


def test_parse_assignments_error_word_follows_parser():
    with pytest.raises(ParameterError, match="bad number for agent b: unit 'deg' not allowed"):
        parse_assignments("a=1,b=30deg", parse=parse_number)

    def strict(text: str) -> float:
        return float(text)  # raises a plain ValueError

    with pytest.raises(ParameterError, match="bad value for agent a: could not convert"):
        parse_assignments("a=pi", parse=strict)


# ---------------------------------------------------------------------------
# parse_angle_list
# ---------------------------------------------------------------------------

LABELS = [1, 2, 3, 4]
EXPECTED = {1: PI / 3, 2: 4 * PI / 3, 3: PI / 3, 4: PI / 6}


@pytest.mark.parametrize(
    "text",
    [
        "1=pi/3,2=4*pi/3,3=pi/3,4=pi/6",
        "4=pi/6, 3=pi/3, 2=4*pi/3, 1=pi/3",
        "pi/3,4*pi/3,pi/3,pi/6",
        " pi/3 , (4*pi)/3, 60deg, 30 deg ",
    ],
)
def test_parse_angle_list_forms(text):
    got = parse_angle_list(text, LABELS)
    assert got == pytest.approx(EXPECTED, rel=1e-15)
    assert list(got) == LABELS  # in the graph's order
    assert all(type(key) is int for key in got)  # the graph's own label objects


def test_parse_angle_list_string_labels_and_numbers():
    got = parse_angle_list("b=2, a=0.5", ["a", "b"], parse=parse_number, name="mu")
    assert got == {"a": 0.5, "b": 2.0}
    assert list(got) == ["a", "b"]
    assert parse_angle_list("pi/2", [0]) == {0: PI / 2}


def test_parse_angle_list_keeps_label_objects():
    labels = [np.int64(5), "5b"]
    got = parse_angle_list("5b=1, 5=2", labels)
    assert list(got) == labels
    assert type(next(iter(got))) is np.int64
    assert got == {5: 2.0, "5b": 1.0}


@pytest.mark.parametrize(
    ("text", "labels", "problem"),
    [
        ("1=pi,7=pi", LABELS, r"unknown agent '7' in --alpha; agents are 1, 2, 3, 4"),
        ("1=pi,2=pi,3=pi", LABELS, r"^no alpha for agent 4$"),
        ("1=pi,2=pi", LABELS, r"^no alpha for agents 3, 4$"),
        ("pi/3,4*pi/3,pi/3", LABELS, r"4 angles needed \(agents 1, 2, 3, 4\), got 3"),
        ("1,2,3,4,5", LABELS, r"4 angles needed .*, got 5"),
        ("pi,pi,x,pi", LABELS, "bad angle for agent 3: unknown name 'x'"),
        ("pi,2=pi,pi,pi", LABELS, "missing '=' in entry 'pi'"),
        ("", LABELS, "--alpha '' is empty"),
        ("pi,,pi,pi", LABELS, "entry 2 .* is empty"),
        ("1=pi,1=pi,2=0,3=0,4=0", LABELS, "agent 1 given twice"),
        ("0,0", [1, "1"], "both read as '1'"),
    ],
)
def test_parse_angle_list_errors(text, labels, problem):
    with pytest.raises(ParameterError, match=problem):
        parse_angle_list(text, labels)


def test_parse_angle_list_option_name_and_word_in_messages():
    with pytest.raises(ParameterError, match=r"2 numbers needed \(agents a, b\), got 1 in --mu"):
        parse_angle_list("1", ["a", "b"], parse=parse_number, name="mu")
    with pytest.raises(ParameterError, match="no mu for agent b"):
        parse_angle_list("a=1", ["a", "b"], parse=parse_number, name="mu")
