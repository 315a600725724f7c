"""The study language: one grammar with the CLI, one per-agent rule, one schema, sizes first.

Study values and ``--alpha`` are read by the same parser and evaluator
(`cbopt._angle_expr`); ``alpha``/``mu`` in study files, on the command line and
in `cb_system` follow the same per-agent rule (`cbopt._per_agent`); a study
file is checked against one schema whose errors name key paths; and the size of
a sweep is known (and refused) before any of it is built.
"""

from __future__ import annotations

import builtins
import math
import re
import textwrap

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbopt.angles import parse_angle, parse_angle_list, parse_number
from cbopt.errors import CBoptError, ParameterError
from cbopt.study import StudyError, load_study, plan_study
from cbopt.study.registry import Param
from cbopt.study.schema import PART_KEYS, PLOT_OPTIONS, TOP_KEYS
from cbopt.study.values import parse_value
from cbopt.system import cb_system

PI = math.pi
HEAD = 'name = "s"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>3,3>1,4>1"\n'
ALPHA = 'alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]\n'


def _plan(tmp_path, text: str, tiny: bool = False):
    path = tmp_path / "s.toml"
    path.write_text(textwrap.dedent(text))
    return plan_study(load_study(path, tiny=tiny))


def _error(tmp_path, text: str) -> str:
    with pytest.raises(StudyError) as err:
        _plan(tmp_path, text)
    message = str(err.value)
    assert "\n" not in message
    return message.split(": ", 1)[1]  # without the file name


# --------------------------------------------------------------------- one grammar
# Texts of the CLI grammar with their values by plain Python arithmetic.
EXPRESSIONS = [
    ("pi/3", PI / 3),
    ("2 * (pi - 1)/3", 2 * (PI - 1) / 3),
    ("-45 deg", -PI / 4),
    ("(10 + 20) deg", PI / 6),
    ("1e-3", 1e-3),
    ("--1", 1.0),
    ("8/4/2", 1.0),
    ("π/2", PI / 2),
]


@pytest.mark.parametrize(("text", "expected"), EXPRESSIONS)
def test_a_study_angle_is_the_cli_angle(text, expected):
    value = parse_value(Param("angle"), text, "fixed.x", "x")
    assert value.evaluate({}) == parse_angle(text) == pytest.approx(expected, rel=1e-15)
    listed = parse_angle_list(f"{text},{text}", [1, 2])
    assert listed == {1: parse_angle(text), 2: parse_angle(text)}


@given(
    st.floats(min_value=-1e3, max_value=1e3),
    st.floats(min_value=-1e3, max_value=1e3),
    st.sampled_from(["({s} + {d})/2", "{s} - {d}*{s}", "-{s}/({d} + 1e4)", "{s} deg", "2*pi-{s}"]),
)
@settings(max_examples=60, deadline=None)
def test_variables_bind_like_their_exact_values(s, d, template):
    # a variable is its value: the same as writing the value's exact literal
    expr = parse_value(Param("angle"), template.format(s="s", d="d"), "fixed.a", "a")
    literal = template.format(s=f"({s!r})", d=f"({d!r})")
    assert expr.evaluate({"s": s, "d": d}) == parse_angle(literal)


def test_a_variable_is_a_name_not_text(tmp_path):
    # "1e3" is the number 1000 even when a variable is called e3 (names are tokens)
    plan = _plan(tmp_path, HEAD + ALPHA + '"var.e3" = 5\n[sweep.grid]\n"alpha.4" = ["1e3", "e3"]\n')
    assert [c.params["alpha.4"] for c in plan.cases] == [1000.0, 5.0]


@pytest.mark.parametrize(
    ("text", "problem"),
    [
        ('t_final = "1 deg"', "fixed.t_final: unit 'deg' not allowed in number '1 deg'"),
        ('t_final = "sin(1)"', "fixed.t_final: unknown function 'sin' in number 'sin(1)'"),
        ('t_final = "2 x"', "implicit multiplication is not supported"),
        ('t_final = "x"', "fixed.t_final: unknown name 'x' in number 'x' (study variables: d)"),
        ('t_final = "1/(d - d)"', "fixed.t_final: division by zero in number '1/(d - d)'"),
        ('t_final = "2**3"', "'**' (power) is not supported"),
    ],
)
def test_expression_errors_are_the_grammars_at_the_key_path(tmp_path, text, problem):
    assert problem in _error(tmp_path, HEAD + ALPHA + '"var.d" = 1\n' + text + "\n")


