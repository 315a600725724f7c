"""Tests for cbopt.models: the symbolic CasADi models of CB pursuit.

References, best first: an independent numpy implementation of paper eqs. 1, 3 and 6
(rotation-matrix definitions of kappa and theta, via atan2); closed forms (the CB
law's kappa' = -mu sin(kappa - alpha), integrated exactly; Prop 4.1's determinant
and the general branch block's trace); sympy derivations of paper eqs. 13-14 and
eq. generalJacobian; central finite differences of full-state simulations (the
acceptance test); invariants (SE(2) symmetry, invariance of the CB manifold).
"""

import math

import casadi as ca
import numpy as np
import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from cbopt import (
    cb_system,
    manifold_state,
    model_for,
    random_state,
    simulate,
    state_from_shape,
)
from cbopt.errors import ParameterError
from cbopt.graph import PursuitGraph, chain, cycle, random_graph

PI = math.pi
FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = (PI / 3, PI / 4, 5 * PI / 12, PI / 6)
PROP41 = "1>2,2>1,3>1"
# graphs with branches, chains, a tree and two components
FIXED_GRAPHS = [
    FIG2,
    PROP41,
    "1>2,2>3,3>1,4>1,5>4,6>5",
    "1>2,2>3,3>4,4>1,5>2,6>5,7>2",
    "1>2,2>1,3>4,4>5,5>3,6>3,7>6",
]
SIM_TOL = 1e-12  # CVODES rtol = atol for the finite-difference acceptance test
FD_STEP = 1e-3  # 4th-order central differences: truncation ~ h^4, noise ~ SIM_TOL / h
FD_REL = 1e-6

MIN_RHO = 0.1  # FD truncation grows like h^2 / rho^3: skip runs with a near collision


def examples(n):
    """Hypothesis settings: n examples, no deadline, no example database (no files)."""
    return settings(
        max_examples=n,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
    )


# --- independent reference implementation (paper eqs. 1, 3, 6) --------------------------


def wrap(a):
    """Angles to (-pi, pi]."""
    return np.angle(np.exp(1j * np.asarray(a)))


def numpy_shape(x, targets):
    """Paper eq. 3: R(kappa) x_i . e_ij = 1, R(theta) x_j . e_ji = 1, rho = |r_j - r_i|.

    R(k) x = cos(k) x + sin(k) y with y = x^perp, so cos k = x.e and sin k = y.e.
    """
    xs = np.reshape(np.asarray(x, dtype=float), (-1, 3))
    tg = np.asarray(targets)
    r, phi = xs[:, :2], xs[:, 2]
    xv = np.column_stack([np.cos(phi), np.sin(phi)])
    yv = np.column_stack([-np.sin(phi), np.cos(phi)])
    d = r[tg] - r
    rho = np.sqrt(np.sum(d**2, axis=1))
    e = d / rho[:, None]  # unit line of sight i -> j
    kappa = np.arctan2(np.sum(yv * e, axis=1), np.sum(xv * e, axis=1))
    theta = np.arctan2(np.sum(yv[tg] * -e, axis=1), np.sum(xv[tg] * -e, axis=1))
    return kappa, theta, rho


def numpy_dynamics(x, targets, alpha, mu):
    """Paper eq. 1 (unit speed, phi' = u) closed with the CB law, paper eq. 6."""
    kappa, theta, rho = numpy_shape(x, targets)
    phi = np.reshape(np.asarray(x, dtype=float), (-1, 3))[:, 2]
    u = mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho
    return np.column_stack([np.cos(phi), np.sin(phi), u]).reshape(-1)


def as_np(v):
    """CasADi output (DM) to a dense numpy array (column vectors flattened)."""
    a = np.asarray(ca.DM(v).full())
    return a.ravel() if a.shape[1] == 1 or a.shape[0] == 1 else a


def refs_per_agent(graph):
    """Index of each agent's reference agent (its component's reference)."""
    refs = np.array([c.reference for c in graph.components])
    return refs[np.asarray(graph.component_of)]


