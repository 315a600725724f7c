"""The compiled Prop 4.1 stability map against closed forms and independent Jacobians."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import cbopt.stability_map as sm
from cbopt import cb_system
from cbopt.bench import stability as bench
from cbopt.bench.core import BenchmarkError
from cbopt.equilibria import pure_shape
from cbopt.errors import ParameterError
from cbopt.stability import closed_form_branch_eigenvalues, stability
from cbopt.stability_map import BLOCK, VERDICTS, stability_map

PI = math.pi


def _clear_caches() -> None:
    sm._mapped.cache_clear()
    sm._block_kernel.cache_clear()


@pytest.fixture(autouse=True, scope="module")
def _private_cache(tmp_path_factory):
    """Compile into a temporary cache folder (tests write only to tmp paths)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CBOPT_CACHE_DIR", str(tmp_path_factory.mktemp("cbopt-cache")))
        mp.delenv("CBOPT_NO_COMPILE", raising=False)
        _clear_caches()
        yield
    _clear_caches()


def _system(s: float, a3: float, d: float):
    return cb_system("1>2,2>1,3>1", [(s + d) / 2, (s - d) / 2, a3])


def _pair(m, k=...) -> np.ndarray:
    """Eigenvalues of the map at flat index k, sorted."""
    return np.sort_complex(m.eigenvalues.reshape(2, -1)[:, k].T)


def _branch_rhs(theta3, rt3, alpha, theta1):
    """Agent 3's pure-shape dynamics (paper eqs. 12-16) in numpy, rho_tilde_1 = 1."""
    s3 = (math.sin(alpha[2]) + math.sin(theta3)) / rt3
    s1 = math.sin(alpha[0]) + math.sin(theta1)
    big_l = math.cos(alpha[0]) + math.cos(theta1)
    return np.array([s3 - s1, -(math.cos(alpha[2]) + math.cos(theta3)) + rt3 * big_l])


def _fd_jacobian(eq, h=1e-6) -> np.ndarray:
    alpha = np.asarray(eq.system.alpha)
    x0 = np.array([eq.theta[2], eq.rho_tilde[2]])
    jac = np.empty((2, 2))
    for j in range(2):
        dx = np.zeros(2)
        dx[j] = h
        f = [_branch_rhs(*(x0 + sgn * dx), alpha, eq.theta[0]) for sgn in (1, -1)]
        jac[:, j] = (f[0] - f[1]) / (2 * h)
    return jac


angle_sum = st.floats(0.05, 2 * PI - 0.05)
angle = st.floats(-PI, PI)
diff = st.floats(-2.8, 2.8)


@settings(max_examples=60, deadline=None)
@given(angle_sum, angle, diff)
def test_map_matches_closed_form_and_stability_report(s, a3, d):
    tau = (s - PI) / 2
    if abs(math.sin(a3 - tau)) < 1e-6:  # too close to the existence boundary
        return
    m = stability_map(s, a3, alpha_diff=d)
    eq = pure_shape(_system(s, a3, d), 1)
    assert bool(m.exists) == eq.exists
    if not eq.exists:
        assert m.labels() == "absent" and np.isnan(m.real).all() and np.isnan(m.max_real)
        return
    got = _pair(m, 0)
    want = np.sort_complex(closed_form_branch_eigenvalues(eq, 3))
    allowed = bench.eig_tolerance(want[0], want[1])
    assert np.all(np.abs(got - want) <= allowed)
    report = stability(eq).agents[3]
    exact = np.sort_complex(report.eigenvalues_tau)
    assert np.all(np.abs(got - exact) <= bench.eig_tolerance(exact[0], exact[1]))
    if abs(report.margin) > 1e-6:
        assert (m.labels() == "stable") == (report.margin > 0)


@settings(max_examples=40, deadline=None)
@given(angle_sum, angle, diff)
def test_map_matches_eigvals_of_a_finite_difference_jacobian(s, a3, d):
    eq = pure_shape(_system(s, a3, d), 1)
    if not eq.exists or abs(eq.rho_tilde[2]) < 1e-2:
        return
    want = np.sort_complex(np.linalg.eigvals(_fd_jacobian(eq)))
    got = _pair(stability_map(s, a3, alpha_diff=d), 0)
    allowed = bench.eig_tolerance(want[0], want[1], rel=1e-6, noise=1e-8)
    assert np.all(np.abs(got - want) <= allowed)


