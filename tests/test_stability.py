"""Tests for cbopt.stability against the paper, corrected where it is wrong (docs: theory).

References, best first: the paper's Prop 4.1 and the general branch block
(closed forms); a sympy Jacobian of the paper's eqs 13-14; central finite
differences of the similarity-coordinate dynamics, both cbopt's and an
independent numpy implementation written here; nonlinear full-state simulation.

All eigenvalues are in rescaled time tau (d tau = dt / rho_ref).
"""

import dataclasses
import math

import numpy as np
import pytest
import sympy as sp
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from scipy.optimize import linear_sum_assignment

from cbopt import cb_system, model_for, on_manifold, random_graph, simulate
from cbopt.equilibria import circling, equilibria, pure_shape, rectilinear
from cbopt.stability import stability

from _helpers import DELTA, FIG2, FIG2_GRAPH, angle_diff, hypothesis_settings, pure_shape_systems

PI = math.pi
PROP41 = "1>2,2>1,3>1"
PITFALL = (-0.4631, 1.6642, -0.8383)  # docs: theory, 'The unconstrained-closure pitfall'
JAC_TOL = 1e-9  # AD Jacobians vs closed forms: round-off only
FD_STEP, FD_TOL = 1e-6, 1e-6  # central differences: O(h^2) truncation, O(eps/h) round-off
MARGINAL = 0.02  # |max real| below this is near-marginal in the simulation acceptance
HYPO = hypothesis_settings(max_examples=40)


# ----------------------------------------------------------- helpers
def same_spectrum(a, b, tol, cluster=1e-3):
    """Two eigenvalue lists agree to `tol` under the best one-to-one matching.

    Eigenvalues of `a` closer than `cluster` to each other (a near-double root,
    e.g. a Jordan block at a symmetric formation) are compared by their mean,
    which is well conditioned; each of them individually moves like the square
    root of a perturbation of the matrix.
    """
    a, b = np.asarray(a, dtype=complex), np.asarray(b, dtype=complex)
    assert a.shape == b.shape, (a, b)
    if a.size == 0:
        return True
    cost = np.abs(a[:, None] - b[None, :])
    rows, cols = linear_sum_assignment(cost)
    b = b[cols[np.argsort(rows)]]
    if np.max(np.abs(a - b)) >= max(tol, cluster):
        return False
    near = np.abs(a[:, None] - a[None, :]) < cluster
    for i in range(a.size):  # compare the mean over each eigenvalue's cluster
        if abs(np.mean(a[near[i]]) - np.mean(b[near[i]])) >= tol:
            return False
    return True


def angles(lo=-PI, hi=PI):
    return st.floats(lo, hi, allow_nan=False, allow_infinity=False)


def paper_general_jacobian(theta13, rho31, a1, a2, a3):
    """The paper's eq. generalJacobian for 1<->2, 3 -> 1."""
    return np.array(
        [
            [math.cos(theta13) / rho31, -(math.sin(a3) + math.sin(theta13)) / rho31**2],
            [math.sin(theta13), math.cos(a1) + math.cos(a2)],
        ]
    )


def closed_form_branch_block(a_b, a_1, tau):
    """The general branch block (docs: theory), any branch agent at a pure-shape tau."""
    th = PI - a_b + 2 * tau
    rt = math.sin(a_b - tau) / math.sin(a_1 - tau)
    big_l = -2 * math.sin(tau) * math.sin(a_1 - tau)
    return np.array(
        [[math.cos(th) / rt, -(math.sin(a_b) + math.sin(th)) / rt**2], [math.sin(th), big_l]]
    )


def similarity_rhs_numpy(targets, ref, alpha, w_full):
    """Independent CB-manifold dynamics in similarity coordinates (numpy, complex).

    On the CB manifold x_i = e^{-j alpha_i} (z_j - z_i)/|z_j - z_i| (kappa_i = alpha_i).
    With w_i = (z_i - z_ref)/(z_t - z_ref), t = target(ref), and d tau = dt/|z_t - z_ref|:
    w_i' = v_i - v_ref - w_i (v_t - v_ref), v_i the velocity in the frame of the
    reference arc (same formula with w in place of z).
    """
    d = w_full[targets] - w_full
    v = np.exp(-1j * alpha) * d / np.abs(d)
    return v - v[ref] - w_full * (v[targets[ref]] - v[ref])


