"""Reports are rebuilt only when their inputs change; fast alpha sweeps equal the slow path.

A study's ``report.md`` is a function of the study file, the store's rows and
cbopt: ``cbopt study run`` of a finished study must leave it alone (and say so),
and must rebuild it when a case is added or the study file changes. The
stability report's branch-agent alpha sweeps (one mapped Jacobian call) must
give what a `cbopt.stability.stability` analysis at every point gives.
"""

from __future__ import annotations

import json
import math
import sqlite3
import textwrap

import numpy as np
import pytest

from cbopt import cb_system
from cbopt.cli import main
from cbopt.continuation import _evaluate, _events, sweep_alpha
from cbopt.equilibria import circling, pure_shape
from cbopt.study import load_study
from cbopt.study.report_cache import STAMP, report_inputs

STUDY = """
name = "tinypaper"
description = "A paper-like study: a stability sweep and report generators."

[report]
generators = ["failures"]

[parts.map]
task = "stability"
metrics = ["n_exist", "circling.verdict"]
plots = [{ kind = "histogram", metric = "circling.verdict" }]
[parts.map.fixed]
graph = "1>2,2>1,3>1"
alpha = { 1 = 1.6, 2 = 1.1 }
[parts.map.sweep.grid]
alpha.3 = "linspace(-pi, pi, 3)"
"""
MARK = "<!-- left by the test: gone when the report is rebuilt -->\n"


def _write(tmp_path, text=STUDY):
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(text))
    return path


def _run(capsys, study, results):
    argv = ["study", "run", str(study), "--results", str(results), "--executor", "serial"]
    code = main(argv)
    out, _ = capsys.readouterr()
    return code, out


def _mark(report):
    report.write_text(report.read_text() + MARK)


@pytest.fixture
def finished(tmp_path, capsys):
    """A finished tiny study whose report carries a marker."""
    study, results = _write(tmp_path), tmp_path / "results"
    code, out = _run(capsys, study, results)
    assert code == 0 and "report: " in out
    report = results / "tinypaper" / "report.md"
    _mark(report)
    return study, results, report


def test_rerun_with_nothing_changed_keeps_the_report(finished, capsys):
    study, results, report = finished
    code, out = _run(capsys, study, results)
    assert code == 0
    notes = [line for line in out.splitlines() if "report" in line]
    assert notes == [f"report up to date: {report} (no case, study file or cbopt changed)"]
    assert report.read_text().endswith(MARK)
    stamp = json.loads((report.parent / STAMP).read_text())
    assert stamp["inputs"] == report_inputs(load_study(study), results)


def test_an_added_case_rebuilds_the_report(finished, capsys):
    study, results, report = finished
    _write(study.parent, STUDY.replace("linspace(-pi, pi, 3)", "linspace(-pi, pi, 4)"))
    code, out = _run(capsys, study, results)
    assert code == 0 and f"report: {report}" in out
    text = report.read_text()
    assert MARK not in text
    assert "| map | stability | 4 | 4 | 0 | 0 |" in text  # the summary row counts the new case


def test_a_changed_study_file_rebuilds_the_report(finished, capsys):
    study, results, report = finished
    _write(study.parent, STUDY.replace("A paper-like study", "A changed study"))
    code, out = _run(capsys, study, results)
    assert code == 0 and f"report: {report}" in out
    assert MARK not in report.read_text() and "A changed study" in report.read_text()


def test_a_deleted_report_or_an_explicit_report_command_rebuilds(finished, capsys):
    study, results, report = finished
    report.unlink()
    code, out = _run(capsys, study, results)
    assert code == 0 and f"report: {report}" in out and report.is_file()
    _mark(report)
    assert main(["study", "report", str(study), "--results", str(results)]) == 0
    assert MARK not in report.read_text()  # an explicit report always writes


def test_inputs_hash_follows_the_store_rows(finished):
    study, results, _ = finished
    spec = load_study(study)
    before = report_inputs(spec, results)
    con = sqlite3.connect(results / "tinypaper" / "store.sqlite")
    with con:
        con.execute("UPDATE cases SET attempts = attempts + 1 WHERE rowid = 1")
    con.close()
    assert report_inputs(spec, results) != before


FIG2B = ("1>2,2>3,3>1,4>1,5>4", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6, 0.5])


@pytest.mark.parametrize("kind", ["circling", "pure_shape"])
@pytest.mark.parametrize("label", [4, 5])
def test_branch_sweep_equals_a_stability_analysis_at_every_point(kind, label):
    system = cb_system(*FIG2B)
    k = None if kind == "circling" else 2
    eq = circling(system) if kind == "circling" else pure_shape(system, 2)
    assert eq.exists
    alphas = np.linspace(-math.pi + 1e-3, math.pi - 1e-3, 37)
    fast = sweep_alpha(system, label, alphas, kind=kind, k=k)
    slow = [_evaluate(system, label, a, kind, k)[1] for a in alphas]
    exists = np.array([r is not None for r in slow])
    assert exists.any() and not exists.all()  # the sweep crosses an existence boundary
    np.testing.assert_array_equal(fast.exists, exists)
    for i, r in enumerate(slow):
        if r is None:
            assert np.isnan(fast.max_real[i]) and np.isnan(fast.eigenvalues[i]).all()
            continue
        assert fast.max_real[i] == pytest.approx(r.max_real, abs=1e-12)
        np.testing.assert_allclose(fast.eigenvalues[i], r.eigenvalues_tau, atol=1e-12)
        own = np.sort_complex(r.agents[label].eigenvalues_tau)
        np.testing.assert_allclose(fast.agent_eigenvalues[i], own, atol=1e-12)
    # the events found by bisecting on full stability analyses
    slow_events = _events(system, label, alphas, exists, fast.max_real, kind, k, 1e-10)
    assert fast.events
    for got, want in zip(fast.events, slow_events, strict=True):
        assert got.kind == want.kind and got.alpha == pytest.approx(want.alpha, abs=1e-9)


def test_edited_cbopt_source_rebuilds_the_report(finished, capsys, monkeypatch):
    import cbopt.study.report_cache as cache

    study, results, report = finished
    before = report_inputs(load_study(study), results)
    monkeypatch.setattr(cache, "source_digest", lambda: "an edited checkout")
    assert report_inputs(load_study(study), results) != before
    code, out = _run(capsys, study, results)
    assert code == 0 and f"report: {report}" in out
    assert MARK not in report.read_text()


def test_source_digest_follows_every_module_of_the_package(tmp_path):
    import shutil
    from pathlib import Path

    import cbopt
    from cbopt.study.report_cache import source_digest

    digest = source_digest.__wrapped__  # uncached: the copy below is edited between calls
    copy = tmp_path / "cbopt"
    shutil.copytree(Path(cbopt.__file__).parent, copy, ignore=shutil.ignore_patterns("*.pyc"))
    assert digest(copy) == source_digest()
    plot = copy / "plotting" / "analysis.py"
    plot.write_text(plot.read_text() + "\n# an edit\n")
    edited = digest(copy)
    assert edited != source_digest()
    (copy / "extra.py").write_text("")
    assert digest(copy) not in {edited, source_digest()}
