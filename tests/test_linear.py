"""Tests for cbopt.linear: linear models at equilibria as python-control systems.

References, best first: closed forms (the paper's generalJacobian at Prop 4.1 and
the general branch block; d/d alpha_b of paper eqs. 13-14), independent
computations (central finite differences of the pure-shape dynamics and of the
similarity shape map, scipy's expm and solve_ivp, -C A^-1 B), then agreement with
`cbopt.stability`.
"""

import dataclasses
import math

import control as ct
import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.linalg import expm
from scipy.optimize import linear_sum_assignment

from cbopt import cb_system, model_for
from cbopt.equilibria import circling, equilibria, pure_shape, rectilinear
from cbopt.graph import PursuitGraph
from cbopt.linear import (
    Linearization,
    _shape_map_jacobian,
    controllability,
    damping_table,
    linearize,
    poles,
    responses,
)
from cbopt.stability import stability

PI = math.pi
FIG2B = ("1>2,2>3,3>1,4>1", [PI / 3, PI / 4, 5 * PI / 12, PI / 6])
PROP41 = "1>2,2>1,3>1"

# (graph, alphas, equilibrium picker) for the fixed cases
CASES = {
    "fig2b_circling": (*FIG2B, circling),
    "prop41_circling_stable": (PROP41, [PI / 3, 2 * PI / 3, 0.4], circling),
    "prop41_circling_unstable": (PROP41, [PI / 3, 2 * PI / 3, 2.0], circling),
    "prop41_pure_shape": (PROP41, [1.0, 0.3, 0.2], lambda s: pure_shape(s, 1)),
    "chain_pure_shape": (
        "1>2,2>3,3>1,4>1,5>4",
        [1.0, 0.8, 1.3, 0.5, 0.7],
        lambda s: pure_shape(s, 1),
    ),
    "chain_circling": ("1>2,2>3,3>1,4>1,5>4", [*FIG2B[1], 0.4 * PI], circling),
    "tree_pure_shape": (
        "1>2,2>3,3>4,4>1,5>2,6>5,7>2",
        [0.9, 1.1, 0.7, 1.2, 0.6, 0.5, 1.4],
        lambda s: pure_shape(s, 1),
    ),
    "names_circling": ("a>b,b>c,c>a,d>a", FIG2B[1], circling),
}


def case(name):
    spec, alpha, pick = CASES[name]
    eq = pick(cb_system(spec, alpha))
    assert eq.exists, eq.reason
    return eq


def assert_same_multiset(got, want, tol):
    """Complex multisets equal within tol (optimal one-to-one matching)."""
    got, want = np.asarray(got, dtype=complex), np.asarray(want, dtype=complex)
    assert got.shape == want.shape
    cost = np.abs(got[:, None] - want[None, :])
    r, c = linear_sum_assignment(cost)
    assert cost[r, c].max() <= tol * (1.0 + np.abs(want).max()), (got, want)


def branch_block_closed_form(alpha_b, alpha_1, tau):
    """The general branch block (paper generalJacobian, eq. at Prop 4.1)."""
    th = PI - alpha_b + 2 * tau
    rt = math.sin(alpha_b - tau) / math.sin(alpha_1 - tau)
    big_l = -2 * math.sin(tau) * math.sin(alpha_1 - tau)
    block = np.array(
        [[math.cos(th) / rt, -(math.sin(alpha_b) + math.sin(th)) / rt**2], [math.sin(th), big_l]]
    )
    return block, th, rt, big_l


def own_rows(lin, label):
    i = lin.states.index(f"theta[{label}]")
    return i, lin.states[i + 1] == f"rho_tilde[{label}]"


def pure_shape_fd_alpha(eq, b, h=1e-5):
    """Central differences of the pure-shape dynamics w.r.t. alpha_b at the equilibrium."""
    model = model_for(eq.system.graph)
    alpha = np.asarray(eq.system.alpha, dtype=float)

    def f(a):
        th_dot, rt_dot, _ = model.pure_shape_dynamics(eq.theta, eq.rho_tilde, a)
        return np.concatenate([th_dot.full().ravel(), rt_dot.full().ravel()])

    e = np.zeros_like(alpha)
    e[b] = h
    return (f(alpha + e) - f(alpha - e)) / (2 * h)