def test_syntax_is_checked_when_the_file_is_read(tmp_path):
    # a syntax error in [tiny] is found in the full study too: values are parsed at load
    path = tmp_path / "s.toml"
    path.write_text(HEAD + ALPHA + '[tiny.fixed]\nt_final = "2*/3"\n')
    with pytest.raises(StudyError, match=r"tiny\.fixed\.t_final: bad syntax in number '2\*/3'"):
        load_study(path)


def test_nothing_is_passed_to_eval(tmp_path, monkeypatch):
    def forbidden(*args, **kwargs):
        raise AssertionError("eval/exec/compile must not be used")

    for name in ("eval", "exec", "compile"):
        monkeypatch.setattr(builtins, name, forbidden)
    text = HEAD + 'var.d = "pi/6"\nalpha = { 1 = "(s + d)/2", 2 = 1, 3 = 1, 4 = "30deg" }\n'
    text += '[sweep.grid]\nvar.s = "linspace(0, 2*pi, 3)"\nseed = "range(2)"\n'
    plan = _plan(tmp_path, text)
    assert len(plan.cases) == 6
    assert plan.cases[-1].params["alpha.1"] == pytest.approx((2 * PI + PI / 6) / 2)


# ----------------------------------------------------------------- one per-agent rule
LABELS = [1, 2, "b", 4]


@pytest.mark.parametrize(
    "form",
    [
        {"1": 0.1, "2": 0.2, "b": 0.3, "04": 0.4},  # "04" names agent 4
        [0.1, 0.2, 0.3, 0.4],
    ],
)
def test_one_per_agent_rule_for_python_cli_and_studies(tmp_path, form):
    expected = {1: 0.1, 2: 0.2, "b": 0.3, 4: 0.4}
    graph = "1>2,2>b,b>1,4>1"
    system = cb_system(graph, form if isinstance(form, list) else dict(form))
    assert dict(zip(LABELS, system.alpha, strict=True)) == expected
    if isinstance(form, dict):
        text = ",".join(f"{k}={v}" for k, v in form.items())
        toml = "{ " + ", ".join(f'"{k}" = {v}' for k, v in form.items()) + " }"
    else:
        text, toml = ",".join(map(str, form)), str(form)
    assert parse_angle_list(text, LABELS) == expected
    plan = _plan(
        tmp_path, f'name = "s"\ntask = "simulate"\n[fixed]\ngraph = "{graph}"\nalpha = {toml}\n'
    )
    assert {k: v for k, v in plan.cases[0].params.items() if k.startswith("alpha.")} == {
        f"alpha.{k}": v for k, v in expected.items()
    }


def test_one_value_for_every_agent_in_python_and_studies(tmp_path):
    assert cb_system("1>2,2>1", 0.7).alpha == (0.7, 0.7)
    plan = _plan(
        tmp_path, 'name = "s"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>1"\nalpha = 0.7\n'
    )
    assert (plan.cases[0].params["alpha.1"], plan.cases[0].params["alpha.2"]) == (0.7, 0.7)


@pytest.mark.parametrize(
    ("python", "cli", "study", "problem"),
    [
        ({1: 1.0, 9: 1.0}, "1=1,9=1", "{ 1 = 1.0, 9 = 1.0 }", "unknown agent '9'"),
        ({1: 1.0, "01": 1.0}, "1=1,01=1", '{ 1 = 1.0, "01" = 1.0 }', "agent 1 given twice"),
        ([1.0, 2.0, 3.0], "1,2,3", "[1.0, 2.0, 3.0]", r"2 \w+s needed \(agents 1, 2\), got 3"),
    ],
)
def test_the_rule_refuses_alike_everywhere(tmp_path, python, cli, study, problem):
    with pytest.raises(ParameterError, match=problem):
        cb_system("1>2,2>1", python)
    with pytest.raises(ParameterError, match=problem):
        parse_angle_list(cli, [1, 2])
    text = f'name = "s"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>1"\nalpha = {study}\n'
    assert re.search(problem, _error(tmp_path, text))