# --- strategies --------------------------------------------------------------------------


@st.composite
def graph_cases(draw, max_cycle=5, max_branches=6, min_branches=0):
    """A random connected graph with branches in up to 3 tiers, plus a seed."""
    m = draw(st.integers(2, max_cycle))
    n = m + draw(st.integers(min_branches, max_branches))
    seed = draw(st.integers(0, 2**31 - 1))
    return random_graph(n, m, np.random.default_rng(seed), max_tier=3), seed


def random_system(graph, seed):
    rng = np.random.default_rng(seed + 1)
    return cb_system(graph, rng.uniform(-PI, PI, graph.n), rng.uniform(0.3, 3.0, graph.n))


# --- the full model against numpy --------------------------------------------------------


@given(graph_cases(max_cycle=6, max_branches=8))
@examples(40)
def test_dynamics_match_numpy_paper_equations(case):
    graph, seed = case
    system = random_system(graph, seed)
    model = model_for(graph)
    for k in range(3):
        x = random_state(graph, seed=seed + k)
        ref = numpy_dynamics(x, graph.targets, np.array(system.alpha), np.array(system.mu))
        got = as_np(model.dynamics(x, system.p))
        np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            as_np(model.controls(x, system.p)), ref[2::3], rtol=1e-12, atol=1e-12
        )


@given(graph_cases(max_cycle=6, max_branches=8))
@examples(40)
def test_shape_matches_numpy_paper_definitions(case):
    graph, seed = case
    model = model_for(graph)
    x = random_state(graph, seed=seed)
    for got, ref, angle in zip(
        model.shape(x), numpy_shape(x, graph.targets), (True, True, False), strict=True
    ):
        got = as_np(got)
        diff = wrap(got - ref) if angle else got - ref
        assert np.max(np.abs(diff)) < 1e-12
        if angle:
            assert np.all((got > -PI) & (got <= PI))


@given(graph_cases(max_cycle=5, max_branches=5))
@examples(25)
def test_exact_jacobian_matches_central_differences(case):
    graph, seed = case
    system = random_system(graph, seed)
    model = model_for(graph)
    x = random_state(graph, seed=seed)
    jac = as_np(model.dynamics_jacobian(x, system.p))
    h = 1e-6
    fd = np.empty_like(jac)
    for k in range(x.size):
        dx = np.zeros_like(x)
        dx[k] = h
        fd[:, k] = (
            as_np(model.dynamics(x + dx, system.p)) - as_np(model.dynamics(x - dx, system.p))
        ) / (2 * h)
    rel = np.max(np.abs(fd - jac)) / max(np.max(np.abs(jac)), 1.0)
    assert rel < 1e-6


# --- acceptance: shape dynamics vs finite differences of full simulations ---------------


def fd_run(system, x0, centres=(0.4, 0.9)):
    """Simulate with tight tolerances at t-h, t, t+h; return the trajectory and indices."""
    times = [0.0]
    for c in centres:
        times += [c + j * FD_STEP for j in (-2, -1, 0, 1, 2)]
    traj = simulate(system, x0, times, rtol=SIM_TOL, atol=SIM_TOL)
    return traj, [tuple(1 + 5 * k + j for j in range(5)) for k in range(len(centres))]


def central(values, idx, angle=False):
    """Fourth-order central difference (Richardson: truncation ~ h^4) at idx[2]."""
    a, b, _, d, e = idx

    def diff(i, j):
        v = values[j] - values[i]
        return wrap(v) if angle else v

    return (8 * diff(b, d) - diff(a, e)) / (12 * FD_STEP)


def rel_err(fd, model):
    fd, model = np.asarray(fd, dtype=float), np.asarray(model, dtype=float)
    return np.max(np.abs(fd - model)) / max(np.max(np.abs(model)), 1.0)