def independent_spectrum(eq, step=FD_STEP):
    """Eigenvalues from central differences of `similarity_rhs_numpy` at eq's full state."""
    system = eq.system
    g = system.graph
    targets = np.asarray(g.targets)
    ref = g.components[0].reference
    alpha = np.asarray(system.alpha, dtype=float)
    x = eq.full_state().reshape(-1, 3)
    z = x[:, 0] + 1j * x[:, 1]
    w = (z - z[ref]) / (z[targets[ref]] - z[ref])
    free = [i for i in range(g.n) if i not in (ref, targets[ref])]

    def f(vec):
        wf = w.copy()
        wf[free] = vec[0::2] + 1j * vec[1::2]
        out = similarity_rhs_numpy(targets, ref, alpha, wf)[free]
        return np.column_stack([out.real, out.imag]).reshape(-1)

    if not free:
        return np.zeros(0), np.zeros(0)
    w0 = np.column_stack([w[free].real, w[free].imag]).reshape(-1)
    assert np.max(np.abs(f(w0)), initial=0.0) < 1e-9  # it is an equilibrium of w' too
    jac = np.column_stack(
        [(f(w0 + step * e) - f(w0 - step * e)) / (2 * step) for e in np.eye(w0.size)]
    )
    cycle = [k for k, i in enumerate(free) if g.tier[i] == 0]
    rows = [2 * k + d for k in cycle for d in (0, 1)]
    cyc = np.linalg.eigvals(jac[np.ix_(rows, rows)]) if rows else np.zeros(0)
    return np.linalg.eigvals(jac), cyc


def the_pure_shape(system, tau):
    (eq,) = [
        e
        for e in equilibria(system)
        if e.kind == "pure_shape" and e.exists and abs(math.sin(e.tau - tau)) < 1e-9
    ]
    return eq


# ====================================================== Prop 4.1 (3 agents)
@st.composite
def prop41_pure_shape_alphas(draw):
    a1, a2, a3 = draw(angles()), draw(angles()), draw(angles())
    beta = (a1 + a2) / 2
    assume(math.cos(a1 - beta) * math.cos(a3 - beta) > 0.05)
    assume(abs(math.cos(a1 - beta)) > 0.1)
    return a1, a2, a3


@HYPO
@given(prop41_pure_shape_alphas())
def test_prop41_branch_block_is_the_papers_jacobian(alphas):
    a1, a2, a3 = alphas
    s = cb_system(PROP41, alphas)
    assert not pure_shape(s, 0).exists  # for the 2-cycle only k = 1 is admissible
    eq = pure_shape(s, 1)
    assert eq.exists, eq.reason
    beta = (a1 + a2) / 2
    theta_star = a1 + a2 - a3  # eq. EQ_PURE_SHAPE_3AGENT
    rho_star = math.cos(a3 - beta) / math.cos(a1 - beta)
    assert abs(angle_diff(eq.theta[2], theta_star)) < 1e-12
    assert abs(angle_diff(eq.theta[0], a2)) < 1e-12  # theta_21 = alpha_2 (mutual pursuit)
    assert eq.rho_tilde[2] == pytest.approx(rho_star, rel=1e-12)
    rep = stability(eq)
    block = rep.agents[3].block
    expected = paper_general_jacobian(theta_star, rho_star, a1, a2, a3)
    np.testing.assert_allclose(block, expected, rtol=JAC_TOL, atol=JAC_TOL)
    # the paper's substituted form (Prop 4.1 proof)
    c1, c3 = math.cos(a1 - beta), math.cos(a3 - beta)
    printed = np.array(
        [
            [
                math.cos(2 * beta - a3) * c1 / c3,
                -(c1**2) * (math.sin(a3) + math.sin(2 * beta - a3)) / c3**2,
            ],
            [math.sin(2 * beta - a3), 2 * math.cos(beta) * c1],
        ]
    )
    np.testing.assert_allclose(block, printed, rtol=JAC_TOL, atol=JAC_TOL)
    assert np.linalg.det(block) == pytest.approx(2 * c1**2, rel=1e-9)
    indicator = 2 * math.cos(a1 + a2 - a3) + math.cos(a3)
    assume(abs(indicator) > 1e-6)
    assert np.sign(np.trace(block)) == np.sign(indicator)
    assert np.all(np.sign(rep.agents[3].eigenvalues_tau.real) == np.sign(indicator))
    assert rep.cycle_eigenvalues_tau.size == 0  # the 2-cycle has no shape of its own
    assert rep.verdict == ("stable" if indicator < 0 else "unstable")


@HYPO
@given(angles(DELTA, PI - DELTA), angles(DELTA, PI - DELTA), st.sampled_from([1.0, -1.0]))
def test_prop41a_circling_stable_iff_cos_alpha3_positive(u1, u3, sign):
    a1, a3 = sign * u1, sign * u3
    s = cb_system(PROP41, (a1, PI - a1 if sign > 0 else -PI - a1, a3))
    eq = circling(s)
    assert eq.exists, eq.reason
    assume(abs(math.cos(a3)) > 1e-6)
    rep = stability(eq)
    assert rep.verdict == ("stable" if math.cos(a3) > 0 else "unstable")
    # and the Prop 4.1(b) indicator reduces to -cos(alpha_3) on the circle
    a2 = s.alpha[1]
    assert 2 * math.cos(a1 + a2 - a3) + math.cos(a3) == pytest.approx(-math.cos(a3), abs=1e-12)


A1, A2, A3 = sp.symbols("a1 a2 a3", real=True)
BETA = (A1 + A2) / 2