# ------------------------------------------------------------------ hypothesis cases
@st.composite
def random_equilibria(draw):
    """A random graph (cycle 2..4, up to 3 branch or chain agents) at an existing
    circling or pure-shape equilibrium, built from the equilibrium's conditions."""
    m = draw(st.integers(2, 4))
    nb = draw(st.integers(1, 3))
    targets = [(k + 1) % m for k in range(m)]
    for k in range(m, m + nb):
        targets.append(draw(st.integers(0, k - 1)))
    graph = PursuitGraph(tuple(range(1, m + nb + 1)), tuple(targets))
    angle = st.floats(0.25, PI - 0.25)
    sign = draw(st.sampled_from([1.0, -1.0]))
    if draw(st.booleans()):  # circling: sum over the cycle = k pi, all sin of one sign
        head = [draw(angle) for _ in range(m - 1)]
        k = draw(st.integers(1, m - 1))
        last = k * PI - sum(head)
        assume(0.25 < last < PI - 0.25)
        cyc = [sign * a for a in (*head, last)]
        tau = 0.0
    else:  # pure shape: the cycle's sin(alpha - tau_k) of one sign
        cyc = [draw(st.floats(-PI + 0.01, PI)) for _ in range(m)]
        k = draw(st.integers(0, m - 1))
        tau = (sum(cyc) - k * PI) / m
        s = np.sin(np.asarray(cyc) - tau)
        assume(np.all(np.abs(s) > 0.25) and len(set(np.sign(s))) == 1)
        sign = float(np.sign(s[0]))
    branch = [tau + sign * draw(angle) for _ in range(nb)]
    system = cb_system(graph, [*cyc, *branch])
    eq = circling(system) if tau == 0.0 else pure_shape(system, k)
    assume(eq.exists)
    assume(np.all(np.abs(eq.rho_tilde) < 6.0))
    return eq


SETTINGS = settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.filter_too_much]
)


# ------------------------------------------------------------------ structure and names
def test_names_and_shapes_fig2b():
    lin = linearize(case("fig2b_circling"))
    assert lin.states == ("w_x[3]", "w_y[3]", "theta[4]", "rho_tilde[4]")
    assert lin.inputs == ("alpha[4]",)
    assert lin.outputs == ("theta_err[4]", "rho_tilde_err[4]")
    assert lin.a.shape == (4, 4) and lin.b.shape == (4, 1)
    assert lin.c.shape == (2, 4) and lin.d.shape == (2, 1)
    np.testing.assert_array_equal(lin.c, np.eye(4)[2:])
    np.testing.assert_array_equal(lin.d, 0.0)
    sys = lin.to_statespace()
    assert isinstance(sys, ct.StateSpace) and sys.isctime()
    assert sys.state_labels == list(lin.states)
    assert sys.input_labels == list(lin.inputs)
    assert sys.output_labels == list(lin.outputs)


def test_string_labels_and_tier_order():
    lin = linearize(case("names_circling"))
    assert lin.states == ("w_x[c]", "w_y[c]", "theta[d]", "rho_tilde[d]")
    assert lin.inputs == ("alpha[d]",)
    lin = linearize(case("tree_pure_shape"))
    # branch agents in tier order: 5 and 7 (tier 1) before 6 (tier 2)
    assert [s for s in lin.states if s.startswith("theta")] == ["theta[5]", "theta[7]", "theta[6]"]
    assert lin.outputs[:2] == ("theta_err[5]", "rho_tilde_err[5]")


def test_chosen_inputs_and_cycle_inputs():
    eq = case("chain_pure_shape")
    lin = linearize(eq, inputs=[5, "4", 2])
    assert lin.inputs == ("alpha[5]", "alpha[4]", "alpha[2]")
    model = model_for(eq.system.graph)
    w = model.similarity_from_full(eq.full_state()).full()
    jac_alpha = model.similarity_jacobian(w, np.asarray(eq.system.alpha))[1].full()
    np.testing.assert_allclose(lin.b, lin.transform @ jac_alpha[:, [4, 3, 1]], atol=1e-14)