def check_off_manifold(graph, seed):
    system = random_system(graph, seed)
    model = model_for(graph)
    traj, samples = fd_run(system, random_state(graph, seed=seed))
    if traj.status != "success" or traj.rho.min() < MIN_RHO:
        return False
    for idx in samples:
        k = idx[2]
        kd, td, rd = (
            as_np(v)
            for v in model.shape_dynamics(traj.kappa[k], traj.theta[k], traj.rho[k], system.p)
        )
        assert rel_err(central(traj.kappa, idx, True), kd) < FD_REL
        assert rel_err(central(traj.theta, idx, True), td) < FD_REL
        assert rel_err(central(traj.rho, idx), rd) < FD_REL
    return True


def check_on_manifold(graph, seed):
    system = random_system(graph, seed)
    alpha = np.asarray(system.alpha)
    model = model_for(graph)
    traj, samples = fd_run(system, manifold_state(system, seed=seed))
    if traj.status != "success" or traj.rho.min() < MIN_RHO:
        return False
    ref = refs_per_agent(graph)
    refs = [c.reference for c in graph.components]
    for idx in samples:
        k = idx[2]
        theta, rho = traj.theta[k], traj.rho[k]
        assert np.max(np.abs(wrap(traj.kappa[k] - alpha))) < 1e-9
        # real-time manifold dynamics (paper eqs. 8, 11)
        td, rd = (as_np(v) for v in model.manifold_dynamics(theta, rho, alpha))
        assert rel_err(central(traj.theta, idx, True), td) < FD_REL
        assert rel_err(central(traj.rho, idx), rd) < FD_REL
        # rescaled time d tau = dt / rho_ref (paper eqs. 12-16)
        rho_ref = rho[ref]
        rt_series = traj.rho / traj.rho[:, ref]
        th_p, rt_p, lam_p = (
            as_np(v) for v in model.pure_shape_dynamics(theta, rho / rho_ref, alpha)
        )
        assert rel_err(rho_ref * central(traj.theta, idx, True), th_p) < FD_REL
        assert rel_err(rho_ref * central(rt_series, idx), rt_p) < FD_REL
        assert rel_err(central(traj.rho[:, refs], idx), np.atleast_1d(lam_p)) < FD_REL
        # similarity coordinates w_i = (z_i - z_ref) / (z_target(ref) - z_ref)
        if model.structure.free.size == 0:
            continue
        ws = [as_np(model.similarity_from_full(traj.states[j].reshape(-1))) for j in idx]
        w = ws[2]
        wd, lam_s, omega = (as_np(v) for v in model.similarity_dynamics(w, alpha))
        free = model.structure.free
        rho_ref_free = rho_ref[free]
        fd_w = rho_ref_free[None, :] * central(ws, (0, 1, 2, 3, 4)).reshape(wd.shape)
        assert rel_err(fd_w, wd) < FD_REL
        assert rel_err(central(traj.rho[:, refs], idx), np.atleast_1d(lam_s)) < FD_REL
        z = traj.positions[..., 0] + 1j * traj.positions[..., 1]
        ref_dir = np.angle(z[:, [graph.targets[r] for r in refs]] - z[:, refs])
        fd_om = rho[refs] * central(ref_dir, idx, True)
        assert rel_err(fd_om, np.atleast_1d(omega)) < FD_REL
    return True


@pytest.mark.parametrize("spec", FIXED_GRAPHS)
def test_shape_dynamics_match_simulation_fixed_graphs(spec):
    graph = PursuitGraph.from_string(spec)
    assert check_off_manifold(graph, seed=3)
    assert check_on_manifold(graph, seed=3)


@given(graph_cases(max_cycle=4, max_branches=6, min_branches=1))
@examples(25)
def test_shape_dynamics_match_simulation_off_manifold(case):
    assume(check_off_manifold(*case))


@given(graph_cases(max_cycle=4, max_branches=6, min_branches=1))
@examples(25)
def test_manifold_and_rescaled_dynamics_match_simulation(case):
    assume(check_on_manifold(*case))