def sympy_branch_model():
    """The paper's eqs 13-14 for the branch 3 -> 1 of the 2-cycle 1 <-> 2 (sympy).

    For mutual pursuit theta_21 (from x_2 to r_1 - r_2) is agent 2's own bearing to
    its target, alpha_2, on the CB manifold. Returns f, its Jacobian in
    (theta_13, rho_tilde_31), both at the paper's equilibrium EQ_PURE_SHAPE_3AGENT.
    """
    th, rt = sp.symbols("theta rho", real=True)
    th21 = A2
    f = sp.Matrix(
        [
            (sp.sin(A3) + sp.sin(th)) / rt - (sp.sin(A1) + sp.sin(th21)),
            rt * (sp.cos(A1) + sp.cos(th21)) - (sp.cos(A3) + sp.cos(th)),
        ]
    )
    jac = f.jacobian([th, rt])
    star = {th: A1 + A2 - A3, rt: sp.cos(A3 - BETA) / sp.cos(A1 - BETA)}
    return f.subs(star), jac.subs(star)


SYMPY_F_STAR, SYMPY_JAC_STAR = sympy_branch_model()
SYMPY_F = sp.lambdify((A1, A2, A3), SYMPY_F_STAR.tolist(), "math")
SYMPY_JAC = sp.lambdify((A1, A2, A3), SYMPY_JAC_STAR.tolist(), "math")
SYMPY_DET_GAP = sp.lambdify((A1, A2, A3), SYMPY_JAC_STAR.det() - 2 * sp.cos(A1 - BETA) ** 2, "math")


Z1, Z2, Z3 = sp.symbols("z1 z2 z3", positive=True)


def trig_zero(expr) -> bool:
    """Whether a trigonometric expression in a1, a2, a3 vanishes identically (exact).

    With z_k = exp(i a_k / 2) every sine and cosine of a half-integer combination
    of the angles is a Laurent polynomial in the z_k, so the expression is a
    rational function of them: it is identically zero iff its cancelled form is 0.
    Cheaper than sympy's trigonometric `simplify` and just as exact.
    """
    angles = {a: -2 * sp.I * sp.log(z) for a, z in ((A1, Z1), (A2, Z2), (A3, Z3))}
    rational = sp.expand_power_exp(sp.expand(expr.rewrite(sp.exp).subs(angles)))
    return sp.cancel(rational) == 0


def test_prop41_identities_hold_symbolically():
    """Prop 4.1: the equilibrium, det = 2 cos^2(a1 - beta) and the trace formula are exact."""
    assert all(trig_zero(e) for e in SYMPY_F_STAR)
    assert trig_zero(SYMPY_JAC_STAR.det() - 2 * sp.cos(A1 - BETA) ** 2)
    # trace = (cos(a1 - beta)/cos(a3 - beta)) (2 cos(a1 + a2 - a3) + cos a3)
    ratio_free = SYMPY_JAC_STAR.trace() * sp.cos(A3 - BETA) - sp.cos(A1 - BETA) * (
        2 * sp.cos(A1 + A2 - A3) + sp.cos(A3)
    )
    assert trig_zero(ratio_free)
    assert not trig_zero(SYMPY_JAC_STAR.det() - 2 * sp.cos(A1 - BETA))  # the check can fail


@HYPO
@given(prop41_pure_shape_alphas())
def test_prop41_branch_block_matches_sympy(alphas):
    np.testing.assert_allclose(np.array(SYMPY_F(*alphas), dtype=float), 0.0, atol=1e-12)
    assert abs(SYMPY_DET_GAP(*alphas)) < 1e-9
    rep = stability(pure_shape(cb_system(PROP41, alphas), 1))
    np.testing.assert_allclose(
        rep.agents[3].block, np.array(SYMPY_JAC(*alphas), dtype=float), rtol=JAC_TOL, atol=JAC_TOL
    )


# ======================================================= general branch block
@HYPO
@given(pure_shape_systems(min_branches=1))
def test_general_branch_block_on_random_graphs_with_chains(case):
    system, tau, _, _ = case
    eq = the_pure_shape(system, tau)
    rep = stability(eq)
    g = system.graph
    a_1 = system.alpha[0]
    branches = g.components[0].branch_order
    assert {g.label(b) for b in branches} == set(rep.agents)
    for b in branches:
        a_b = system.alpha[b]
        modes = rep.agents[g.label(b)]
        expected = closed_form_branch_block(a_b, a_1, tau)
        np.testing.assert_allclose(modes.block, expected, rtol=JAC_TOL, atol=JAC_TOL)
        assert np.linalg.det(modes.block) == pytest.approx(2 * math.sin(a_1 - tau) ** 2, rel=1e-9)
        trace = -(math.sin(a_1 - tau) / math.sin(a_b - tau)) * (
            2 * math.cos(a_b - 2 * tau) - math.cos(a_b)
        )
        assert np.trace(modes.block) == pytest.approx(trace, rel=1e-9, abs=1e-9)
        assert modes.neutral == 0
        assert modes.margin == pytest.approx(-np.max(modes.eigenvalues_tau.real), abs=1e-12)