def test_frozen_and_read_only():
    lin = linearize(case("prop41_circling_stable"))
    with pytest.raises(dataclasses.FrozenInstanceError):
        lin.a = np.zeros((2, 2))
    with pytest.raises(ValueError):
        lin.a[0, 0] = 1.0
    assert isinstance(lin, Linearization)


def test_shape_map_jacobian_cached_per_structure():
    eq = case("fig2b_circling")
    linearize(eq)
    before = _shape_map_jacobian.cache_info()
    linearize(eq)
    linearize(circling(eq.system.with_alpha({4: 0.3})))
    after = _shape_map_jacobian.cache_info()
    assert after.misses == before.misses and after.hits == before.hits + 2


def test_equilibrium_point_is_stationary():
    for name in CASES:
        eq = case(name)
        model = model_for(eq.system.graph)
        w = model.similarity_from_full(eq.full_state())
        wdot = model.similarity_dynamics(w, np.asarray(eq.system.alpha))[0].full()
        assert np.abs(wdot).max() < 1e-12, name


@pytest.mark.parametrize("name", sorted(CASES))
def test_transform_matches_finite_differences(name):
    """T = d Phi / d w against central differences of `similarity_shape` (h = 1e-6)."""
    eq = case(name)
    lin = linearize(eq)
    graph = eq.system.graph
    model = model_for(graph)
    alpha = np.asarray(eq.system.alpha)
    w0 = model.similarity_from_full(eq.full_state()).full()
    free = list(model.structure.free)

    def phi(wvec):
        w = wvec.reshape(w0.shape, order="F")
        th, rt, _ = model.similarity_shape(w, alpha)
        th, rt = th.full().ravel(), rt.full().ravel()
        out = [wvec[2 * k + d] for k, i in enumerate(free) if graph.tier[i] == 0 for d in (0, 1)]
        for b in graph.components[0].branch_order:
            out.extend([th[b], rt[b]])
        return np.asarray(out)

    v0, h = w0.ravel(order="F"), 1e-6
    fd = np.column_stack([(phi(v0 + h * e) - phi(v0 - h * e)) / (2 * h) for e in np.eye(v0.size)])
    np.testing.assert_allclose(lin.transform, fd, atol=1e-7)


# ------------------------------------------------------------------ A: poles and blocks
@pytest.mark.parametrize("name", sorted(CASES))
def test_poles_equal_stability_eigenvalues(name):
    eq = case(name)
    rep = stability(eq)
    assert_same_multiset(poles(linearize(eq)), rep.eigenvalues_tau, 1e-9)
    assert_same_multiset(ct.poles(linearize(eq).to_statespace()), rep.eigenvalues_tau, 1e-9)


@pytest.mark.parametrize("name", sorted(CASES))
def test_branch_blocks_closed_form_and_stability(name):
    eq = case(name)
    lin, rep = linearize(eq), stability(eq)
    graph = eq.system.graph
    alpha, tau = eq.system.alpha, eq.tau
    for b in graph.components[0].branch_order:
        lab = graph.label(b)
        i, ok = own_rows(lin, lab)
        assert ok
        block = lin.a[i : i + 2, i : i + 2]
        want, *_ = branch_block_closed_form(alpha[b], alpha[graph.components[0].reference], tau)
        np.testing.assert_allclose(block, want, atol=1e-10)
        np.testing.assert_allclose(block, rep.agents[lab].block, atol=1e-10)


def test_cycle_block_and_triangular_structure():
    eq = case("tree_pure_shape")
    lin, rep = linearize(eq), stability(eq)
    nc = rep.cycle_jacobian.shape[0]
    np.testing.assert_allclose(lin.a[:nc, :nc], rep.cycle_jacobian, atol=1e-12)
    # block lower-triangular: no state depends on an agent later in tier order
    for r in range(nc, lin.a.shape[0], 2):
        np.testing.assert_allclose(lin.a[r : r + 2, r + 2 :], 0.0, atol=1e-12)