def test_similarity_shape_matches_full_state():
    """Shape read back from w: theta, rho / rho_ref and headings in the w frame."""
    graph = PursuitGraph.from_string(FIXED_GRAPHS[-1])
    system = random_system(graph, 5)
    model = model_for(graph)
    x = manifold_state(system, seed=5)
    _, theta, rho = numpy_shape(x, graph.targets)
    w = as_np(model.similarity_from_full(x))
    th_w, rt_w, heading = (as_np(v) for v in model.similarity_shape(w, system.alpha))
    ref = refs_per_agent(graph)
    np.testing.assert_allclose(wrap(th_w - theta), 0.0, atol=1e-12)
    np.testing.assert_allclose(rt_w, rho / rho[ref], rtol=1e-12)
    z = x.reshape(-1, 3)[:, 0] + 1j * x.reshape(-1, 3)[:, 1]
    tg = np.asarray(graph.targets)
    frame = np.angle(z[tg[ref]] - z[ref])
    phi = x.reshape(-1, 3)[:, 2]
    np.testing.assert_allclose(heading[0] + 1j * heading[1], np.exp(1j * (phi - frame)), atol=1e-12)


# --- state from shape --------------------------------------------------------------------


@pytest.mark.parametrize("spec", FIXED_GRAPHS)
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_full_from_shape_inverts_shape(spec, seed):
    graph = PursuitGraph.from_string(spec)
    model = model_for(graph)
    x = random_state(graph, seed=seed)
    kappa, theta, rho = numpy_shape(x, graph.targets)
    xs = x.reshape(-1, 3)
    refs = [c.reference for c in graph.components]
    frame = xs[refs].T  # (3, C): each reference agent's pose
    x_rec, closure = model.full_from_shape(kappa, theta, rho, frame)
    x_rec, closure = as_np(x_rec).reshape(-1, 3), np.asarray(ca.DM(closure).full())
    np.testing.assert_allclose(x_rec[:, :2], xs[:, :2], atol=1e-10)
    assert np.max(np.abs(wrap(x_rec[:, 2] - xs[:, 2]))) < 1e-10
    assert closure.shape == (3, len(refs))
    assert np.max(np.abs(closure)) < 1e-10
    # the public wrapper gives the same state
    system = random_system(graph, seed)
    x_pub = state_from_shape(system, theta, rho, kappa=kappa, frame=frame).reshape(-1, 3)
    np.testing.assert_allclose(x_pub[:, :2], xs[:, :2], atol=1e-10)
    # a reference arc that does not match the rest of the cycle does not close
    bad = rho.copy()
    bad[refs[-1]] += 0.1
    _, closure_bad = model.full_from_shape(kappa, theta, bad, frame)
    closure_bad = np.asarray(ca.DM(closure_bad).full())
    assert closure_bad[2, -1] == pytest.approx(-0.1, abs=1e-10)  # reconstructed - given
    with pytest.raises(ParameterError, match="do not close the cycle"):
        state_from_shape(system, theta, bad, kappa=kappa, frame=frame)


def test_state_from_shape_at_circling_equilibrium_is_on_the_circle():
    """Corrected Prop 3.1(2): every agent on one circle of radius rho_12 / (2 |sin alpha_1|)."""
    system = cb_system(FIG2, FIG2B)
    alpha = np.asarray(FIG2B)
    rho = np.sin(alpha) / np.sin(alpha[0])
    x = state_from_shape(system, PI - alpha, rho).reshape(-1, 3)
    z = x[:, 0] + 1j * x[:, 1]
    heading = np.exp(1j * x[:, 2])
    radius = 1.0 / (2 * np.sin(alpha[0]))
    centre = z + 1j * radius * heading  # centre to the left: counter-clockwise circling
    np.testing.assert_allclose(centre, centre[0], atol=1e-12)
    np.testing.assert_allclose(np.abs(z - centre[0]), radius, rtol=1e-12)
    # station: agent 4 trails agent 1 by the central angle 2 alpha_4 (60 deg)
    psi = np.angle(z - centre[0])
    assert wrap(psi[0] - psi[3]) == pytest.approx(2 * alpha[3], abs=1e-12)


# --- invariants --------------------------------------------------------------------------