@HYPO
@given(pure_shape_systems(circling_only=True, min_branches=1))
def test_general_branch_block_at_tau_zero_is_prop41a(case):
    system, _, _, _ = case
    rep = stability(circling(system))
    g = system.graph
    for b in g.components[0].branch_order:
        a_b = system.alpha[b]
        assume(abs(math.cos(a_b)) > 1e-6)
        modes = rep.agents[g.label(b)]
        # trace = -(sin a1 / sin a_b) cos a_b with sin a1 / sin a_b > 0
        assert bool(modes.margin > 0) == (math.cos(a_b) > 0)


def test_branch_block_reduces_to_prop41_at_the_2cycle_tau():
    a1, a2, a3 = 0.7, 2.9, 1.3
    beta = (a1 + a2) / 2
    tau = beta - PI / 2  # Prop 4.1 proof
    rho = math.cos(a3 - beta) / math.cos(a1 - beta)
    np.testing.assert_allclose(
        closed_form_branch_block(a3, a1, tau),
        paper_general_jacobian(a1 + a2 - a3, rho, a1, a2, a3),
        rtol=1e-12,
        atol=1e-12,
    )


# ======================================================== rectilinear remark
@HYPO
@given(angles(), angles(), st.floats(0.1, 10.0))
def test_prop41_rectilinear_remark(a1, a3, rho31):
    assume(abs(math.cos(a3)) > 1e-6)
    s = cb_system(PROP41, (a1, a1 + PI, a3))
    eq = rectilinear(s)
    assert eq.exists
    rt = eq.rho_tilde.copy()
    rt[2] = rho31  # the branch distance is free: any point of the continuum
    eq = dataclasses.replace(eq, rho_tilde=rt)
    rep = stability(eq)
    modes = rep.agents[3]
    expected = np.array([[-math.cos(a3) / rho31, 0.0], [-math.sin(a3), 0.0]])
    np.testing.assert_allclose(modes.block, expected, rtol=JAC_TOL, atol=JAC_TOL)
    assert same_spectrum(modes.eigenvalues_tau, [-math.cos(a3) / rho31, 0.0], 1e-9)
    assert modes.neutral == 1 and rep.neutral_modes == 1
    np.testing.assert_allclose(rep.neutral_eigenvalues, 0.0, atol=1e-12)
    assert modes.margin == pytest.approx(math.cos(a3) / rho31, rel=1e-9)
    assert rep.verdict == ("stable" if math.cos(a3) > 0 else "unstable")


def test_fig2a_collinear_rectilinear_transverse_eigenvalue():
    s = cb_system(FIG2_GRAPH, FIG2["a"])
    eq = rectilinear(s)
    rep = stability(eq)
    alpha = np.asarray(FIG2["a"][:3])
    transverse = -np.sum(np.cos(alpha) / eq.rho_tilde[:3])
    assert transverse == pytest.approx(-0.75, abs=1e-12)
    assert same_spectrum(rep.cycle_eigenvalues_tau, [0.0, -0.75], 1e-9)
    # neutral: one cycle ratio along the family and the branch distance
    assert rep.neutral_modes == 2
    assert same_spectrum(rep.agents[4].eigenvalues_tau, [-math.cos(PI / 6), 0.0], 1e-9)
    assert rep.verdict == "stable"
    assert rep.max_real == pytest.approx(-0.75, abs=1e-9)  # the cycle's transverse mode


@HYPO
@given(angles(), st.floats(0.1, 10.0))
def test_collinear_rectilinear_family_transverse_eigenvalue(a, r):
    """(a, a + pi, a) with rho = 1 : 1 + r : r (any point of the family)."""
    assume(abs(math.cos(a)) > 1e-3)
    s = cb_system("1>2,2>3,3>1", (a, a + PI, a))
    eq = rectilinear(s)
    rt = np.array([1.0, 1.0 + r, r])
    assert abs(np.sum(rt * np.exp(1j * np.asarray(s.alpha)))) < 1e-12
    rep = stability(dataclasses.replace(eq, rho_tilde=rt))
    transverse = -np.sum(np.cos(np.asarray(s.alpha)) / rt)
    assert same_spectrum(rep.cycle_eigenvalues_tau, [0.0, transverse], 1e-8)
    assert rep.neutral_modes == 1
    assert bool(transverse < 0) == (math.cos(a) > 0)
    assert rep.verdict == ("stable" if math.cos(a) > 0 else "unstable")


def test_equilateral_rectilinear_3cycle_is_a_saddle():
    eq = rectilinear(cb_system("1>2,2>3,3>1", (0.0, 2 * PI / 3, 4 * PI / 3)))
    rep = stability(eq)
    assert same_spectrum(rep.cycle_eigenvalues_tau, [math.sqrt(3) / 2, -math.sqrt(3) / 2], 1e-6)
    assert rep.neutral_modes == 0
    assert rep.verdict == "unstable"