def test_prop41_pure_shape_jacobian_paper_form():
    """Paper Prop 4.1 proof: the Jacobian in terms of beta, det = 2 cos^2(alpha1 - beta)."""
    a1, a2, a3 = 1.0, 0.3, 0.2
    eq = pure_shape(cb_system(PROP41, [a1, a2, a3]), 1)
    lin = linearize(eq)
    beta = (a1 + a2) / 2
    c13, c1 = math.cos(a3 - beta), math.cos(a1 - beta)
    want = np.array(
        [
            [
                math.cos(2 * beta - a3) * c1 / c13,
                -(c1**2) * (math.sin(a3) + math.sin(2 * beta - a3)) / c13**2,
            ],
            [math.sin(2 * beta - a3), 2 * math.cos(beta) * c1],
        ]
    )
    np.testing.assert_allclose(lin.a, want, atol=1e-12)
    assert np.linalg.det(lin.a) == pytest.approx(2 * c1**2, abs=1e-12)
    sign = np.sign(2 * math.cos(a1 + a2 - a3) + math.cos(a3))
    assert np.all(np.sign(poles(lin).real) == sign)


def test_prop41_rectilinear_remark():
    a1, a3 = 0.7, 0.5
    eq = rectilinear(cb_system(PROP41, [a1, a1 + PI, a3]))
    lin = linearize(eq)
    rt = eq.rho_tilde[2]
    np.testing.assert_allclose(lin.a, [[-math.cos(a3) / rt, 0.0], [-math.sin(a3), 0.0]], atol=1e-12)
    assert_same_multiset(poles(lin), [-math.cos(a3) / rt, 0.0], 1e-12)


@SETTINGS
@given(random_equilibria())
def test_random_graphs_blocks_and_poles(eq):
    lin, rep = linearize(eq), stability(eq)
    graph = eq.system.graph
    for b in graph.components[0].branch_order:
        i, _ = own_rows(lin, graph.label(b))
        a_ref = eq.system.alpha[graph.components[0].reference]
        want, *_ = branch_block_closed_form(eq.system.alpha[b], a_ref, eq.tau)
        np.testing.assert_allclose(lin.a[i : i + 2, i : i + 2], want, atol=1e-9)
        np.testing.assert_allclose(
            lin.a[i : i + 2, i : i + 2], rep.agents[graph.label(b)].block, atol=1e-10
        )
    eig = np.asarray(rep.eigenvalues_tau)
    gaps = np.abs(eig[:, None] - eig[None, :]) + np.eye(eig.size)
    assume(gaps.min() > 1e-3)  # well-separated: eigenvalues are well conditioned
    assert_same_multiset(poles(lin), eig, 1e-9)


# ------------------------------------------------------------------ B: input matrix
def check_input_columns(eq):
    """Every column of B for the default inputs (the branch agents in tier order)."""
    lin = linearize(eq)
    graph = eq.system.graph
    n = graph.n
    branches = graph.components[0].branch_order
    ncyc = lin.states.index(f"theta[{graph.label(branches[0])}]")
    for j, b in enumerate(branches):
        lab = graph.label(b)
        assert lin.inputs[j] == f"alpha[{lab}]"
        i, _ = own_rows(lin, lab)
        a_b, rt_b = eq.system.alpha[b], eq.rho_tilde[b]
        # closed form: d/d alpha_b of paper eqs. 13-14
        np.testing.assert_allclose(
            lin.b[i : i + 2, j], [math.cos(a_b) / rt_b, math.sin(a_b)], atol=1e-12
        )
        fd = pure_shape_fd_alpha(eq, b)
        np.testing.assert_allclose(lin.b[i : i + 2, j], [fd[b], fd[n + b]], atol=1e-6)
        pursuers = [graph.index(p) for p in graph.pursuers_of(lab)]
        # positions are continuous, so a step in alpha_b also turns theta of b's
        # pursuers by the same amount: B = (pure-shape d/d alpha at fixed theta)
        # + the A columns of those pursuers' theta (this reaches grandchildren too,
        # through their target's turn rate)
        theta_cols = [own_rows(lin, graph.label(p))[0] for p in pursuers]
        for c in branches:
            k, _ = own_rows(lin, graph.label(c))
            if c in pursuers:
                th_c, rt_c = eq.theta[c], eq.rho_tilde[c]
                want = [-math.cos(a_b) / rt_b + math.cos(th_c) / rt_c, math.sin(th_c)]
                np.testing.assert_allclose(lin.b[k : k + 2, j], want, atol=1e-12)
            if c != b:
                expected = np.array([fd[c], fd[n + c]])
                for col in theta_cols:
                    expected = expected + lin.a[k : k + 2, col]
                np.testing.assert_allclose(lin.b[k : k + 2, j], expected, atol=1e-6)
        np.testing.assert_allclose(lin.b[:ncyc, j], 0.0, atol=1e-14)  # the cycle ignores alpha_b