@pytest.mark.parametrize("spec", [FIG2, "1>2,2>3,3>1,4>1,5>4,6>5", FIXED_GRAPHS[-1]])
def test_se2_invariance_of_shape_along_a_run(spec):
    graph = PursuitGraph.from_string(spec)
    system = random_system(graph, 11)
    x0 = random_state(graph, seed=11).reshape(-1, 3)
    beta, shift = 0.7, np.array([12.5, -7.25])
    rot = np.array([[np.cos(beta), -np.sin(beta)], [np.sin(beta), np.cos(beta)]])
    x1 = np.column_stack([x0[:, :2] @ rot.T + shift, x0[:, 2] + beta])
    t = np.linspace(0.0, 10.0, 101)
    a = simulate(system, x0, t, rtol=1e-12, atol=1e-12)
    b = simulate(system, x1, t, rtol=1e-12, atol=1e-12)
    assert a.status == b.status == "success"
    assert np.max(np.abs(wrap(a.kappa - b.kappa))) < 1e-8
    assert np.max(np.abs(wrap(a.theta - b.theta))) < 1e-8
    assert np.max(np.abs(a.rho - b.rho)) < 1e-8
    # and the run itself is the transformed run (equivariance)
    np.testing.assert_allclose(b.positions, a.positions @ rot.T + shift, atol=1e-7)


@pytest.mark.parametrize(
    "spec,alpha",
    [
        (FIG2, FIG2B),
        (FIG2, (2 * PI / 3,) * 3 + (2 * PI / 5,)),
        ("1>2,2>3,3>1,4>1,5>4", (*FIG2B, 0.4 * PI)),
    ],
)
def test_cb_manifold_is_invariant(spec, alpha):
    system = cb_system(spec, alpha)
    traj = simulate(
        system, manifold_state(system, seed=2), np.linspace(0, 100, 1001), rtol=1e-12, atol=1e-12
    )
    assert traj.status == "success"
    assert np.max(np.abs(wrap(traj.kappa - np.asarray(alpha)))) < 1e-8


def test_cb_manifold_attracts_at_rate_mu():
    """kappa' = -mu sin(kappa - alpha) (paper eq. 7): tan(e/2) = tan(e0/2) exp(-mu t)."""
    mu = np.array([0.8, 1.0, 1.3, 1.6])
    system = cb_system(FIG2, FIG2B, mu)
    alpha = np.asarray(FIG2B)
    t = np.linspace(0, 40, 801)
    traj = simulate(system, random_state(system.graph, seed=0), t, rtol=1e-11, atol=1e-13)
    assert traj.status == "success"
    err = wrap(traj.kappa - alpha)
    closed = 2 * np.arctan(np.tan(err[0] / 2)[None, :] * np.exp(-np.outer(t, mu)))
    np.testing.assert_allclose(err, closed, atol=1e-8)
    assert np.max(np.abs(err[-1])) < 1e-6
    for i in range(system.n):  # log slope in the linear regime |e| << 1
        window = (np.abs(err[:, i]) < 1e-2) & (np.abs(err[:, i]) > 1e-7)
        assert window.sum() > 20
        slope = np.polyfit(t[window], np.log(np.abs(err[window, i])), 1)[0]
        assert slope == pytest.approx(-mu[i], rel=1e-3)


# --- vectorised build --------------------------------------------------------------------


def test_vectorised_model_for_100000_agent_cycle():
    n = 100_000
    graph = cycle(n)
    model = model_for(graph)
    rng = np.random.default_rng(0)
    k = np.arange(n)
    radius = n / (2 * PI)  # unit spacing on a circle
    x = np.column_stack(
        [radius * np.cos(2 * PI * k / n), radius * np.sin(2 * PI * k / n), rng.uniform(-PI, PI, n)]
    ).reshape(-1)
    alpha, mu = rng.uniform(-PI, PI, n), np.ones(n)
    xdot = as_np(model.dynamics(x, np.concatenate([alpha, mu])))
    np.testing.assert_allclose(xdot, numpy_dynamics(x, graph.targets, alpha, mu), atol=1e-9)
    # vectorised: the expression graph does not grow with n (an unrolled one grows like n)
    small = model_for(cycle(1000)).dynamics
    assert model.dynamics.n_instructions() == small.n_instructions()
    assert model.dynamics.n_nodes() == small.n_nodes()