def test_prop41_closed_forms_on_a_grid():
    """Prop 4.1: det = 2cos^2(alpha_1 - beta), the sign rule, circling."""
    d = 0.6
    s, a3 = np.meshgrid(np.linspace(0.1, 2 * PI - 0.1, 61), np.linspace(-PI + 0.05, PI - 0.05, 59))
    m = stability_map(s, a3, alpha_diff=d)
    assert m.shape == s.shape
    ex = m.exists
    assert ex.any() and (~ex).any()
    lam = m.eigenvalues
    det, trace = (lam[0] * lam[1])[ex], (lam[0] + lam[1])[ex]
    scale2 = (1 + np.abs(lam).max(axis=0)[ex]) ** 2  # det from entries of that size squared
    assert np.all(np.abs(det - 2 * math.cos(d / 2) ** 2) <= 1e-13 * scale2)
    beta = s / 2
    want_trace = (math.cos(d / 2) / np.cos(a3 - beta)) * (2 * np.cos(s - a3) + np.cos(a3))
    np.testing.assert_allclose(trace.real, want_trace[ex], rtol=1e-10, atol=1e-12)
    rule = 2 * np.cos(s - a3) + np.cos(a3)
    clear = ex & (np.abs(rule) > 1e-6)
    assert np.array_equal(m.labels()[clear] == "stable", rule[clear] < 0)
    # existence: sin(alpha_3 - tau) = cos(alpha_3 - beta) has the sign of cos(d/2) > 0
    assert np.array_equal(ex, np.cos(a3 - beta) > 1e-9)


def test_circling_line_is_stable_iff_cos_alpha3_positive():
    a3 = np.linspace(-PI + 0.01, PI - 0.01, 101)
    m = stability_map(PI, a3, alpha_diff=0.9)
    assert np.array_equal(m.exists, np.sin(a3) > 1e-9)  # the sign of sin(alpha_1)
    clear = m.exists & (np.abs(np.cos(a3)) > 1e-6)
    assert np.array_equal((m.labels() == "stable")[clear], (np.cos(a3) > 0)[clear])


@pytest.mark.parametrize(
    "n", [1, 2, BLOCK - 1, BLOCK, BLOCK + 1, 3 * BLOCK + 7, (sm._CHUNK + 17) * BLOCK + 5]
)
def test_padding_and_odd_sizes_match_numpy(n):
    rng = np.random.default_rng(n)
    s, a3 = rng.uniform(0, 2 * PI, n), rng.uniform(-PI, PI, n)
    m = stability_map(s, a3)
    assert m.shape == (n,) and m.real.shape == m.imag.shape == (2, n)
    bench.check_closed_form(m, *bench.numpy_closed_form(s, a3))
    real, _, code = bench.numpy_closed_form(s, a3)
    assert np.array_equal(m.verdict, code)
    assert np.array_equal(np.isnan(m.real), np.isnan(real))
    assert sum(m.counts.values()) == n


def test_shapes_broadcasting_scalars_and_empty():
    x, y = np.linspace(0, 2 * PI, 7), np.linspace(-PI, PI, 5)
    m = stability_map(x[None, :], y[:, None])
    assert m.shape == (5, 7) and m.alpha_sum.shape == (5, 7) and m.real.shape == (2, 5, 7)
    one = stability_map(x[3], y[1])
    assert one.shape == ()
    np.testing.assert_array_equal(one.real, m.real[:, 1, 3])
    empty = stability_map(np.zeros(0), 0.3)
    assert empty.shape == (0,) and empty.counts == dict.fromkeys(VERDICTS, 0)