@pytest.mark.parametrize("name", sorted(CASES))
def test_input_columns_closed_form_and_finite_differences(name):
    check_input_columns(case(name))


@SETTINGS
@given(random_equilibria())
def test_random_graphs_input_columns(eq):
    check_input_columns(eq)


# ------------------------------------------------------------------ damping, time scaling
@pytest.mark.parametrize("name", sorted(CASES))
def test_damping_table(name):
    lin = linearize(case(name))
    rows = damping_table(lin).rows()
    assert_same_multiset([r["pole"] for r in rows], np.linalg.eigvals(lin.a), 1e-9)
    for r in rows:
        p = r["pole"]
        assert set(r) == {"pole", "wn", "zeta", "time_constant"}
        assert r["wn"] == pytest.approx(abs(p), rel=1e-12)
        assert r["zeta"] == pytest.approx(-p.real / abs(p), rel=1e-9, abs=1e-12)
        assert r["time_constant"] == pytest.approx(-1.0 / p.real, rel=1e-12)


def test_damping_zero_pole_is_nan_zeta():
    eq = rectilinear(cb_system(PROP41, [0.7, 0.7 + PI, 0.5]))
    rows = damping_table(linearize(eq)).rows()
    zero = min(rows, key=lambda r: abs(r["pole"]))
    assert abs(zero["pole"]) < 1e-12
    assert zero["wn"] < 1e-12
    assert abs(zero["time_constant"]) > 1e10
    assert math.isnan(zero["zeta"]) or abs(zero["zeta"]) <= 1.0 + 1e-12


@pytest.mark.parametrize("rho_ref", [0.5, 2.0, 7.3])
def test_real_time_divides_poles_by_rho_ref(rho_ref):
    eq = case("fig2b_circling")
    lin = linearize(eq)
    assert_same_multiset(poles(lin, "t", rho_ref), poles(lin) / rho_ref, 1e-12)
    assert_same_multiset(
        poles(lin, "t", rho_ref), stability(eq, rho_ref=rho_ref).eigenvalues_t, 1e-9
    )
    sys = lin.to_statespace("t", rho_ref)
    np.testing.assert_allclose(sys.A, lin.a / rho_ref)
    np.testing.assert_allclose(sys.B, lin.b / rho_ref)
    np.testing.assert_array_equal(sys.C, lin.c)
    rows_t, rows_tau = damping_table(lin, "t", rho_ref).rows(), damping_table(lin).rows()
    for rt_, rtau in zip(
        sorted(rows_t, key=lambda r: (r["pole"].real, r["pole"].imag)),
        sorted(rows_tau, key=lambda r: (r["pole"].real, r["pole"].imag)),
        strict=True,
    ):
        assert rt_["time_constant"] == pytest.approx(rho_ref * rtau["time_constant"])
        assert rt_["zeta"] == pytest.approx(rtau["zeta"])


# ------------------------------------------------------------------ responses
@pytest.mark.parametrize("name", ["fig2b_circling", "prop41_circling_stable", "chain_circling"])
def test_step_final_value_is_dc_gain(name):
    lin = linearize(case(name))
    assert poles(lin).real.max() < 0
    dc = -lin.c @ np.linalg.solve(lin.a, lin.b)
    horizon = 40.0 / -poles(lin).real.max()  # e^-40 of the slowest mode left
    step = responses(lin, np.linspace(0.0, horizon, 2001)).step
    assert step.input_labels == list(lin.inputs) and step.output_labels == list(lin.outputs)
    for j, _inp in enumerate(lin.inputs):
        for i, _out in enumerate(lin.outputs):
            y = step.outputs[i, j]
            assert y.shape == step.time.shape
            assert y[0] == pytest.approx(0.0, abs=1e-14)
            assert y[-1] == pytest.approx(dc[i, j], abs=1e-8)


