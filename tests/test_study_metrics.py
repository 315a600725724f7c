"""Study metrics: every name a study uses is checked at planning against the task's results.

The registry describes each task's result keys (`cbopt.study.registry.Metric`); a study naming an
unknown key, or a list / table (which the report cannot count and the export can only dump as
JSON), is refused when it is planned, with the usable names. The descriptions are checked
against what the tasks really return, so they cannot drift.
"""

from __future__ import annotations

import dataclasses
import math
import re
from pathlib import Path

import pytest

from cbopt.cli import main
from cbopt.steering.feedback import FeedbackResult
from cbopt.steering.shooting import SteeringResult
from cbopt.study import load_study, plan_study
from cbopt.study.errors import StudyError
from cbopt.study.records import flatten, to_jsonable
from cbopt.study.registry import get_task, metrics_selected, task_names, usable_metrics
from cbopt.study.tasks import equilibria_task, simulate_task, stability_task

STUDIES = sorted((Path(__file__).parents[1] / "studies").glob("*.toml"))
PROP41 = 'name = "m"\ntask = "stability"\n[fixed]\ngraph = "1>2,2>1,3>1"\nalpha = [1, 2, 0.5]\n'
KIND_TYPES = {
    "str": str,
    "bool": bool,
    "int": int,
    "number": (int, float),
    "label": (int, str),
    "list": list,
    "table": dict,
}


def _study(tmp_path, text):
    path = tmp_path / "m.toml"
    path.write_text(text)
    return path


def _plan(tmp_path, text):
    return plan_study(load_study(_study(tmp_path, text)))


def test_a_list_metric_is_refused_with_the_usable_names(tmp_path):
    with pytest.raises(StudyError) as exc:
        _plan(tmp_path, 'metrics = ["stable"]\n' + PROP41)
    msg = str(exc.value)
    assert "m.toml: metrics[0]: 'stable' is a list" in msg
    for name in ("n_exist", "<equilibrium>.verdict", "<equilibrium>.max_real"):
        assert name in msg
    assert "<equilibrium>.eigenvalues_tau" not in msg.split("usable")[1]


def test_unknown_metric_and_list_prefix_are_refused(tmp_path):
    with pytest.raises(StudyError, match=re.escape("has no metric 'pure_shape_k1.verdic'; usable")):
        _plan(tmp_path, 'metrics = ["pure_shape_k1.verdic"]\n' + PROP41)
    with pytest.raises(
        StudyError, match=re.escape("'pure_shape_k1' selects '<equilibrium>.eigenvalues_tau'")
    ):
        _plan(tmp_path, 'metrics = ["pure_shape_k1"]\n' + PROP41)


def test_scalar_names_and_scalar_prefixes_plan(tmp_path):
    names = '["n_exist", "c1.circling.verdict", "pure_shape_k1.max_real", "rectilinear.exists"]'
    assert len(_plan(tmp_path, f"metrics = {names}\n" + PROP41).cases) == 1
    loss = PROP41.replace('"stability"', '"loss"') + "agent = 3\n"
    assert len(_plan(tmp_path, 'metrics = ["deviation", "collision.time"]\n' + loss).cases) == 1


def test_plot_metrics_are_checked(tmp_path):
    with pytest.raises(StudyError, match=r"plots\[0\].metric: 'stable' is a list"):
        _plan(tmp_path, 'plots = [{kind = "histogram", metric = "stable"}]\n' + PROP41)
    with pytest.raises(StudyError, match="has no metric 'outcome'"):  # the default metric
        _plan(tmp_path, 'plots = ["histogram"]\n' + PROP41)
    eq = PROP41.replace("stability", "equilibria")
    plot = (
        'plots = [{kind = "stability_map", x = "alpha.1", y = "alpha.2", equilibrium = "circling"}]'
    )
    with pytest.raises(StudyError, match=re.escape("has no metric 'circling.verdict'")):
        _plan(tmp_path, plot + "\n" + eq)
    line = 'plots = [{kind = "line", x = "alpha.3", y = "pure_shape_k1.verdict"}]\n'
    with pytest.raises(StudyError, match="must name one number or int metric"):
        _plan(tmp_path, line + PROP41)