@HYPO
@given(st.lists(angles(), min_size=3, max_size=4))
def test_noncollinear_rectilinear_cycles_are_saddles(alpha):
    """Observed on samples, not a theorem (not in the paper): every one is a saddle."""
    ang = np.sort(np.mod(alpha, 2 * PI))
    assume(np.max(np.diff(np.concatenate([ang, [ang[0] + 2 * PI]]))) < PI - DELTA)
    m = len(alpha)
    eq = rectilinear(cb_system(",".join(f"{i}>{i % m + 1}" for i in range(1, m + 1)), alpha))
    rep = stability(eq)
    assert rep.neutral_modes == m - 3  # free side-length ratios besides the scale
    np.testing.assert_allclose(rep.neutral_eigenvalues, 0.0, atol=1e-9)
    kept = sorted(rep.cycle_eigenvalues_tau, key=abs)[m - 3 :]
    assert len(kept) == 2 * (m - 2) - (m - 3)
    # a saddle: both stable and unstable directions
    assert max(ev.real for ev in kept) > 1e-6
    assert min(ev.real for ev in kept) < -1e-6
    assert rep.verdict == "unstable"


# ==================================================== periodic (alpha_n = pi/2)
@HYPO
@given(angles(DELTA, PI - DELTA), st.sampled_from([1.0, -1.0]))
def test_half_pi_branch_is_a_centre(u1, sign):
    a1 = sign * u1
    s = cb_system(PROP41, (a1, sign * PI - a1, sign * PI / 2))
    rep = stability(circling(s))
    expected = [1j * math.sqrt(2) * abs(math.sin(a1)), -1j * math.sqrt(2) * abs(math.sin(a1))]
    assert same_spectrum(rep.agents[3].eigenvalues_tau, expected, 1e-9)
    assert rep.verdict == "marginal"


def test_fig2d_branch_is_a_centre_and_the_verdict_marginal():
    rep = stability(circling(cb_system(FIG2_GRAPH, FIG2["d"])))
    w = math.sqrt(2) * math.sin(PI / 3)
    assert same_spectrum(rep.agents[4].eigenvalues_tau, [1j * w, -1j * w], 1e-9)
    assert np.all(rep.cycle_eigenvalues_tau.real < 0)
    assert rep.verdict == "marginal"


def test_half_pi_branch_conserves_E_in_simulation():
    """E = rho~ (1 + sin theta) - rho~^2 sin a1 is conserved.

    Small librations have the rescaled-time period 2 pi / (sqrt 2 sin a1).
    """
    a1 = PI / 3
    s = cb_system(PROP41, (a1, PI - a1, PI / 2))
    eq = circling(s)
    x = eq.full_state().reshape(-1, 3)
    x[2, :2] += 0.02 * eq.rho_tilde[2] * np.array([0.6, 0.8])
    x = on_manifold(s, x)  # stay on the CB manifold, where the reduced dynamics hold
    t = np.linspace(0.0, 60.0, 6001)  # rho_ref = 1: t = tau
    traj = simulate(s, x, t, rtol=1e-12, atol=1e-12)
    assert traj.status == "success"
    rt = traj.rho[:, 2] / traj.rho[:, 0]
    energy = rt * (1 + np.sin(traj.theta[:, 2])) - rt**2 * math.sin(a1)
    assert np.ptp(energy) < 1e-8
    # small libration: theta - pi/2 oscillates with period 2 pi / (sqrt 2 sin a1)
    dev = angle_diff(traj.theta[:, 2], PI / 2)
    ups = t[1:][(dev[:-1] < 0) & (dev[1:] >= 0)]
    period = np.mean(np.diff(ups))
    assert period == pytest.approx(2 * PI / (math.sqrt(2) * math.sin(a1)), rel=2e-3)


# ================================================== the unconstrained-closure pitfall
def test_pitfall_cycle_is_the_k1_spiral_with_unstable_unconstrained_transverse_modes():
    s = cb_system("1>2,2>3,3>1", PITFALL)
    found = [(e.kind, e.k) for e in equilibria(s) if e.exists]
    assert found == [("pure_shape", 1)]
    eq = pure_shape(s, 1)
    rep = stability(eq)
    assert same_spectrum(rep.cycle_eigenvalues_tau, [-0.34691, -1.72623], 1e-5)
    # the unconstrained (theta, rho_tilde) Jacobian has the physical eigenvalues
    # (the closure manifold is invariant) plus unstable transverse ones
    jac = np.asarray(model_for(s.graph).pure_shape_jacobian(eq.theta, eq.rho_tilde, s.alpha)[0])
    keep = [0, 1, 2, 4, 5]  # rho_tilde of the reference arc is 1 by definition
    unconstrained = np.linalg.eigvals(jac[np.ix_(keep, keep)])
    assert np.max(unconstrained.real) > 0.5
    for ev in rep.cycle_eigenvalues_tau:
        assert np.min(np.abs(unconstrained - ev)) < 1e-9
    # independent nonlinear check (CB-manifold positions, numpy + scipy, tau time):
    # the deviation from the spiral decays like exp(max_real * tau)
    targets = np.asarray(s.graph.targets)
    alpha = np.asarray(s.alpha)
    x = eq.full_state().reshape(-1, 3)
    z0 = x[:, 0] + 1j * x[:, 1]
    w_star = (z0[2] - z0[0]) / (z0[1] - z0[0])

    def rhs(_, y):
        z = y[:3] + 1j * y[3:]
        d = z[targets] - z
        v = np.exp(-1j * alpha) * d / np.abs(d) * abs(z[1] - z[0])
        return np.concatenate([v.real, v.imag])

    z = z0.copy()
    z[2] += 1e-3 * (1 + 1j)
    sol = solve_ivp(
        rhs, (0, 12), np.concatenate([z.real, z.imag]), rtol=1e-11, atol=1e-13, dense_output=True
    )
    devs = []
    for tau in (8.0, 12.0):
        y = sol.sol(tau)
        zz = y[:3] + 1j * y[3:]
        devs.append(abs((zz[2] - zz[0]) / (zz[1] - zz[0]) - w_star))
    rate = math.log(devs[1] / devs[0]) / 4.0
    assert rate == pytest.approx(rep.max_real, abs=5e-3)