def test_initial_response_matches_expm_and_nonlinear():
    """Free response vs expm(A t) z0, and vs the nonlinear branch dynamics (solve_ivp)."""
    eq = case("prop41_circling_stable")
    lin = linearize(eq)
    tpts = np.linspace(0.0, 10.0, 101)
    z0 = np.array([1e-4, -2e-4])
    free = responses(lin, tpts, {"theta[3]": z0[0], "rho_tilde[3]": z0[1]}).initial
    ref = np.column_stack([expm(lin.a * t) @ z0 for t in tpts])
    np.testing.assert_allclose(free.states[free.state_labels.index("theta[3]")], ref[0], atol=1e-12)
    out = free.output_labels.index("rho_tilde_err[3]")
    np.testing.assert_allclose(free.outputs[out], ref[1], atol=1e-12)
    np.testing.assert_allclose(free.time, tpts)
    # nonlinear: a 2-cycle has no shape state, so the branch ODE alone is exact
    model = model_for(eq.system.graph)
    alpha = np.asarray(eq.system.alpha)

    def rhs(_t, x):
        th, rt = eq.theta.copy(), eq.rho_tilde.copy()
        th[2], rt[2] = x
        th_dot, rt_dot, _ = model.pure_shape_dynamics(th, rt, alpha)
        return [float(th_dot[2]), float(rt_dot[2])]

    x0 = [eq.theta[2] + z0[0], eq.rho_tilde[2] + z0[1]]
    sol = solve_ivp(rhs, (0, 10), x0, t_eval=tpts, rtol=1e-12, atol=1e-14)
    dev = sol.y - np.array([[eq.theta[2]], [eq.rho_tilde[2]]])
    np.testing.assert_allclose(dev, ref, atol=5e-8)  # O(|z0|^2)


@pytest.mark.parametrize("name", ["fig2b_circling", "chain_pure_shape", "tree_pure_shape"])
def test_free_response_matches_nonlinear_similarity_dynamics(name):
    """Integrate the nonlinear w dynamics (closure by construction) from w* + T^-1 z0
    and map back with Phi: agrees with expm(A tau) z0 to O(|z0|^2)."""
    eq = case(name)
    lin = linearize(eq)
    graph = eq.system.graph
    model = model_for(graph)
    alpha = np.asarray(eq.system.alpha)
    w_star = model.similarity_from_full(eq.full_state()).full()
    free = list(model.structure.free)
    cyc = [2 * k + d for k, i in enumerate(free) if graph.tier[i] == 0 for d in (0, 1)]
    branches = list(graph.components[0].branch_order)

    def phi(wvec):
        w = wvec.reshape(w_star.shape, order="F")
        th, rt, _ = model.similarity_shape(w, alpha)
        th, rt = th.full().ravel(), rt.full().ravel()
        return np.concatenate([wvec[cyc], np.column_stack([th[branches], rt[branches]]).ravel()])

    def rhs(_t, wvec):
        w = wvec.reshape(w_star.shape, order="F")
        return model.similarity_dynamics(w, alpha)[0].full().ravel(order="F")

    rng = np.random.default_rng(3)
    direction = rng.standard_normal(len(lin.states))
    v_star = w_star.ravel(order="F")
    z_star = phi(v_star)
    tpts = np.linspace(0.0, 4.0, 21)
    for eps in (1e-4, 1e-5):  # linearisation error must be O(eps^2)
        z0 = eps * direction
        v0 = v_star + np.linalg.solve(lin.transform, z0)
        sol = solve_ivp(rhs, (0.0, 4.0), v0, t_eval=tpts, rtol=1e-12, atol=1e-15)
        for t, v in zip(tpts, sol.y.T, strict=True):
            dz = phi(v) - z_star
            dz[len(cyc) :: 2] = (dz[len(cyc) :: 2] + PI) % (2 * PI) - PI  # theta differences
            np.testing.assert_allclose(dz, expm(lin.a * t) @ z0, atol=50.0 * eps**2)


def test_initial_state_as_vector_and_errors():
    lin = linearize(case("fig2b_circling"))
    r = responses(lin, 5.0, [0.0, 0.0, 0.1, 0.0])
    assert r.initial.state_labels == list(lin.states)
    assert r.initial.states[2, 0] == 0.1 and r.time_unit == "tau"
    with pytest.raises(ValueError, match="initial_state needs 4 values"):
        responses(lin, 5.0, [0.1])
    with pytest.raises(ValueError, match="unknown state 'theta\\[9\\]'"):
        responses(lin, 5.0, {"theta[9]": 0.1})