def test_layers_fill_agents_and_mu_defaults_to_one(tmp_path):
    text = HEAD + 'alpha = { 1 = 1.0, 2 = 2.0, 3 = 3, 4 = 4 }\n"mu.b" = 2\n'
    assert "unknown agent 'b'" in _error(tmp_path, text)
    text = HEAD + 'alpha = { 1 = 1.0, 2 = 2.0 }\n"alpha.3" = 3.0\n[sweep.zip]\n"alpha.4" = [4.0]\n'
    params = _plan(tmp_path, text).cases[0].params
    assert [params[f"alpha.{k}"] for k in (1, 2, 3, 4)] == [1.0, 2.0, 3.0, 4.0]
    assert [params[f"mu.{k}"] for k in (1, 2, 3, 4)] == [1.0] * 4
    message = _error(tmp_path, HEAD + "alpha = { 1 = 1.0, 2 = 2.0 }\n")
    assert (
        message == "fixed: no alpha for agents 3, 4: give alpha in [fixed] or alpha.3 in the sweep"
    )


# --------------------------------------------------------------------- one schema
def test_the_key_lists_come_from_the_schema():
    assert TOP_KEYS[:3] == ("name", "description", "task") and "tiny" in TOP_KEYS
    assert PART_KEYS == ("task", "description", "fixed", "sweep", "metrics", "plots")
    assert PLOT_OPTIONS["stability_map"] == {
        "x": True, "y": True, "xlabel": False, "ylabel": False, "boundary": False,
        "equilibrium": True, "title": False,
    }  # fmt: skip


SMALL = '[fixed]\ngraph = "1>2,2>1"\nalpha = 1\n'
PLOT = 'name = "s"\ntask = "simulate"\nplots = [{}]\n' + SMALL


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('name = "s"\n[parts."a b"]\ntask = "simulate"\n', "parts.a b: part names must be"),
        ('name = "s"\n[parts.a]\ntask = 3\n', "parts.a.task: expected a string, got 3"),
        ('name = "s"\n[parts.a]\ntask = "simulate"\n[parts.a.sweep.random]\nn = 2\nseed = 1\n'
         + SMALL, "parts.a.sweep.random.seed: expected a distribution"),
        (PLOT.format('{ kind = "line", x = "seed", y = "t_end", z = "1" }'),
         "plots[0].z: unknown option of line; known: x, y, xlabel, ylabel, title"),
        (PLOT.format('{ kind = "line", x = "seed" }'), "plots[0]: line needs y = ..."),
        (PLOT.format('{ x = "seed" }'), "plots[0]: expected a plot name or a table with kind"),
        ('name = "s"\ntask = "simulate"\n[report]\ngenerators = ["paper"]\npaper = 2\n',
         "report.paper: expected a table of options, got 2"),
        ('name = "s"\ntask = "simulate"\n[sweep.random]\nn = 2\nsampler_seed = true\n',
         "sweep.random.sampler_seed: expected an integer >= 0, got true"),
        ("nme = 's'\ntask = 'simulate'\n", "nme: unknown key; expected one of name, description"),
        ("task = 'simulate'\n", "name: missing; give a folder-safe name"),
    ],
)  # fmt: skip
def test_schema_errors_name_the_key_path(tmp_path, text, message):
    assert _error(tmp_path, text).startswith(message)


TOML_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers(-3, 3) | st.floats(allow_nan=True)
    | st.sampled_from(["", "x", "pi/3", "1>2,2>1", "linspace(0, 1, 2)", "range(2)",
                       "uniform(0, 1)", "choice([1, 2])", "grid", "simulate", "histogram"]),
    lambda inner: st.lists(inner, max_size=3)
    | st.dictionaries(st.sampled_from(["n", "x", "1", "kind", "grid", "seed", "alpha"]), inner,
                      max_size=3),
    max_leaves=8,
)  # fmt: skip
KEYS = ["name", "task", "fixed", "sweep", "metrics", "plots", "parts", "report", "chunk_size"]


@given(st.dictionaries(st.sampled_from(KEYS), TOML_VALUES, max_size=5))
@settings(max_examples=60, deadline=None)
def test_any_document_is_a_study_or_a_one_line_study_error(doc):
    from cbopt.study.spec import _build

    doc = {k: v for k, v in doc.items() if v is not None}
    try:
        spec = _build("f.toml", doc, False, "", frozenset())
        plan_study(spec)
    except StudyError as exc:
        text = str(exc)
        assert text.startswith("f.toml: ") and "\n" not in text
        assert "pydantic" not in text and "Input should" not in text
    except CBoptError as exc:  # pragma: no cover - planning errors are StudyErrors
        raise AssertionError(f"not a StudyError: {exc!r}") from None


