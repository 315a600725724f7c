"""Tests for cbopt.bench: result objects and the agreement checks (no timing asserts)."""

import json

import numpy as np
import pytest

from cbopt.bench import (
    BenchmarkError,
    BenchResult,
    bench_model_build,
    bench_rhs_eval,
    bench_simulate,
    bench_simulate_fig2b,
    format_table,
    numpy_rhs,
)
from cbopt.models import model_for
from cbopt.system import cb_system


def wrong_alpha_rhs(x, alpha, mu, targets):
    """A baseline that computes the wrong model (alphas off by 0.1 rad)."""
    return numpy_rhs(x, alpha + 0.1, mu, targets)


def test_numpy_rhs_matches_cbopt_model_on_branching_graph():
    s = cb_system("1>2,2>3,3>1,4>1,5>4", [0.3, -1.0, 2.0, 0.7, 3.0], mu=[1, 2, 0.5, 1, 3])
    x = np.random.default_rng(3).normal(size=15) * 3
    expected = np.asarray(model_for(s.graph).dynamics(x, s.p)).reshape(-1)
    got = numpy_rhs(x, np.asarray(s.alpha), np.asarray(s.mu), np.asarray(s.graph.targets))
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def test_model_build_quick_result_fields():
    (r,) = bench_model_build(sizes=(60,), repeats=2, target=1e-9)
    assert isinstance(r, BenchResult)
    assert (r.name, r.n, r.repeats) == ("model_build_rhs", 60, 2)
    assert "numpy" in r.baseline
    assert r.cbopt_s > 0 and r.baseline_s > 0
    assert r.ratio == pytest.approx(r.baseline_s / r.cbopt_s)
    for side, median in (("cbopt", r.cbopt_s), ("baseline", r.baseline_s)):
        lo, hi = r.spread[side]
        assert lo <= median <= hi
    assert r.target == 1e-9 and r.met is (r.ratio >= 1e-9)
    d = r.as_dict()
    assert {"name", "baseline", "n", "cbopt_s", "baseline_s", "ratio", "target", "met"} <= set(d)
    json.dumps(d)
    assert "agree" in r.note


def test_no_target_means_met_is_none():
    (r,) = bench_rhs_eval(sizes=(30,), repeats=1, calls=2)
    assert r.name == "rhs_eval" and r.target is None and r.met is None
    assert "agent-evals/s" in r.note


@pytest.mark.parametrize("bench", [bench_model_build, bench_rhs_eval])
def test_rhs_benchmarks_reject_a_wrong_baseline(bench):
    with pytest.raises(BenchmarkError, match="differ"):
        bench(sizes=(30,), repeats=1, baseline_rhs=wrong_alpha_rhs)


def test_simulate_fig2b_quick_and_wrong_baseline():
    r = bench_simulate_fig2b(repeats=1, t_final=5.0)
    assert r.name == "simulate_fig2b" and r.n == 4
    assert r.baseline.split()[1] in ("RK45", "DOP853", "LSODA")
    with pytest.raises(BenchmarkError, match="final positions"):
        bench_simulate_fig2b(repeats=1, t_final=5.0, baseline_rhs=wrong_alpha_rhs)


def test_simulate_rejects_a_colliding_case():
    s = cb_system("1>2,2>1", 0.0)  # head-on pure pursuit: collide at t = 1
    x0 = np.array([0.0, 0.0, 0.0, 2.0, 0.0, np.pi])
    with pytest.raises(BenchmarkError, match="did not succeed"):
        bench_simulate(s, x0, np.linspace(0.0, 5.0, 6), repeats=1)


def test_format_table_one_row_per_result():
    rows = [
        BenchResult("a", "numpy", 10, 1.0, 2.0, 2.0, 1.5, True, {}, 3, ""),
        BenchResult("b", "scipy", 20, 2.0, 1.0, 0.5),
    ]
    lines = format_table(rows).splitlines()
    assert len(lines) == 4 and lines[0].startswith("| benchmark | n |")
    assert lines[2].startswith("| a | 10 |") and "| 1.5x | yes |" in lines[2]
    assert lines[3].startswith("| b | 20 |") and lines[3].endswith("| - | - |")


def test_matched_accuracy_loosens_the_baseline_until_it_is_no_more_accurate():
    import re

    from cbopt.bench.simulation import (
        FIG2B_ALPHA,
        FIG2B_GRAPH,
        _final_error,
        _matched_accuracy,
        solve_ivp_runner,
    )
    from cbopt.initial import manifold_state

    s = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    x0, t = manifold_state(s, seed=0), np.linspace(0.0, 5.0, 6)
    ref = solve_ivp_runner(s, x0, t, "DOP853", 1e-12, 1e-12, numpy_rhs)().y[:, -1]
    ref = ref.reshape(4, 3)[:, :2]
    tols = (1e-8, 1e-10)
    # a cbopt error 100x the baseline's: the baseline is loosened until it matches
    secs, note = _matched_accuracy(s, x0, t, "DOP853", tols, (1e-10, 1e-8), ref, 1, numpy_rhs)
    assert secs is not None and secs > 0
    loose = float(re.search(r"needs rtol (\S+) \(error (\S+) >=", note).group(1))
    err = float(re.search(r"\(error (\S+) >=", note).group(1))
    assert loose > 1e-8 and err >= 1e-8
    # independent: that tolerance really gives at least cbopt's error
    sol = solve_ivp_runner(s, x0, t, "DOP853", loose, 1e-10 * loose / 1e-8, numpy_rhs)()
    assert _final_error(sol.y[:, -1].reshape(4, 3)[:, :2], ref) >= 1e-8
    # a baseline already no more accurate than cbopt is the matched comparison
    secs, note = _matched_accuracy(s, x0, t, "DOP853", tols, (1e-6, 1e-8), ref, 1, numpy_rhs)
    assert secs is None and "matched already" in note


def test_simulate_bench_reports_the_matched_ratio():
    r = bench_simulate_fig2b(repeats=1, t_final=5.0)
    assert "matched" in r.note or "stays more accurate" in r.note
    assert r.matched_ratio is None or r.matched_ratio > 0
    assert "matched_ratio" in r.as_dict()