def test_real_time_response_is_time_scaled():
    lin = linearize(case("fig2b_circling"))
    rho = 3.0
    r_tau = responses(lin, np.linspace(0, 10, 51), {"theta[4]": 0.1})
    r_t = responses(lin, rho * np.linspace(0, 10, 51), {"theta[4]": 0.1}, time="t", rho_ref=rho)
    assert r_t.time_unit == "t"
    np.testing.assert_allclose(r_t.initial.states, r_tau.initial.states, atol=1e-12)


# ------------------------------------------------------------------ controllability
def test_fig2b_controllable_from_alpha4_own_block():
    eq = case("fig2b_circling")
    rep = controllability(linearize(eq))
    assert rep.agents[4].controllable and rep.agents[4].rank == 2
    rt = eq.rho_tilde[3]
    assert rep.agents[4].ctrb_det == pytest.approx(2 * math.sin(PI / 6) / rt**2)
    # the cycle does not feel a branch agent's alpha
    assert rep.n_states == 4 and rep.rank == 2 and not rep.controllable
    assert rep.uncontrollable_states == 2
    assert rep.as_dict()["agents"][4] == {
        "rank": 2,
        "controllable": True,
        "ctrb_det": rep.agents[4].ctrb_det,
    }


def test_cycle_inputs_make_the_whole_model_controllable():
    rep = controllability(linearize(case("fig2b_circling"), inputs=[3, 4]))
    assert rep.rank == 4 and rep.controllable
    assert list(rep.agents) == [4]


@SETTINGS
@given(random_equilibria())
def test_random_graphs_own_block_ctrb_det(eq):
    """det [B, A B] of b's own pair: (sin th + s^3 - s c cos th + L s c rt)/rt^2."""
    rep = controllability(linearize(eq))
    graph = eq.system.graph
    for b in graph.components[0].branch_order:
        a_b = eq.system.alpha[b]
        a_ref = eq.system.alpha[graph.components[0].reference]
        _, th, rt, big_l = branch_block_closed_form(a_b, a_ref, eq.tau)
        s, c = math.sin(a_b), math.cos(a_b)
        want = (math.sin(th) + s**3 - s * c * math.cos(th) + big_l * s * c * rt) / rt**2
        got = rep.agents[graph.label(b)]
        assert got.ctrb_det == pytest.approx(want, abs=1e-9)
        if abs(want) > 1e-6:
            assert got.controllable and got.rank == 2


# ------------------------------------------------------------------ errors and layering
def test_errors():
    s = cb_system(*FIG2B)
    with pytest.raises(ValueError, match="does not exist"):
        linearize(rectilinear(s))
    eq = circling(s)
    with pytest.raises(ValueError, match="unknown agent 9"):
        linearize(eq, inputs=[9])
    with pytest.raises(ValueError, match="sequence of agent labels"):
        linearize(eq, inputs=4)
    with pytest.raises(ValueError, match="repeat"):
        linearize(eq, inputs=[4, "4"])
    with pytest.raises(ValueError, match="lone 2-cycle"):
        linearize(circling(cb_system("1>2,2>1", [PI / 3, 2 * PI / 3])))
    lin = linearize(eq)
    with pytest.raises(ValueError, match="time must be"):
        lin.to_statespace("s")
    with pytest.raises(ValueError, match="rho_ref must be finite and > 0"):
        poles(lin, "t", rho_ref=0.0)


def test_pure_cycle_has_no_inputs_or_outputs():
    eq = next(e for e in equilibria(cb_system("1>2,2>3,3>1", [1.0, 0.8, 1.3])) if e.exists)
    lin = linearize(eq)
    assert lin.states == ("w_x[3]", "w_y[3]") and lin.inputs == () and lin.outputs == ()
    assert_same_multiset(poles(lin), stability(eq).eigenvalues_tau, 1e-9)
    r = responses(lin, 5.0, [0.1, 0.0])
    assert r.step is None and r.initial.noutputs == 0
    assert controllability(lin).rank == 0