def unconstrained_shape_rhs(targets, ref, alpha, theta, rho_tilde):
    """The paper's eqs 13-14 in (theta, rho_tilde) for every arc, closure ignored (numpy).

    Arc i is named by its pursuer; j = target(i):
    theta_i' = (sin a_i + sin theta_i)/rho~_i - (sin a_j + sin theta_j)/rho~_j,
    rho~_i' = rho~_i (cos a_ref + cos theta_ref) - (cos a_i + cos theta_i).
    """
    turn = (np.sin(alpha) + np.sin(theta)) / rho_tilde
    theta_dot = turn - turn[targets]
    closing = np.cos(alpha) + np.cos(theta)
    return theta_dot, rho_tilde * closing[ref] - closing


def unconstrained_spectrum(eq, step=FD_STEP):
    """Central differences of `unconstrained_shape_rhs` in (theta, rho~ but the reference's)."""
    g = eq.system.graph
    targets, ref = np.asarray(g.targets), g.components[0].reference
    alpha = np.asarray(eq.system.alpha, dtype=float)
    n = g.n
    keep = [i for i in range(n) if i != ref]

    def f(v):
        rt = np.ones(n)
        rt[keep] = v[n:]
        th_dot, rt_dot = unconstrained_shape_rhs(targets, ref, alpha, v[:n], rt)
        return np.concatenate([th_dot, rt_dot[keep]])

    v0 = np.concatenate([eq.theta, eq.rho_tilde[keep]])
    assert np.max(np.abs(f(v0))) < 1e-12  # an equilibrium of the unconstrained ODE too
    jac = np.column_stack(
        [(f(v0 + step * e) - f(v0 - step * e)) / (2 * step) for e in np.eye(v0.size)]
    )
    return np.linalg.eigvals(jac)


@pytest.mark.parametrize(
    ("graph", "physical", "transverse"),
    [
        # the pitfall's own graph: a 2-cycle with agent 3 pursuing agent 1
        (PROP41, [-0.43294 + 0.53323j, -0.43294 - 0.53323j], [0.80140 + 0.54892j]),
        # the same alphas on the 3-cycle: the pitfall is there too
        ("1>2,2>3,3>1", [-0.34691, -1.72623], [0.71430 + 0.53687j]),
    ],
    ids=["2-cycle+branch", "3-cycle"],
)
def test_pitfall_physical_eigenvalues_stable_unconstrained_unstable(graph, physical, transverse):
    """The pitfall: physical eigenvalues stable, unconstrained (closure dropped) ones not."""
    s = cb_system(graph, PITFALL)
    found = [e for e in equilibria(s) if e.exists]
    assert [(e.kind, e.k) for e in found] == [("pure_shape", 1)]
    rep = stability(found[0])
    assert same_spectrum(rep.eigenvalues_tau, physical, 1e-5)
    assert rep.verdict == "stable"
    # independent: finite differences of the unconstrained shape ODE (numpy, written here)
    free = unconstrained_spectrum(found[0])
    # the cycle's sum of theta is conserved (the angular closure line): one zero
    transverse = [transverse[0], np.conj(transverse[0])]
    assert same_spectrum(free, [*physical, *transverse, 0.0], 1e-5)
    for ev in rep.eigenvalues_tau:  # the physical modes are modes of the free ODE too
        assert np.min(np.abs(free - ev)) < FD_TOL
    # cbopt's own AD Jacobian of the unconstrained ODE agrees with the differences
    jac = np.asarray(
        model_for(s.graph).pure_shape_jacobian(found[0].theta, found[0].rho_tilde, s.alpha)[0]
    )
    keep = [i for i in range(2 * s.n) if i != s.n]  # rho~ of the reference arc is 1
    assert same_spectrum(np.linalg.eigvals(jac[np.ix_(keep, keep)]), free, FD_TOL)