def test_result_is_read_only_and_counts_verdicts():
    s = np.linspace(0, 2 * PI, 40)
    m = stability_map(s, 0.5)
    for name in ("alpha_sum", "alpha_branch", "real", "imag", "verdict"):
        with pytest.raises(ValueError):
            getattr(m, name)[...] = 0
    s[:] = 0.0  # the map holds its own copy of the inputs
    assert m.alpha_sum[-1] == pytest.approx(2 * PI)
    labels = m.labels()
    assert m.counts == {v: int(np.sum(labels == v)) for v in VERDICTS}
    np.testing.assert_array_equal(m.max_real, m.real[0])
    ok = m.exists
    assert np.all(m.imag[0][ok] >= 0) and np.all(m.real[0][ok] >= m.real[1][ok])


def test_interpreted_fallback_gives_the_same_map(monkeypatch):
    rng = np.random.default_rng(7)
    s, a3 = rng.uniform(0, 2 * PI, 2 * BLOCK + 5), rng.uniform(-PI, PI, 2 * BLOCK + 5)
    fast = stability_map(s, a3)
    monkeypatch.setenv("CBOPT_NO_COMPILE", "1")
    _clear_caches()
    try:
        slow = stability_map(s, a3)
    finally:
        monkeypatch.delenv("CBOPT_NO_COMPILE")
        _clear_caches()
    assert not slow.compiled
    assert np.array_equal(slow.verdict, fast.verdict)
    np.testing.assert_allclose(slow.real, fast.real, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(slow.imag, fast.imag, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"alpha_sum": [0.1, math.nan], "alpha_branch": 0.2}, "alpha_sum must be finite"),
        ({"alpha_sum": 0.1, "alpha_branch": [0.2, -math.inf]}, "alpha_branch must be finite"),
        ({"alpha_sum": 0.1, "alpha_branch": 0.2, "alpha_diff": math.nan}, "alpha_diff"),
        ({"alpha_sum": 0.1, "alpha_branch": 0.2, "tol": math.inf}, "tol"),
        ({"alpha_sum": 0.1, "alpha_branch": 0.2, "alpha_diff": PI}, "alpha_diff"),
        ({"alpha_sum": np.zeros(3), "alpha_branch": np.zeros(4)}, "broadcast"),
        ({"alpha_sum": 0.1, "alpha_branch": 0.2, "threads": 0}, "threads"),
        ({"alpha_sum": 0.1, "alpha_branch": 0.2, "tol": -1.0}, "tol"),
        ({"alpha_sum": [1j], "alpha_branch": 0.2}, "alpha_sum must be real"),
        ({"alpha_sum": 0.1, "alpha_branch": ["x"]}, "alpha_branch must be real"),
    ],
)
def test_bad_input_raises_parameter_error(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        stability_map(**kwargs)


def test_bench_suite_quick_rows():
    rows = bench.suite(True, {}, False)
    assert [r.name for r in rows] == ["stability_map", "stability_map_loop"]
    for r in rows:
        d = r.as_dict()
        assert {"name", "baseline", "n", "cbopt_s", "baseline_s", "ratio", "target", "met"} <= set(
            d
        )
        assert d["n"] == 100_000 and d["target"] is not None and isinstance(d["met"], bool)
    assert "scaled linearly" in rows[1].note


def test_bench_agreement_check_catches_a_wrong_map():
    s, a3 = bench.grid((20, 30))
    m = stability_map(s, a3)
    real, imag, code = bench.numpy_closed_form(s, a3)
    bench.check_closed_form(m, real, imag, code)
    with pytest.raises(BenchmarkError, match="eigenvalues"):
        bench.check_closed_form(m, real * (1 + 1e-6), imag, code)


def test_threads_do_not_change_the_map():
    rng = np.random.default_rng(3)
    n = 20 * BLOCK + 3
    s, a3 = rng.uniform(0, 2 * PI, n), rng.uniform(-PI, PI, n)
    one, two = stability_map(s, a3, threads=1), stability_map(s, a3, threads=2)
    assert (one.threads, two.threads) == (1, 2)
    assert np.array_equal(one.real, two.real, equal_nan=True)
    assert np.array_equal(one.imag, two.imag, equal_nan=True)
    assert np.array_equal(one.verdict, two.verdict)