# ----------------------------------------------------------------------- sizes first
def test_sizes_are_known_before_anything_is_expanded(tmp_path):
    big = '"linspace(0.5, 1, 5000000)"'
    text = HEAD + ALPHA + f"[sweep.grid]\nt_final = {big}\ncollision_distance = {big}\n"
    message = _error(tmp_path, text)
    assert message == "sweep.grid: the grid has 25000000000000 cases (more than 5000000)"
    huge = '"range(0, 10000000000000000000000000000000000000000)"'
    assert "values (at most 5000000)" in _error(
        tmp_path, HEAD + ALPHA + f"[sweep.grid]\nseed = {huge}\n"
    )


def test_an_axis_out_of_range_names_its_first_bad_value(tmp_path):
    text = HEAD + ALPHA + '[sweep.grid]\nt_final = "linspace(2, -2, 5)"\n'
    assert _error(tmp_path, text) == "sweep.grid.t_final[2]: t_final must be > 0, got 0"
    text = HEAD + ALPHA + '[sweep.grid]\nseed = "range(3, -3, -2)"\n'
    assert _error(tmp_path, text) == "sweep.grid.seed[2]: seed must be >= 0, got -1"


def test_a_plan_too_large_for_memory_is_refused_from_its_size(tmp_path, monkeypatch):
    monkeypatch.setattr("cbopt._limits.memory_budget", lambda: 2**20)  # 1 MiB here
    text = HEAD + ALPHA + '[sweep.grid]\nseed = "range(0, 1000)"\n'
    message = _error(tmp_path, text)
    assert message.startswith("a plan of 1000 cases needs about 3.9 MiB of memory")


AXES = st.lists(
    st.sampled_from(['"range(0, 3)"', '"linspace(0.5, 1, 2)"', "[1, 2]", '"range(5, 0, -2)"']),
    min_size=1,
    max_size=3,
)


@given(AXES, st.sampled_from(["grid", "zip"]))
@settings(max_examples=30, deadline=None)
def test_the_size_of_a_sweep_is_its_number_of_rows(axes, mode):
    from cbopt.study.spec import _build
    from cbopt.study.sweeps import Sweep

    names = ["seed", "samples", "t_final"][: len(axes)]
    if mode == "zip":
        axes = [axes[0]] * len(axes)
    fixed = {"graph": "1>2,2>1", "alpha": 1}
    sweep = {mode: {n: _toml(a) for n, a in zip(names, axes, strict=True)}}
    doc = {"name": "s", "task": "simulate", "fixed": fixed, "sweep": sweep}
    try:
        part = _build("f.toml", doc, False, "", frozenset()).parts[0]
    except StudyError:
        return  # e.g. samples = 0 or 1 (out of range)
    rows = list(part.sweep.rows())
    assert isinstance(part.sweep, Sweep) and part.sweep.size == len(rows)
    assert len({tuple((n, v.raw) for n, v in row) for row in rows}) == len(rows) or mode == "zip"


def _toml(text: str):
    return [1, 2] if text == "[1, 2]" else text.strip('"')


def test_random_draws_are_reproducible_and_sized(tmp_path):
    text = HEAD + ALPHA + '[sweep.random]\nn = 7\nsampler_seed = 3\nseed = "integers(0, 100)"\n'
    text += '"alpha.4" = "uniform(0, pi)"\nstart = "choice([random, \'manifold\'])"\n'
    one, two = _plan(tmp_path, text), _plan(tmp_path, text)
    assert [c.id for c in one.cases] == [c.id for c in two.cases] and len(one.cases) == 7
    rng = np.random.default_rng(3)
    seeds = rng.integers(0, 100, 7)
    alphas = rng.uniform(0, PI, 7)
    assert [c.params["seed"] for c in one.cases] == seeds.tolist()
    assert [c.params["alpha.4"] for c in one.cases] == alphas.tolist()
    assert {c.params["start"] for c in one.cases} <= {"random", "manifold"}
    assert parse_number("2*pi") == 2 * PI
