"""Tests for cbopt.equilibria against the paper, corrected where it is wrong (docs: theory).

Reference values come from closed forms (corrected Prop 3.1, Prop 3.2, stations), from
computations written here independently of cbopt (cycle closure from theta, rho
and alpha; circle centres from the full state; a linear program for rectilinear
existence) and from full-state nonlinear simulation.

Conventions (cbopt's, see cbopt/models.py): agent i pursues target(i); theta_i is
the paper's theta_ji, rho_tilde_i = rho_i / rho_ref, the reference arc is the first
cycle agent's (agent 1's here).
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from scipy.optimize import linprog

from cbopt import cb_system, model_for, random_graph, simulate
from cbopt.equilibria import circling, equilibria, pure_shape, rectilinear

from _helpers import DELTA, FIG2, FIG2_GRAPH, angle_diff, hypothesis_settings, pure_shape_systems

PI = math.pi
SIM_RTOL = SIM_ATOL = 1e-12  # integrator tolerances of the acceptance runs
DRIFT_TOL = 1e-8  # allowed shape drift over t in [0, 5] at those tolerances
HYPO = hypothesis_settings(max_examples=25)


# ----------------------------------------------------------- independent helpers
def cycle_string(m: int) -> str:
    return ",".join(f"{i}>{i % m + 1}" for i in range(1, m + 1))


def existing(system):
    return [e for e in equilibria(system) if e.exists]


def pure_shape_taus(eqs):
    """tau of the existing pure-shape equilibria."""
    return [float(e.tau) for e in eqs if e.kind == "pure_shape" and e.exists]


def same_mod_pi(taus_a, taus_b, tol=1e-9) -> bool:
    """Equal as multisets of angles mod pi."""
    rest = list(taus_b)
    for t in taus_a:
        hit = [k for k, u in enumerate(rest) if close_mod(t, u, PI, tol)]
        if not hit:
            return False
        rest.pop(hit[0])
    return not rest


def close_mod(a: float, b: float, period: float, tol: float = 1e-9) -> bool:
    d = np.mod(a - b + period / 2, period) - period / 2
    return abs(d) < tol


def polygon_closure(system, theta, rho):
    """Cycle closure residuals computed from theta, rho and alpha only.

    On the CB manifold agent i's heading is phi_i = phi_j + theta_i + pi - alpha_i
    (j = target(i)): theta_i is measured from x_j to the line of sight j->i, and x_i
    is the line of sight i->j turned by -alpha_i. Going once round the cycle gives
    the rotation residual; the arc vectors rho_i exp(j (phi_i + alpha_i)) must sum
    to zero (position closure).
    """
    g = system.graph
    cyc = g.components[0].cycle
    alpha = np.asarray(system.alpha, dtype=float)
    phi = {cyc[0]: 0.0}
    for i in reversed(cyc[1:]):  # target of cyc[k] is cyc[k + 1]; cyc[-1] -> cyc[0]
        j = g.targets[i]
        phi[i] = phi[j] + theta[i] + PI - alpha[i]
    i0 = cyc[0]
    rotation = angle_diff(phi[g.targets[i0]] + theta[i0] + PI - alpha[i0], phi[i0])
    position = sum(rho[i] * np.exp(1j * (phi[i] + alpha[i])) for i in cyc)
    return float(abs(rotation)), complex(position)


def max_gap(alpha_cycle) -> float:
    ang = np.sort(np.mod(np.asarray(alpha_cycle, dtype=float), 2 * PI))
    return float(np.max(np.diff(np.concatenate([ang, [ang[0] + 2 * PI]]))))


def lp_closes(alpha_cycle) -> bool:
    """Independent rectilinear test: some rho >= 1 (scale-free) with sum rho e^{j alpha} = 0."""
    a = np.asarray(alpha_cycle, dtype=float)
    res = linprog(
        np.zeros(a.size),
        A_eq=np.vstack([np.cos(a), np.sin(a)]),
        b_eq=np.zeros(2),
        bounds=[(1.0, None)] * a.size,
        method="highs",
    )
    return res.status == 0


def simulation_scale(eq) -> float:
    """Reference length of the acceptance runs (t in [0, 5]).

    At rho_ref = 5 the run spans about one unit of rescaled time tau, and a
    contracting spiral (lambda' < 0) keeps rho_ref >= scale/2 up to t = 5. The horizon
    in tau is what ties the drift bound to the integrator tolerance: round-off grows
    like exp(Re(lambda) tau) at an unstable equilibrium (random cases reach
    Re(lambda) ~ 4), so at rho_ref = 1 (tau = 5) a correct but unstable equilibrium
    drifts by ~1e-7 from 1e-12 tolerances.
    """
    return max(5.0, 10.0 * max(0.0, -eq.lambda_dot))


def assert_stays_at_equilibrium(eq, t_final=5.0):
    """Full-state simulation from eq.full_state(): shape drift < DRIFT_TOL (ACCEPTANCE)."""
    system = eq.system
    x0 = eq.full_state(scale=simulation_scale(eq))
    traj = simulate(system, x0, np.linspace(0.0, t_final, 51), rtol=SIM_RTOL, atol=SIM_ATOL)
    assert traj.status == "success", traj.message
    ref = system.graph.components[0].reference
    d_theta = np.max(np.abs(angle_diff(traj.theta, eq.theta)))
    d_rho = np.max(np.abs(traj.rho / traj.rho[:, [ref]] - eq.rho_tilde))
    d_kappa = np.max(np.abs(angle_diff(traj.kappa, system.alpha)))
    assert d_theta < DRIFT_TOL, f"{eq.kind} k={eq.k}: theta drift {d_theta:.3g}"
    assert d_rho < DRIFT_TOL, f"{eq.kind} k={eq.k}: rho_tilde drift {d_rho:.3g}"
    assert d_kappa < DRIFT_TOL, f"{eq.kind} k={eq.k}: left the CB manifold by {d_kappa:.3g}"
    return traj


# ------------------------------------------------------------- generators
@st.composite
def rectilinear_systems(draw):
    """A random graph whose cycle bearings close with all headings equal."""
    m = draw(st.integers(2, 5))
    n = m + draw(st.integers(0, 3))
    seed = draw(st.integers(0, 2**32 - 1))
    graph = random_graph(n, m, np.random.default_rng(seed), max_tier=3)
    angle = st.floats(-PI, PI)
    if m == 2 or draw(st.booleans()):  # collinear, both directions present
        base = draw(angle)
        flips = draw(st.lists(st.booleans(), min_size=m, max_size=m))
        assume(any(flips) and not all(flips))
        cyc = [base + PI * f for f in flips]
    else:
        cyc = draw(st.lists(angle, min_size=m, max_size=m))
        assume(max_gap(cyc) < PI - DELTA)
    branch = draw(st.lists(angle, min_size=n - m, max_size=n - m))
    return cb_system(graph, cyc + branch)


def matching_pure_shape(system, tau):
    """The existing pure-shape equilibria whose tau equals `tau` mod pi."""
    return [
        e
        for e in equilibria(system)
        if e.kind == "pure_shape" and e.exists and close_mod(e.tau, tau, PI, 1e-9)
    ]


# ================================================================ Fig 2
def kinds(system):
    return {(e.kind, e.k) for e in existing(system)}


def test_fig2a_rectilinear_only_collinear_1_2_1():
    s = cb_system(FIG2_GRAPH, FIG2["a"])
    assert kinds(s) == {("rectilinear", None)}
    eq = rectilinear(s)
    assert eq.details["collinear"] is True
    # collinear family rho_2 = rho_1 + rho_3; the representative is 1 : 2 : 1
    np.testing.assert_allclose(eq.rho_tilde[:3], [1.0, 2.0, 1.0], rtol=1e-12)
    # theta = pi + alpha for every arc, the branch included (all headings aligned)
    np.testing.assert_allclose(angle_diff(eq.theta, np.add(FIG2["a"], PI)), 0.0, atol=1e-12)
    x = eq.full_state().reshape(-1, 3)
    np.testing.assert_allclose(angle_diff(x[:, 2], x[0, 2]), 0.0, atol=1e-12)
    # cone: one cycle ratio (collinear) plus the branch distance are free
    assert eq.details["cycle_continuum_dim"] == 1
    assert eq.details["continuum_dim"] == 2
    # the absent ones say why, naming agent 2 (sin(4 pi/3) < 0)
    for e in equilibria(s):
        if e.kind == "circling":
            assert not e.exists and "agent 2" in e.reason


def test_fig2b_circling_k1_agent4_lags_60_degrees():
    s = cb_system(FIG2_GRAPH, FIG2["b"])
    eq = circling(s)
    assert eq.exists and eq.k == 1 and eq.tau == 0.0 and eq.lambda_dot == 0.0
    alpha = np.asarray(FIG2["b"])
    np.testing.assert_allclose(angle_diff(eq.theta, PI - alpha), 0.0, atol=1e-12)
    np.testing.assert_allclose(eq.rho_tilde, np.sin(alpha) / np.sin(alpha[0]), rtol=1e-12)
    st4 = eq.stations[4]
    assert math.degrees(st4.lag) == pytest.approx(60.0, abs=1e-9)
    assert math.degrees(st4.lag_ref) == pytest.approx(60.0, abs=1e-9)
    assert eq.details["radius_tilde"] == pytest.approx(1 / (2 * math.sin(PI / 3)))
    # the alphas sum to pi, not 0 (corrected Prop 3.1(2)): no rectilinear, plus a
    # contracting k = 2 spiral (tau = -pi/3, lambda' = 2 sin(tau) sin(alpha_1 - tau))
    assert not rectilinear(s).exists and "half-plane" in rectilinear(s).reason
    assert kinds(s) == {("circling", 1), ("pure_shape", 1), ("pure_shape", 2)}
    assert pure_shape(s, 1).details["same_as_circling"]
    spiral = pure_shape(s, 2)
    assert spiral.tau == pytest.approx(-PI / 3, abs=1e-12)
    assert spiral.lambda_dot == pytest.approx(-1.5, abs=1e-12)


def test_fig2c_expanding_spiral_and_circling_k2():
    s = cb_system(FIG2_GRAPH, FIG2["c"])
    assert kinds(s) == {("circling", 2), ("pure_shape", 1), ("pure_shape", 2)}
    spiral = pure_shape(s, 1)
    assert spiral.tau == pytest.approx(PI / 3, abs=1e-12)
    assert spiral.lambda_dot == pytest.approx(1.5, abs=1e-12)
    assert not spiral.details["same_as_circling"]
    alpha = np.asarray(FIG2["c"])
    tau = PI / 3
    np.testing.assert_allclose(angle_diff(spiral.theta, PI - alpha + 2 * tau), 0.0, atol=1e-12)
    np.testing.assert_allclose(
        spiral.rho_tilde, np.sin(alpha - tau) / np.sin(alpha[0] - tau), rtol=1e-12
    )
    assert pure_shape(s, 2).details["same_as_circling"]
    # lambda' = d rho_12 / dt in real time (Prop 3.2): measure it
    traj = simulate(s, spiral.full_state(), np.linspace(0, 4, 9), rtol=1e-12, atol=1e-12)
    slope = np.diff(traj.rho[:, 0]) / np.diff(traj.time)
    np.testing.assert_allclose(slope, 1.5, atol=1e-9)


def test_fig2d_agent4_lags_180_degrees():
    s = cb_system(FIG2_GRAPH, FIG2["d"])
    eq = circling(s)
    assert eq.exists and eq.k == 1
    assert math.degrees(eq.stations[4].lag) == pytest.approx(180.0, abs=1e-9)
    assert math.degrees(eq.stations[4].lag_ref) == pytest.approx(180.0, abs=1e-9)
    assert not rectilinear(s).exists


def test_fig2c_branch_minus_pi_over_5_has_no_branch_equilibrium():
    alpha = (*FIG2["c"][:3], -PI / 5)
    s = cb_system(FIG2_GRAPH, alpha)
    assert existing(s) == []
    ps1 = pure_shape(s, 1)
    assert not ps1.exists
    assert ps1.tau == pytest.approx(PI / 3)
    assert "agent 4" in ps1.reason
    assert "agent 4" in circling(s).reason
    assert "agent 4" in pure_shape(s, 2).reason
    # the cycle by itself still has them: it is the branch that fails
    cyc = cb_system("1>2,2>3,3>1", alpha[:3])
    assert {(e.kind, e.k) for e in existing(cyc)} == {
        ("circling", 2),
        ("pure_shape", 1),
        ("pure_shape", 2),
    }
    with pytest.raises(ValueError, match="agent 4"):
        ps1.full_state()


# ===================================================== ACCEPTANCE: simulation
@pytest.mark.parametrize("fig", sorted(FIG2))
def test_fig2_every_existing_equilibrium_is_confirmed_by_simulation(fig):
    s = cb_system(FIG2_GRAPH, FIG2[fig])
    eqs = existing(s)
    assert eqs
    for eq in eqs:
        assert_stays_at_equilibrium(eq)


def test_drift_check_has_teeth():
    """A branch distance off by 1e-6 (the branch is free of closure) is caught."""
    eq = circling(cb_system(FIG2_GRAPH, FIG2["b"]))
    rt = eq.rho_tilde.copy()
    rt[3] *= 1 + 1e-6
    with pytest.raises(AssertionError, match="drift"):
        assert_stays_at_equilibrium(dataclasses.replace(eq, rho_tilde=rt))


@HYPO
@given(pure_shape_systems())
def test_random_pure_shape_equilibrium_confirmed_by_simulation(case):
    system, tau, _, _ = case
    found = matching_pure_shape(system, tau)
    assert len(found) == 1, [(e.kind, e.k, e.tau, e.reason) for e in equilibria(system)]
    eq = found[0]
    alpha = np.asarray(system.alpha)
    a1 = alpha[0]
    np.testing.assert_allclose(angle_diff(eq.theta, PI - alpha + 2 * tau), 0.0, atol=1e-9)
    np.testing.assert_allclose(
        eq.rho_tilde, np.sin(alpha - tau) / np.sin(a1 - tau), rtol=1e-9, atol=1e-12
    )
    assert eq.lambda_dot == pytest.approx(2 * math.sin(tau) * math.sin(a1 - tau), abs=1e-9)
    assert_stays_at_equilibrium(eq)


@HYPO
@given(pure_shape_systems(circling_only=True))
def test_random_circling_equilibrium_confirmed_by_simulation(case):
    system, _, sign, big_k = case
    eq = circling(system)
    assert eq.exists, eq.reason
    assert eq.k == big_k
    assert eq.details["sense"] == ("ccw" if sign > 0 else "cw")
    traj = assert_stays_at_equilibrium(eq)
    # every agent turns at u = 2 sin(alpha_ref) / rho_ref (corrected Prop 3.1(2))
    u_expected = 2 * math.sin(system.alpha[0]) / traj.rho[:, [0]]
    np.testing.assert_allclose(
        traj.controls, np.broadcast_to(u_expected, traj.controls.shape), atol=1e-9
    )


@HYPO
@given(rectilinear_systems())
def test_random_rectilinear_equilibrium_confirmed_by_simulation(system):
    eq = rectilinear(system)
    assert eq.exists, eq.reason
    m = len(system.graph.components[0].cycle)
    alpha = np.asarray(system.alpha)
    np.testing.assert_allclose(angle_diff(eq.theta, PI + alpha), 0.0, atol=1e-12)
    cyc = list(system.graph.components[0].cycle)
    assert np.all(eq.rho_tilde > 0)
    assert abs(np.sum(eq.rho_tilde[cyc] * np.exp(1j * alpha[cyc]))) < 1e-9
    rank = 1 if eq.details["collinear"] else 2
    assert eq.details["cycle_continuum_dim"] == m - rank - 1
    traj = assert_stays_at_equilibrium(eq)
    heading = traj.states[:, :, 2]
    np.testing.assert_allclose(angle_diff(heading, heading[:, [0]]), 0.0, atol=1e-9)


# ================================================================ closure
@HYPO
@given(st.one_of(pure_shape_systems(), pure_shape_systems(circling_only=True)))
def test_circling_and_pure_shape_values_close_the_cycle(case):
    system, tau, _, _ = case
    eqs = matching_pure_shape(system, tau)
    if tau == 0.0:
        eqs.append(circling(system))
    for eq in eqs:
        assert eq.exists, eq.reason
        eq.full_state()  # does not raise: cbopt's own closure check passes
        rot, pos = polygon_closure(system, eq.theta, eq.rho_tilde)
        assert rot < 1e-9
        assert abs(pos) < 1e-9
        # and the check has teeth: a wrong side length does not close
        bad = eq.rho_tilde.copy()
        bad[system.graph.components[0].cycle[-1]] *= 1.01
        assert abs(polygon_closure(system, eq.theta, bad)[1]) > 1e-4


@pytest.mark.parametrize("fig", sorted(FIG2))
def test_fig2_equilibria_close_the_cycle(fig):
    s = cb_system(FIG2_GRAPH, FIG2[fig])
    for eq in existing(s):
        rot, pos = polygon_closure(s, eq.theta, eq.rho_tilde)
        assert rot < 1e-12 and abs(pos) < 1e-12, (eq.kind, eq.k)


# ================================================= rectilinear existence (LP)
def test_rectilinear_gap_rule_matches_linear_program_on_2000_cycles():
    rng = np.random.default_rng(20240611)
    mismatches, errors, tested = [], [], 0
    while tested < 2000:
        m = int(rng.integers(2, 7))
        alpha = rng.uniform(-PI, PI, m)
        if abs(max_gap(alpha) - PI) < 1e-6:
            continue  # too close to the rule's threshold to call
        tested += 1
        expected = lp_closes(alpha)
        try:
            eq = rectilinear(cb_system(cycle_string(m), list(alpha)))
        except Exception as exc:  # a crash is a mismatch too
            errors.append((alpha.tolist(), f"{type(exc).__name__}: {exc}"))
            continue
        if eq.exists != expected:
            mismatches.append((alpha.tolist(), expected, eq.exists))
        elif eq.exists:
            rt = eq.rho_tilde
            if rt.min() <= 0 or abs(np.sum(rt * np.exp(1j * alpha))) > 1e-9:
                mismatches.append((alpha.tolist(), "bad closure lengths", rt.tolist()))
    assert not mismatches, mismatches[:5]
    assert not errors, f"{len(errors)} of {tested} cycles raised, e.g. {errors[:3]}"


def test_rectilinear_near_half_plane_cycle_does_not_crash():
    """Regression (found at commit ad4bbb9): the gap rule holds (largest gap 179.9 deg)
    but the max-min iteration of `_closure_lengths` could not reach the positive cone
    point (it needs rho ratios of about 1 : 615, below its 0.1/m floor) and raised
    RuntimeError("no positive closure lengths found") instead of returning it."""
    alpha = [-1.14, 3.03, -0.72, 2.42]
    assert max_gap(alpha) < PI
    assert lp_closes(alpha)
    eq = rectilinear(cb_system("1>2,2>3,3>4,4>1", alpha))
    assert eq.exists
    assert np.all(eq.rho_tilde > 0)
    assert abs(np.sum(eq.rho_tilde * np.exp(1j * np.asarray(alpha)))) < 1e-9
    eq.full_state()  # closes to cbopt's own tolerance too


def test_rectilinear_gap_rule_matches_linear_program_near_the_threshold():
    """Cycles whose largest gap is pi - eps, eps in [1e-5, 1e-2] (outside the skip zone).

    Uniform sampling hits such skewed cones rarely (about 1 in 1000 cycles raised in
    20,000 uniform draws); here they are the point.
    """
    rng = np.random.default_rng(11)
    errors, mismatches = [], []
    for _ in range(20):
        m = int(rng.integers(3, 7))
        eps = 10 ** rng.uniform(-5, -2)
        inner = np.sort(rng.uniform(0.0, PI + eps, m - 2))
        alpha = rng.permutation(rng.uniform(-PI, PI) + np.concatenate([[0.0], inner, [PI + eps]]))
        expected = lp_closes(alpha)
        try:
            eq = rectilinear(cb_system(cycle_string(m), list(alpha)))
        except Exception as exc:
            errors.append((alpha.tolist(), f"{type(exc).__name__}: {exc}"))
            continue
        if eq.exists != expected:
            mismatches.append((alpha.tolist(), expected))
        elif eq.exists:
            rt = eq.rho_tilde
            residual = abs(np.sum(rt * np.exp(1j * alpha))) / rt.max()
            if rt.min() <= 0 or residual > 1e-9:
                mismatches.append((alpha.tolist(), "bad closure lengths", rt.tolist()))
    assert not mismatches, mismatches[:3]
    assert not errors, f"{len(errors)} of 20 near-threshold cycles raised, e.g. {errors[0]}"


@pytest.mark.parametrize(
    ("alpha", "exists"),
    [
        ((0.3, 0.3 + PI), True),  # 2-cycle, opposite: collinear, both directions
        ((0.3, 0.3 + PI, 0.3), True),  # Fig 2a type
        ((0.3, 0.3 + PI, 0.3 + PI, 0.3), True),
        ((0.3, 0.3, 0.3), False),  # collinear, one direction only
        ((0.0, PI / 2, PI), False),  # gap exactly pi, not collinear
        ((0.0, 2 * PI / 3, 4 * PI / 3), True),  # equilateral
        ((0.0, 0.1, 0.2), False),
    ],
)
def test_rectilinear_boundary_cases(alpha, exists):
    m = len(alpha)
    assert rectilinear(cb_system(cycle_string(m), list(alpha))).exists is exists
    assert lp_closes(alpha) is exists


# ======================================================== circling stations
def circle_centres(eq, scale=1.0):
    """Centres r_i + R sign x_i^perp from the full state, R = rho_ref/(2|sin alpha_ref|)."""
    system = eq.system
    x = eq.full_state(scale=scale, frame=(0.3, -0.7, 1.1)).reshape(-1, 3)
    s_ref = math.sin(system.alpha[system.graph.components[0].reference])
    radius = scale / (2 * abs(s_ref))
    r = x[:, 0] + 1j * x[:, 1]
    x_perp = 1j * np.exp(1j * x[:, 2])
    return r + radius * np.sign(s_ref) * x_perp, r, radius


def check_circling_stations(eq):
    system = eq.system
    g = system.graph
    centres, r, radius = circle_centres(eq, scale=2.0)
    c = centres[0]
    np.testing.assert_allclose(np.abs(centres - c), 0.0, atol=1e-9)
    np.testing.assert_allclose(np.abs(r - c), radius, rtol=1e-9)
    psi = np.angle(r - c)
    alpha = np.asarray(system.alpha)
    sense = 1.0 if math.sin(alpha[g.components[0].reference]) > 0 else -1.0
    ref = g.components[0].reference
    for i, lab in enumerate(g.labels):
        j = g.targets[i]
        # psi_i = psi_target - 2 alpha_i (station: lag 2 |alpha_i|)
        assert abs(angle_diff(psi[i], psi[j] - 2 * alpha[i])) < 1e-9, lab
        st_i = eq.stations[lab]
        assert st_i.lag == pytest.approx(2 * abs(angle_diff(alpha[i], 0.0)), abs=1e-9)
        assert 0.0 <= st_i.lag < 2 * PI
        # lags along chains add ...
        behind = 0.0 if i == ref else eq.stations[g.label(j)].lag_ref
        if i != ref:
            assert close_mod(st_i.lag_ref, st_i.lag + behind, 2 * PI), lab
        # ... and the sum is the geometric lag behind the reference agent
        assert abs(angle_diff(psi[ref] - sense * st_i.lag_ref, psi[i])) < 1e-9, lab


def test_prop41_graph_circling_stations():
    a1, a3 = 1.1, 0.45
    s = cb_system("1>2,2>1,3>1", (a1, PI - a1, a3))
    eq = circling(s)
    assert eq.exists and eq.k == 1
    check_circling_stations(eq)
    assert eq.stations[3].lag == pytest.approx(2 * a3)
    assert eq.stations[2].lag == pytest.approx(2 * (PI - a1))
    # the 2-cycle's lags make one full turn (k = 1)
    assert eq.stations[1].lag + eq.stations[2].lag == pytest.approx(2 * PI)


@pytest.mark.parametrize("fig", ["b", "c", "d"])
def test_fig2_circling_stations(fig):
    check_circling_stations(circling(cb_system(FIG2_GRAPH, FIG2[fig])))


@HYPO
@given(pure_shape_systems(circling_only=True))
def test_random_circling_stations_on_one_circle(case):
    system, _, _, big_k = case
    eq = circling(system)
    check_circling_stations(eq)
    cyc = system.graph.components[0].cycle
    # the cycle's lags sum to k full turns (k = winding number)
    total = sum(eq.stations[system.graph.label(i)].lag for i in cyc)
    assert total == pytest.approx(2 * PI * big_k, abs=1e-9)


def test_chain_lags_add_two_links_of_0_4_pi():
    """Lags add along chains: two links of 0.4 pi hold an agent 1.6 pi behind agent 1."""
    s = cb_system("1>2,2>1,3>1,4>3", (PI / 3, 2 * PI / 3, 0.4 * PI, 0.4 * PI))
    eq = circling(s)
    assert eq.stations[4].lag_ref == pytest.approx(1.6 * PI, abs=1e-12)
    check_circling_stations(eq)


# ============================================================ invariance of k
@HYPO
@given(
    st.one_of(pure_shape_systems(), pure_shape_systems(circling_only=True)),
    st.data(),
)
def test_shifting_alphas_by_2pi_keeps_the_equilibria(case, data):
    system, _, _, _ = case
    n = system.n
    shifts = data.draw(st.lists(st.integers(-2, 2), min_size=n, max_size=n))
    shifted = cb_system(
        system.graph, [a + 2 * PI * s for a, s in zip(system.alpha, shifts, strict=True)]
    )
    before, after = existing(system), existing(shifted)
    assert same_mod_pi(pure_shape_taus(before), pure_shape_taus(after))
    assert {e.kind for e in before} == {e.kind for e in after}
    for e in before:
        if e.kind != "pure_shape":
            continue
        (twin,) = [f for f in after if f.kind == "pure_shape" and close_mod(f.tau, e.tau, PI)]
        np.testing.assert_allclose(angle_diff(twin.theta, e.theta), 0.0, atol=1e-9)
        np.testing.assert_allclose(twin.rho_tilde, e.rho_tilde, rtol=1e-9)
        assert twin.lambda_dot == pytest.approx(e.lambda_dot, abs=1e-9)


def test_expected_tau_set_from_the_sign_rule():
    """The set of existing tau (mod pi) equals the sign rule of Prop 3.2 evaluated here.

    tau_k = (sum_cycle alpha - k pi)/m exists iff every sin(alpha_i - tau_k), cycle and
    branches, has one sign.
    """
    rng = np.random.default_rng(7)
    circling_count = 0
    for _ in range(300):
        m = int(rng.integers(2, 5))
        n = m + int(rng.integers(0, 3))
        alpha = rng.uniform(-3 * PI, 3 * PI, n)  # any representation
        if rng.random() < 0.5:  # make the cycle sum a multiple of pi: tau = 0 is a candidate
            total = alpha[:m].sum()
            alpha[m - 1] += round(total / PI) * PI - total
        graph = random_graph(n, m, rng, max_tier=3)
        system = cb_system(graph, list(alpha))
        expected = []
        for k in range(m):
            tau = (alpha[:m].sum() - k * PI) / m
            s = np.sin(alpha - tau)
            if np.min(np.abs(s)) < 1e-6:
                break  # degenerate, skip this sample
            if np.all(s > 0) or np.all(s < 0):
                expected.append(float(tau))
        else:
            got = pure_shape_taus(equilibria(system))
            assert same_mod_pi(got, expected), (alpha, got, expected)
            # circling exists iff one of them is tau = 0 (mod pi)
            has_zero = any(close_mod(t, 0.0, PI, 1e-9) for t in expected)
            assert circling(system).exists is has_zero
            circling_count += has_zero
    assert circling_count > 10  # the circling branch of the rule was exercised


def test_model_vanishes_at_pure_shape_equilibria():
    """cbopt's own pure-shape model (eqs 12-16) is zero at the reported values."""
    for fig in ("b", "c", "d"):
        s = cb_system(FIG2_GRAPH, FIG2[fig])
        model = model_for(s.graph)
        for eq in existing(s):
            if eq.kind == "rectilinear":
                continue
            th_dot, rt_dot, lam = model.pure_shape_dynamics(eq.theta, eq.rho_tilde, s.alpha)
            assert np.max(np.abs(np.asarray(th_dot))) < 1e-12
            assert np.max(np.abs(np.asarray(rt_dot))) < 1e-12
            assert float(lam) == pytest.approx(eq.lambda_dot, abs=1e-12)