# --- sympy: pure-shape branch dynamics of Prop 4.1's graph -------------------------------


def sympy_branch_model():
    """Paper eqs. 13-14 for '1>2,2>1,3>1' on the CB manifold (theta_21 = alpha_2)."""
    th, rt = sp.symbols("theta_13 rho_tilde_31", real=True)
    a1, a2, a3 = sp.symbols("alpha_1:4", real=True)
    theta21 = a2  # in mutual pursuit theta_21 is agent 2's kappa, = alpha_2 on the manifold
    f = sp.Matrix(
        [
            (sp.sin(a3) + sp.sin(th)) / rt - (sp.sin(a1) + sp.sin(theta21)),
            rt * (sp.cos(a1) + sp.cos(theta21)) - (sp.cos(a3) + sp.cos(th)),
        ]
    )
    jac = f.jacobian([th, rt])
    paper = sp.Matrix(  # eq. generalJacobian
        [
            [sp.cos(th) / rt, -(sp.sin(a3) + sp.sin(th)) / rt**2],
            [sp.sin(th), sp.cos(a1) + sp.cos(a2)],
        ]
    )
    return (th, rt, a1, a2, a3), f, jac, paper


def casadi_branch_jacobian():
    """CasADi AD of `pure_shape_dynamics` w.r.t. (theta_3, rho_tilde_3)."""
    model = model_for(PursuitGraph.from_string(PROP41))
    th3, rt3 = ca.MX.sym("theta_3"), ca.MX.sym("rho_tilde_3")
    alpha = ca.MX.sym("alpha", 3)
    theta = ca.vertcat(alpha[1], alpha[0], th3)  # theta_21 = alpha_2, theta_12 = alpha_1
    rt = ca.vertcat(1.0, 1.0, rt3)
    th_dot, rt_dot, _ = model.pure_shape_dynamics(theta, rt, alpha)
    out = ca.vertcat(th_dot[2], rt_dot[2])
    jac = ca.jacobian(out, ca.vertcat(th3, rt3))
    return ca.Function("branch", [th3, rt3, alpha], [out, jac])


def test_sympy_jacobian_is_the_papers_general_jacobian():
    _, _, jac, paper = sympy_branch_model()
    assert sp.simplify(jac - paper) == sp.zeros(2, 2)