def test_pitfall_unconstrained_integration_leaves_the_equilibrium():
    """Integrated unconstrained (numpy + scipy), a 1e-9 kick grows like exp(0.8014 tau)."""
    s = cb_system(PROP41, PITFALL)
    eq = pure_shape(s, 1)
    targets, alpha = np.asarray(s.graph.targets), np.asarray(s.alpha)
    # the physical modes are the branch block's (its closed form, written here)
    block = closed_form_branch_block(alpha[2], alpha[0], eq.tau)
    assert same_spectrum(np.linalg.eigvals(block), stability(eq).eigenvalues_tau, 1e-12)

    def rhs(_, y):
        rt = np.concatenate([[1.0], y[3:]])
        th_dot, rt_dot = unconstrained_shape_rhs(targets, 0, alpha, y[:3], rt)
        return np.concatenate([th_dot, rt_dot[1:]])

    y0 = np.concatenate([eq.theta, eq.rho_tilde[1:]])
    kick = 1e-9 * np.array([1.0, -2.0, 0.5, 1.0, 0.3])
    sol = solve_ivp(rhs, (0, 100), y0 + kick, rtol=1e-12, atol=1e-14, dense_output=True)
    assert sol.status == 0
    tau = np.linspace(2.0, 16.0, 61)  # still linear: the deviation stays below 1e-3
    dev = np.linalg.norm(sol.sol(tau) - y0[:, None], axis=0)
    assert dev.max() < 1e-3
    assert np.polyfit(tau, np.log(dev), 1)[0] == pytest.approx(0.8014, abs=0.03)
    assert np.max(np.abs(angle_diff(sol.y[0], y0[0]))) > 1.0  # theta_21 leaves 1.66 for good


# ====================================== eigenvalues independent of cbopt's Jacobian
def cbopt_fd_cycle_spectrum(eq, step=FD_STEP):
    """Central differences of cbopt's `similarity_dynamics` (not its AD Jacobian)."""
    system = eq.system
    g = system.graph
    model = model_for(g)
    w = np.asarray(model.similarity_from_full(eq.full_state()))
    free = list(model.structure.free)
    alpha = np.asarray(system.alpha)

    def f(vec):
        return np.asarray(
            model.similarity_dynamics(vec.reshape(w.shape, order="F"), alpha)[0]
        ).reshape(-1, order="F")

    w0 = w.reshape(-1, order="F")
    jac = np.column_stack(
        [(f(w0 + step * e) - f(w0 - step * e)) / (2 * step) for e in np.eye(w0.size)]
    )
    cycle = [k for k, i in enumerate(free) if g.tier[i] == 0]
    rows = [2 * k + d for k in cycle for d in (0, 1)]
    cyc = jac[np.ix_(rows, rows)]
    return np.linalg.eigvals(jac), (np.linalg.eigvals(cyc) if rows else np.zeros(0)), cyc


def fig2_and_pitfall_equilibria():
    out = []
    for fig, alpha in FIG2.items():
        for e in equilibria(cb_system(FIG2_GRAPH, alpha)):
            if e.exists:
                out.append(pytest.param(e, id=f"fig2{fig}-{e.kind}-{e.k}"))
    out.append(pytest.param(pure_shape(cb_system("1>2,2>3,3>1", PITFALL), 1), id="pitfall"))
    out.append(
        pytest.param(
            rectilinear(cb_system("1>2,2>3,3>1", (0.0, 2 * PI / 3, 4 * PI / 3))), id="equilateral"
        )
    )
    return out


@pytest.mark.parametrize("eq", fig2_and_pitfall_equilibria())
def test_cycle_eigenvalues_match_finite_differences(eq):
    rep = stability(eq)
    full_fd, cyc_fd, cyc_jac = cbopt_fd_cycle_spectrum(eq)
    np.testing.assert_allclose(rep.cycle_jacobian, cyc_jac, rtol=FD_TOL, atol=FD_TOL)
    assert same_spectrum(rep.cycle_eigenvalues_tau, cyc_fd, FD_TOL)
    full_ind, cyc_ind = independent_spectrum(eq)
    assert same_spectrum(rep.cycle_eigenvalues_tau, cyc_ind, FD_TOL)
    # the whole spectrum, branch blocks included, in other coordinates
    assert same_spectrum(rep.eigenvalues_tau, full_ind, FD_TOL)
    assert same_spectrum(rep.eigenvalues_tau, full_fd, FD_TOL)


@HYPO
@given(st.one_of(pure_shape_systems(), pure_shape_systems(circling_only=True)))
def test_random_spectra_match_independent_finite_differences(case):
    system, tau, _, _ = case
    eq = the_pure_shape(system, tau)
    rep = stability(eq)
    full_ind, cyc_ind = independent_spectrum(eq)
    scale = max(1.0, float(np.max(np.abs(rep.eigenvalues_tau), initial=0.0)))
    assert same_spectrum(rep.cycle_eigenvalues_tau, cyc_ind, FD_TOL * scale)
    assert same_spectrum(rep.eigenvalues_tau, full_ind, FD_TOL * scale)