def test_the_cli_refuses_it_in_at_most_three_lines(tmp_path, capsys):
    path = _study(tmp_path, 'metrics = ["stable"]\n' + PROP41)
    code = main(["study", "run", str(path), "--results", str(tmp_path), "--executor", "serial"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) <= 3
    assert "usable metrics of task stability" in err
    assert not (tmp_path / "m").exists()  # refused before anything ran


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_the_shipped_studies_use_usable_metrics(path):
    for tiny in (True, False):
        for part in load_study(path, tiny=tiny).parts:
            if part.task.metrics is not None:
                for name in part.metrics:
                    assert all(m.usable for _, m in metrics_selected(part.task, name)), name


def test_every_builtin_task_describes_its_metrics():
    builtin = [get_task(n) for n in task_names() if get_task(n).fn.__module__.startswith("cbopt.")]
    assert len(builtin) >= 7
    for task in builtin:
        name = task.name
        assert task.metrics, name
        assert usable_metrics(task)
        assert all(m.doc for _, m in task.metrics), name


def _check_described(task_name, result):
    """Every leaf key of a real result is described, with the right kind."""
    task = get_task(task_name)
    for key, value in flatten(to_jsonable(result)).items():
        exact = [
            (m, d) for m, d in metrics_selected(task, key) if m.count(".") >= key.count(".") - 1
        ]
        assert exact, f"{task_name}: {key} is not described"
        kinds = {d.kind for _, d in exact}
        if value is not None and not (value == {} and "table" in kinds):
            assert any(isinstance(value, KIND_TYPES[k]) for k in kinds), (key, value, kinds)


def _params(graph, alpha, **extra):
    labels = [arc.split(">")[0] for arc in graph.split(",")]
    out = {"graph": graph, **{f"alpha.{lab}": a for lab, a in zip(labels, alpha, strict=True)}}
    return out | {f"mu.{lab}": 1.0 for lab in labels} | extra


CASES = [
    ("1>2,2>3,3>1,4>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6]),  # circling
    ("1>2,2>3,3>1,4>1", [math.pi / 3, 4 * math.pi / 3, math.pi / 3, math.pi / 6]),  # rectilinear
    ("1>2,2>1,3>1,4>5,5>4", [1.0, 2.0, 0.5, 0.3, -0.4]),  # two components
]


@pytest.mark.parametrize(("graph", "alpha"), CASES)
def test_equilibria_and_stability_results_are_described(graph, alpha):
    _check_described("equilibria", equilibria_task(_params(graph, alpha)))
    _check_described("stability", stability_task(_params(graph, alpha, tol=1e-8, rho_ref=1.0)))


SIM = dict(samples=None, start="random", method="cvodes", rtol=1e-8, atol=1e-10)


@pytest.mark.parametrize(
    ("graph", "alpha", "outcome"),
    [
        ("1>2,2>3,3>1,4>1", [math.pi / 3, 7 * math.pi / 12, math.pi / 12, math.pi / 2], "periodic"),
        ("1>2,2>1,3>1", [0.3, 0.3, 0.2], "collision"),  # mutual pursuit closing in
    ],
)
def test_simulate_results_are_described(graph, alpha, outcome):
    params = _params(graph, alpha, t_final=60.0, seed=0, **SIM)
    result = simulate_task(params | {"collision_distance": 1e-3, "classify": True})
    assert result["outcome"] == outcome
    _check_described("simulate", result)


@pytest.mark.parametrize(
    ("task", "result"), [("transient", SteeringResult), ("feedback", FeedbackResult)]
)
def test_steering_metrics_are_fields_of_their_results(task, result):
    fields = {f.name for f in dataclasses.fields(result)}
    assert {name for name, _ in get_task(task).metrics} <= fields