def test_casadi_pure_shape_jacobian_matches_sympy():
    syms, f, jac, _ = sympy_branch_model()
    f_np, jac_np = sp.lambdify(syms, f, "numpy"), sp.lambdify(syms, jac, "numpy")
    branch = casadi_branch_jacobian()
    rng = np.random.default_rng(7)
    for _ in range(50):
        th, rt = rng.uniform(-PI, PI), rng.uniform(0.2, 4.0)
        a = rng.uniform(-PI, PI, 3)
        out, j = branch(th, rt, a)
        np.testing.assert_allclose(
            as_np(out), np.asarray(f_np(th, rt, *a), float).ravel(), rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(
            np.asarray(ca.DM(j).full()),
            np.asarray(jac_np(th, rt, *a), float),
            rtol=1e-12,
            atol=1e-12,
        )


def test_pure_shape_equilibrium_of_prop41_det_and_trace():
    """Prop 4.1 (b): det = 2 cos^2(alpha_1 - beta); the general branch block's trace."""
    branch = casadi_branch_jacobian()
    rng = np.random.default_rng(3)
    checked = 0
    while checked < 30:
        a1, a2, a3 = rng.uniform(-PI, PI, 3)
        beta = (a1 + a2) / 2
        tau = beta - PI / 2
        if np.cos(a1 - beta) * np.cos(a3 - beta) < 0.05:  # existence (with margin)
            continue
        th = a1 + a2 - a3
        rt = np.cos(a3 - beta) / np.cos(a1 - beta)
        assert rt == pytest.approx(np.sin(a3 - tau) / np.sin(a1 - tau), rel=1e-12)
        out, j = branch(th, rt, [a1, a2, a3])
        j = np.asarray(ca.DM(j).full())
        np.testing.assert_allclose(as_np(out), 0.0, atol=1e-12)
        assert np.linalg.det(j) == pytest.approx(2 * np.cos(a1 - beta) ** 2, rel=1e-10, abs=1e-12)
        trace = -(np.sin(a1 - tau) / np.sin(a3 - tau)) * (2 * np.cos(a3 - 2 * tau) - np.cos(a3))
        assert np.trace(j) == pytest.approx(trace, rel=1e-10, abs=1e-12)
        sign = np.sign(2 * np.cos(a1 + a2 - a3) + np.cos(a3))
        assert np.sign(np.max(np.linalg.eigvals(j).real)) == sign
        checked += 1


def test_chain_model_structure_and_values():
    """A chain's rho_tilde dynamics use its component's reference arc (paper eq. 15)."""
    graph = chain(3, 3)
    model = model_for(graph)
    rng = np.random.default_rng(1)
    theta, rt, alpha = rng.uniform(-PI, PI, 6), rng.uniform(0.3, 2.0, 6), rng.uniform(-PI, PI, 6)
    rt[0] = 1.0
    th_dot, rt_dot, lam = (as_np(v) for v in model.pure_shape_dynamics(theta, rt, alpha))
    tg = np.asarray(graph.targets)
    s = (np.sin(alpha) + np.sin(theta)) / rt
    c = np.cos(alpha) + np.cos(theta)
    np.testing.assert_allclose(th_dot, s - s[tg], atol=1e-14)
    np.testing.assert_allclose(rt_dot, rt * c[0] - c, atol=1e-14)
    assert lam.item() == pytest.approx(-c[0], abs=1e-14)
    assert rt_dot[0] == pytest.approx(0.0, abs=1e-14)


@pytest.mark.parametrize("spec", ["1>2,2>3,3>1,4>1", "1>2,2>3,3>1,4>1,5>4,6>2", "1>2,2>1,3>2,4>3"])
def test_numeric_similarity_helpers_match_the_casadi_model(spec):
    """The numpy twins used by the classifier against `CBModel.similarity_shape`."""
    from cbopt._shape_numeric import (
        similarity_features,
        similarity_lengths,
        similarity_shape_numeric,
    )
    from cbopt.models import GraphStructure, model_for

    graph = PursuitGraph.from_string(spec)
    structure, model = GraphStructure.of(graph), model_for(graph)
    rng = np.random.default_rng(3)
    alpha = rng.uniform(-math.pi, math.pi, graph.n)
    nf = structure.free.size
    w = rng.normal(size=(7, 2 * nf))
    rows = [model.similarity_shape(row.reshape(2, nf, order="F"), alpha) for row in w]
    theta_ref = np.array([np.asarray(r[0]).ravel() for r in rows])
    rt_ref = np.array([np.asarray(r[1]).ravel() for r in rows])
    theta, rt, v = similarity_shape_numeric(w, structure, alpha)
    cos_t, sin_t, rt2, v2 = similarity_features(w, structure, alpha)
    np.testing.assert_allclose(np.angle(np.exp(1j * (theta - theta_ref))), 0.0, atol=1e-12)
    np.testing.assert_allclose(rt, rt_ref, rtol=1e-12)
    np.testing.assert_allclose(similarity_lengths(w, structure), rt_ref, rtol=1e-12)
    np.testing.assert_allclose(rt2, rt_ref, rtol=1e-12)
    np.testing.assert_allclose(cos_t, np.cos(theta_ref), atol=1e-12)
    np.testing.assert_allclose(sin_t, np.sin(theta_ref), atol=1e-12)
    np.testing.assert_allclose(v2, v, atol=1e-15)
    np.testing.assert_allclose(np.abs(v), 1.0, atol=1e-12)
