"""Study files: validation errors name the key path; plans and case ids are stable."""

from __future__ import annotations

import math
import textwrap

import numpy as np
import pytest

from cbopt.study import StudyError, case_id, load_study, plan_study, register_task
from cbopt.study.records import flatten, select

GOOD = """
name = "t"
task = "simulate"

[fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]
t_final = 20
"""


def _write(tmp_path, text: str, name: str = "s.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def _plan(tmp_path, text: str, tiny: bool = False):
    return plan_study(load_study(_write(tmp_path, text), tiny=tiny))


BAD = [
    # (extra TOML, expected "key path: problem" fragment)
    ("[sweep.grid]\nalpha.4 = 3\n", "sweep.grid.alpha.4: expected a list of angles"),
    ("[sweep.grid]\nseed = [0, 1.5]\n", "sweep.grid.seed[1]: expected an integer, got 1.5"),
    ('[sweep.grid]\nalpha.4 = ["pi/"]\n', "sweep.grid.alpha.4[0]: bad syntax in angle 'pi/'"),
    ("[sweep.grid]\nalpah = [1]\n", "sweep.grid.alpah: unknown parameter 'alpah'"),
    ("[sweep.grid]\nalpha.9 = [1.0]\n", "sweep.grid.alpha.9[0]: unknown agent '9'; agents are"),
    ('[sweep.grid]\nstart = ["randomly"]\n', "sweep.grid.start[0]: expected one of"),
    ('[sweep.grid]\nalpha.4 = "linspace(0, pi)"\n', "sweep.grid.alpha.4: linspace takes"),
    ('[sweep.grid]\nseed = "linspace(0, 1, 3)"\n', "sweep.grid.seed: linspace(...) needs"),
    ("[sweep.zip]\nseed = [1, 2]\nalpha.4 = [1.0]\n", "sweep.zip: lists differ in length"),
    ('[sweep.random]\nseed = "integers(0, 9)"\n', "sweep.random.n: missing"),
    ('[sweep.random]\nn = 3\nalpha.4 = "gauss(0, 1)"\n', "sweep.random.alpha.4: expected a"),
    ('[sweep.random]\nn = 3\nseed = "uniform(0, 1)"\n', "uniform(...) cannot draw integers"),
    ("[sweep.grid]\nseed = [1]\n[sweep.zip]\nseed = [1]\n", "sweep: give exactly one of"),
    ("[sweep.lattice]\nseed = [1]\n", "sweep.lattice: unknown sweep kind"),
    ('[[sweep.cases]]\nseed = "one"\n', "sweep.cases[0].seed: expected an integer"),
    ('colour = "red"\n', "colour: unknown key"),
    ("[fixed.var]\npi = 1\n", "fixed.var.pi: bad variable name 'pi'"),
    ("[sweep.grid]\nmu.2 = [-1.0]\n", "sweep.grid.mu.2[0]: mu must be > 0"),
    ('plots = ["pie"]\n', "plots[0].kind: unknown plot 'pie'"),
    ('plots = [{kind = "outcome_map", x = "seed"}]\n', "plots[0]: outcome_map needs y"),
    ('metrics = "outcome"\n', "metrics: expected a list of strings"),
    ("[report]\ncolour = 1\n", "report.colour: unknown key"),
    ("[tiny.sweep.grid]\nseed = 4\n", "tiny.sweep.grid.seed: expected a list of integers"),
]


@pytest.mark.parametrize(("extra", "message"), BAD)
def test_validation_errors_name_the_key_path(tmp_path, extra, message):
    # keys after a [table] header belong to it: put top-level keys first
    text = extra + GOOD if not extra.startswith("[") else GOOD + extra
    path = _write(tmp_path, text)
    with pytest.raises(StudyError) as err:
        plan_study(load_study(path, tiny=True))
    text = str(err.value)
    assert text.startswith(f"{path}: "), text
    assert message in text, text
    assert "\n" not in text


def test_top_level_errors(tmp_path):
    cases = {
        'name = 3\ntask = "simulate"\n': "name: expected a folder-safe name",
        'name = "x"\n': "task: missing",
        'name = "x"\ntask = "fly"\n': "task: unknown task 'fly'",
        'name = "x"\ntask = "simulate"\n[fixed]\nalpha = 1\n': "graph: missing",
        'name = "x"\ntask = "loss"\n[fixed]\ngraph = "1>2,2>1"\nalpha = 1\n': (
            "parameter 'agent' is required"
        ),
        'name = "x"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>1"\nalpha = [1]\n': (
            "fixed.alpha: 2 angles needed (agents 1, 2), got 1"
        ),
        'name = "x"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>1"\n': ("no alpha for agents 1, 2"),
        'name = "x"\ntask = "simulate"\n[fixed]\ngraph = "1>1"\nalpha = 1\n': "fixed.graph:",
        'name = "x"\nimports = ["no_such_module_xyz"]\ntask = "simulate"\n': (
            "imports: study files cannot import code"
        ),
        'name = "x"\n[parts.a]\ntask = "simulate"\nspeed = 1\n': "parts.a.speed: unknown key",
        'name = "x"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>1"\nalpha = "q"\n': (
            "fixed.alpha: unknown name 'q'"
        ),
        'name = "x"\ntask = "simulate"\n[fixed]\ngraph = "1>2,2>1"\nalpha = "s"\n'
        "var.t = 1\n": "(study variables: t)",
        "name = [": "invalid TOML",
    }
    for i, (text, message) in enumerate(cases.items()):
        path = _write(tmp_path, text, f"bad{i}.toml")
        with pytest.raises(StudyError, match=None) as err:
            plan_study(load_study(path))
        assert message in str(err.value), (text, str(err.value))
        assert str(err.value).startswith(str(path))


def test_cli_reports_bad_study_in_one_line(tmp_path, capsys):
    from cbopt.cli import main

    path = _write(tmp_path, GOOD + "[sweep.grid]\nalpha.4 = 3\n")
    assert main(["study", "run", str(path), "--results", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert (
        err == f"cbopt: error: {path}: sweep.grid.alpha.4: expected a list of angles or "
        "'linspace(a, b, n)', got 3"
    )
    assert not (tmp_path / "r").exists()


def test_grid_variables_and_layering(tmp_path):
    plan = _plan(
        tmp_path,
        GOOD
        + """
        [fixed.var]
        d = "pi/6"
        [sweep.grid]
        var.s = "linspace(1, 2, 3)"
        "alpha.4" = ["30deg", 0.25]
        seed = "range(2)"
    """.replace("[fixed.var]", "[fixed.var]").replace("        ", ""),
    )
    assert len(plan.cases) == 12
    c = plan.cases[0].params
    assert list(c)[:5] == ["graph", "alpha.1", "alpha.2", "alpha.3", "alpha.4"]
    assert c["alpha.4"] == pytest.approx(math.pi / 6) and c["var.s"] == 1.0
    assert c["alpha.1"] == pytest.approx(math.pi / 3) and c["mu.3"] == 1.0
    assert {p.params["seed"] for p in plan.cases} == {0, 1}
    assert plan.cases[-1].params["alpha.4"] == 0.25 and plan.cases[-1].params["var.s"] == 2.0


def test_variables_in_expressions(tmp_path):
    plan = _plan(
        tmp_path,
        """
        name = "v"
        task = "stability"
        [fixed]
        graph = "1>2,2>1,3>1"
        var.d = "pi/6"
        alpha = { 1 = "(s + d)/2", 2 = "(s - d)/2" }
        [sweep.zip]
        var.s = [1.0, "pi"]
        alpha.3 = ["-pi/2", 0.5]
    """,
    )
    a, b = (c.params for c in plan.cases)
    assert a["alpha.1"] + a["alpha.2"] == pytest.approx(1.0)
    assert a["alpha.1"] - a["alpha.2"] == pytest.approx(math.pi / 6)
    assert b["alpha.1"] + b["alpha.2"] == pytest.approx(math.pi) and b["alpha.3"] == 0.5


def test_random_sweep_is_seeded_and_tiny_overrides_merge(tmp_path):
    text = (
        GOOD
        + """
[sweep.random]
n = 50
sampler_seed = 7
"alpha.4" = "uniform(0, pi)"
seed = "integers(0, 1000)"
start = "choice(['random', 'manifold'])"
mu.1 = "normal(1, 0)"

[tiny.sweep.random]
n = 4

[tiny.fixed]
t_final = 5
"""
    )
    full = _plan(tmp_path, text)
    again = _plan(tmp_path, text)
    tiny = _plan(tmp_path, text, tiny=True)
    assert [c.id for c in full.cases] == [c.id for c in again.cases]
    assert len(tiny.cases) == 4 and tiny.cases[0].params["t_final"] == 5.0
    alphas = np.array([c.params["alpha.4"] for c in full.cases])
    assert np.all((alphas >= 0) & (alphas <= math.pi)) and np.ptp(alphas) > 1
    assert {c.params["start"] for c in full.cases} == {"random", "manifold"}
    assert all(c.params["mu.1"] == 1.0 for c in full.cases)
    assert load_study(_write(tmp_path, text)).folder == "t"
    assert load_study(_write(tmp_path, text), tiny=True).folder == "t-tiny"


def test_cases_and_parts(tmp_path):
    plan = _plan(
        tmp_path,
        """
        name = "p"
        [fixed]
        graph = "1>2,2>1"
        [parts.a]
        task = "simulate"
        [parts.a.fixed]
        alpha = 1.0
        [[parts.a.sweep.cases]]
        tag = "first"
        seed = 3
        [[parts.a.sweep.cases]]
        alpha = { 2 = "pi/2" }
        [[parts.a.sweep.cases]]
        seed = 3
        [parts.b]
        task = "equilibria"
        [parts.b.fixed]
        alpha = [1, 2]
    """,
    )
    a = plan.part_cases("a")
    assert [c.params.get("tag") for c in a] == ["first", None]  # third = first (tag aside)
    assert dict(plan.duplicates) == {"a": 1, "b": 0}
    assert a[1].params["alpha.2"] == pytest.approx(math.pi / 2) and a[1].params["alpha.1"] == 1
    assert plan.part_cases("b")[0].params["alpha.2"] == 2.0


def test_case_ids_are_stable():
    params = {"graph": "1>2,2>1", "alpha.1": 1.0, "alpha.2": 2.0, "seed": 0}
    cid = case_id("simulate", "1", params)
    assert len(cid) == 16 and int(cid, 16) >= 0
    assert case_id("simulate", "1", dict(reversed(list(params.items())))) == cid
    assert case_id("simulate", "1", params | {"tag": "label"}) == cid
    assert case_id("simulate", "2", params) != cid
    assert case_id("equilibria", "1", params) != cid
    assert case_id("simulate", "1", params | {"seed": 1}) != cid
    assert case_id("simulate", "1", params | {"alpha.1": 1.0 + 1e-15}) != cid


def test_same_file_same_ids_and_task_version_changes_ids(tmp_path):
    one = _plan(tmp_path, GOOD + "[sweep.grid]\nseed = [0, 1]\n")
    two = _plan(
        tmp_path, GOOD.replace("t_final = 20", "t_final = 20.0") + "[sweep.grid]\nseed = [0, 1]\n"
    )
    assert [c.id for c in one.cases] == [c.id for c in two.cases]

    def answer(params):
        return {"n": 1}

    register_task("versioned_v1", answer, 1)
    register_task("versioned_v2", answer, 2)
    p = {"graph": "1>2,2>1", "alpha.1": 1.0}
    assert case_id("versioned", "1", p) != case_id("versioned", "2", p)
    with pytest.raises(StudyError, match="already registered"):
        register_task("versioned_v1", answer, 3)


def test_flatten_and_select():
    flat = flatten({"a": 1, "b": {"c": 2, "d": {"e": 3}}, "f": [1, 2], "g": {}})
    assert flat == {"a": 1, "b.c": 2, "b.d.e": 3, "f": [1, 2], "g": {}}
    assert select(flat, ("b",)) == {"b.c": 2, "b.d.e": 3}
    assert select(flat, ("a", "b.d")) == {"a": 1, "b.d.e": 3}
    assert select(flat, ()) == flat


def test_loss_agent_labels_resolve(tmp_path):
    text = """
        name = "i"
        task = "loss"
        [fixed]
        graph = "1>2,2>1,b>1"
        alpha = 1
        [sweep.grid]
        agent = ["b", 2]
    """
    spec = load_study(_write(tmp_path, text))
    assert [c.params["agent"] for c in plan_study(spec).cases] == ["b", 2]
    with pytest.raises(StudyError, match=r"sweep.grid.agent\[0\]: unknown agent 'c'; agents are"):
        plan_study(load_study(_write(tmp_path, text.replace('"b", 2', '"c"'), "c.toml")))