# ================================== ACCEPTANCE: prediction vs nonlinear simulation
def simulate_branch(system, eq, b, rng, rate, rel=1e-2, chunk_tau=25.0, max_tau=400.0):
    """Perturb agent b's position by `rel` of its arc, simulate the full state, classify.

    Circling only: rho_ref stays 1, so t = tau. The run goes on in chunks until
    |rate| tau = 8 (or max_tau) and stops early once the deviation has grown 10x.
    Returns "converges", "leaves" or "undecided".
    """
    g = system.graph
    ref = g.components[0].reference
    x = eq.full_state().reshape(-1, 3)
    arc = np.linalg.norm(x[g.targets[b], :2] - x[b, :2])
    phase = rng.uniform(-PI, PI)
    x[b, :2] += rel * arc * np.array([math.cos(phase), math.sin(phase)])
    x = x.reshape(-1)

    def deviation(traj):
        rt = traj.rho[:, b] / traj.rho[:, ref]
        return np.abs(angle_diff(traj.theta[:, b], eq.theta[b])) + np.abs(
            rt / eq.rho_tilde[b] - 1.0
        )

    horizon = min(max_tau, 8.0 / abs(rate))
    tau, d0, tail = 0.0, None, []
    while tau < horizon - 1e-9:
        h = min(chunk_tau, horizon - tau)
        traj = simulate(system, x, np.linspace(0.0, h, 26), rtol=1e-10, atol=1e-10)
        d = deviation(traj)
        d0 = d[0] if d0 is None else d0
        if traj.status != "success" or d.max() > 10 * d0:
            return "leaves"
        # the cycle and the agents upstream of b must stay put
        held = upstream(g, b)
        assert np.max(np.abs(angle_diff(traj.theta[:, held], eq.theta[held]))) < 1e-6
        tail.append(d[1:])
        x, tau = traj.final_state, tau + h
    d = np.concatenate(tail)
    return "converges" if d[int(0.9 * d.size) :].max() < 0.1 * d0 else "undecided"


def upstream(g, b):
    """Agents b depends on: its chain up to the cycle, then the whole cycle."""
    out, j = [], g.targets[b]
    while g.tier[j] > 0:
        out.append(j)
        j = g.targets[j]
    return out + list(g.components[0].cycle)


def circling_cases(rng, count):
    """Prop 4.1(a) systems and random circling graphs with chains, one perturbed agent."""
    cases = []
    while len(cases) < count:
        if len(cases) % 2 == 0:  # Prop 4.1: 1 <-> 2 circling, 3 -> 1
            sign = rng.choice([-1.0, 1.0])
            a1 = sign * rng.uniform(DELTA, PI - DELTA)
            a3 = sign * rng.uniform(DELTA, PI - DELTA)
            system, b = cb_system(PROP41, (a1, sign * PI - a1, a3)), 2
        else:  # random circling graph, m = 2 or 3, chains to tier 3
            m = int(rng.integers(2, 4))
            n = m + int(rng.integers(1, 5))
            graph = random_graph(n, m, rng, max_tier=3)
            u = rng.uniform(DELTA, PI - DELTA, n)
            u[m - 1] = max(1, math.ceil(u[: m - 1].sum() / PI)) * PI - u[: m - 1].sum()
            if not DELTA <= u[m - 1] <= PI - DELTA:
                continue
            deepest = [i for i in range(n) if graph.tier[i] == max(graph.tier)]
            b = int(rng.choice(deepest))  # favour chain agents
            system = cb_system(graph, list(rng.choice([-1.0, 1.0]) * u))
        eq = circling(system)
        assert eq.exists, eq.reason
        rep = stability(eq)
        g = system.graph
        # the experiment needs the cycle and b's upstream chain to hold still
        if rep.cycle_eigenvalues_tau.size and rep.cycle_eigenvalues_tau.real.max() > -MARGINAL:
            continue
        if any(rep.agents[g.label(i)].margin < MARGINAL for i in upstream(g, b) if g.tier[i]):
            continue
        cases.append((system, eq, b, rep.agents[g.label(b)].margin))
    return cases


def test_acceptance_stability_predictions_agree_with_simulation():
    rng = np.random.default_rng(2024)
    agree, disagree, near_marginal = 0, [], []
    for system, eq, b, margin in circling_cases(rng, 200):
        if abs(margin) < MARGINAL:
            near_marginal.append((str(system.graph), system.alpha, b, margin))
            continue
        predicted = "converges" if margin > 0 else "leaves"
        outcome = simulate_branch(system, eq, b, rng, margin)
        if outcome == predicted:
            agree += 1
        else:
            disagree.append((str(system.graph), system.alpha, b, margin, outcome))
    decided = agree + len(disagree)
    print(f"agree {agree}/{decided}, near-marginal (excluded) {len(near_marginal)}")
    assert decided >= 150
    assert agree >= 0.95 * decided, disagree[:5]
