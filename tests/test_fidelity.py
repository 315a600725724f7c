"""Scientific fidelity: collinear cycles beyond 3 agents, tolerances, slow spirals, placement,
the careful collision path.

References are computed here: finite differences of an independent numpy model,
scipy runs, closed forms of the corrected propositions, both sides of each threshold.
"""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy.integrate import solve_ivp
from test_stability import independent_spectrum, same_spectrum, similarity_rhs_numpy

from cbopt import cb_system, manifold_state, simulate
from cbopt.bench.accuracy import AccuracyRow, accuracy_rows, write_accuracy
from cbopt.classify import classify
from cbopt.equilibria import ANGLE_TOL, circling, component_system, pure_shape, rectilinear
from cbopt.initial import state_from_shape
from cbopt.placement import place_agent
from cbopt.sampling import safe_steps
from cbopt.stability import stability

from _helpers import hypothesis_settings

PI = math.pi
FD_TOL = 1e-6  # central differences: O(h^2) truncation, O(eps/h) round-off


def cycle_graph(m: int) -> str:
    return ",".join(f"{i}>{i % m + 1}" for i in range(1, m + 1))


# ============================================ collinear rectilinear cycles, m = 4, 5
@st.composite
def collinear_cycles(draw):
    """(alpha, rho_tilde): bearings a or a + pi (both present), a point of the closure cone."""
    m = draw(st.integers(4, 5))
    a = draw(st.floats(-PI, PI))
    flips = draw(st.lists(st.booleans(), min_size=m, max_size=m).filter(lambda f: 0 < sum(f) < m))
    rho = np.array(draw(st.lists(st.floats(0.3, 3.0), min_size=m, max_size=m)))
    f = np.array(flips)
    rho[f] *= rho[~f].sum() / rho[f].sum()  # closure: sum rho_i exp(j alpha_i) = 0
    return tuple(a + PI * x for x in flips), rho / rho[0]


def transverse_trace(alpha, rho_tilde) -> float:
    """-sum_i cos(alpha_i)/rho_tilde_i: the 3-cycle's transverse eigenvalue."""
    return float(-np.sum(np.cos(alpha) / rho_tilde))


@hypothesis_settings(max_examples=40)
@given(collinear_cycles())
def test_collinear_cycles_exact_jacobian_matches_finite_differences(case):
    """m = 4, 5: -sum cos(alpha_i)/rho~_i is the trace of the transverse block (m - 2 modes)."""
    alpha, rt = case
    m = len(alpha)
    eq = rectilinear(cb_system(cycle_graph(m), alpha))
    assert eq.exists and eq.details["collinear"]
    eq = dataclasses.replace(eq, rho_tilde=rt)  # any point of the family
    rep = stability(eq)
    _, cyc_fd = independent_spectrum(eq)
    assert same_spectrum(rep.cycle_eigenvalues_tau, cyc_fd, FD_TOL)
    assert rep.neutral_modes == m - 2  # m - rank - 1 side-length ratios, rank 1
    np.testing.assert_allclose(rep.neutral_eigenvalues, 0.0, atol=1e-9)
    alpha = np.asarray(eq.system.alpha)
    assert np.trace(rep.cycle_jacobian) == pytest.approx(transverse_trace(alpha, rt), abs=1e-9)
    kept = sorted(cyc_fd, key=abs)[m - 2 :]  # the m - 2 transverse modes
    assert sum(kept).real == pytest.approx(transverse_trace(alpha, rt), abs=1e-5)
    worst = max(v.real for v in kept)
    if abs(worst) > 1e-4:
        assert rep.verdict == ("stable" if worst < 0 else "unstable")


def heading_spread_rate(system, rho_tilde, kick, tau):
    """Growth rate of the heading spread from the equilibrium (numpy + scipy, tau time)."""
    g = system.graph
    targets = np.asarray(g.targets)
    alpha = np.asarray(system.alpha)
    eq = dataclasses.replace(rectilinear(system), rho_tilde=rho_tilde)
    x = eq.full_state().reshape(-1, 3)
    z = x[:, 0] + 1j * x[:, 1]
    w = (z - z[0]) / (z[1] - z[0])
    free = list(range(2, g.n))

    def rhs(_, y):
        wf = w.copy()
        wf[free] = y[: len(free)] + 1j * y[len(free) :]
        out = similarity_rhs_numpy(targets, 0, alpha, wf)[free]
        return np.concatenate([out.real, out.imag])

    y0 = np.concatenate([w[free].real, w[free].imag]) + kick
    sol = solve_ivp(rhs, (0, tau[-1]), y0, rtol=1e-12, atol=1e-14, dense_output=True)
    spread = []
    for y in sol.sol(tau).T:
        wf = w.copy()
        wf[free] = y[: len(free)] + 1j * y[len(free) :]
        d = wf[targets] - wf
        v = np.exp(-1j * alpha) * d / np.abs(d)
        spread.append(np.max(np.abs(v - v[0])))
    return float(np.polyfit(tau, np.log(spread), 1)[0]), max(spread)


@pytest.mark.parametrize(
    ("flips", "rho", "eigs"),
    [
        # trace < 0 but a saddle: the 3-cycle rule would call it stable
        ((0, 1, 0, 1, 0), (1, 1.5, 1, 1.5, 1), [-1.23447 + 0.36552j, -1.23447 - 0.36552j, 0.87672]),
        ((0, 0, 1, 1), (1, 2, 1.5, 1.5), [0.90513, -1.06435]),
        # trace 0, a saddle
        ((0, 1, 0, 1), (1, 1, 1, 1), [-1.35105, 1.35105]),
        # stable
        ((0, 0, 0, 1), (1, 2, 0.5, 3.5), [-1.26028, -1.81044]),
    ],
    ids=["5-cycle-saddle", "4-cycle-saddle", "4-cycle-trace-0", "4-cycle-stable"],
)
def test_collinear_cycles_beyond_three_agents(flips, rho, eigs):
    a = 0.3
    alpha = tuple(a + PI * f for f in flips)
    m = len(alpha)
    system = cb_system(cycle_graph(m), alpha)
    rt = np.asarray(rho, dtype=float)
    rep = stability(dataclasses.replace(rectilinear(system), rho_tilde=rt))
    transverse = sorted(rep.cycle_eigenvalues_tau, key=abs)[m - 2 :]
    assert same_spectrum(transverse, eigs, 1e-5)
    assert sum(eigs).real == pytest.approx(transverse_trace(np.asarray(system.alpha), rt), abs=1e-4)
    worst = max(v.real for v in eigs)
    assert rep.verdict == ("stable" if worst < 0 else "unstable")
    # nonlinear: the heading spread (zero on the family) grows or decays at that rate
    kick = (1e-4 if worst < 0 else 1e-8) * np.linspace(1.0, -0.6, 2 * (m - 2))
    tau = np.linspace(4.0, 10.0, 31) if worst < 0 else np.linspace(1.0, 6.0, 26)
    rate, biggest = heading_spread_rate(system, rt, kick, tau)
    assert biggest < 1e-3  # still linear
    assert rate == pytest.approx(worst, abs=0.05)


# ================================================ tolerances: both sides of each rule
FIG2B_CYCLE = (PI / 3, PI / 4, 5 * PI / 12)  # sums to pi: circling, k = 1


@pytest.mark.parametrize("m", [3, 6])
@pytest.mark.parametrize("factor", [-1.1, -0.9, 0.9, 1.1])
def test_sum_rule_is_one_test_for_circling_and_pure_shape(m, factor):
    """|sum alpha - k pi| <= m ANGLE_TOL, the same for circling and same_as_circling."""
    base = [PI / m] * m  # sums to pi
    off = factor * m * ANGLE_TOL
    base[-1] += off
    s = cb_system(cycle_graph(m), base)
    circ, ps = circling(s), pure_shape(s, 1)
    inside = abs(factor) < 1
    assert circ.exists == inside == ps.details["same_as_circling"], circ.reason
    tau = off / m  # Prop 3.2, written here: lambda' = 2 sin(tau) sin(alpha_1 - tau)
    lam = 2 * math.sin(tau) * math.sin(PI / m - tau)
    assert ps.exists and ps.lambda_dot == pytest.approx(lam, rel=1e-6)
    if inside:
        assert circ.details["offset"] == pytest.approx(off, rel=1e-6)
        assert circ.details["lambda_dot_computed"] == pytest.approx(lam, rel=1e-6)
        assert (
            circ.lambda_dot == 0.0
            and circ.as_dict()["lambda_dot_computed"] == circ.details["lambda_dot_computed"]
        )
    else:
        assert "off by" in circ.reason


def test_sum_rule_scales_with_the_cycle_length():
    off = 0.9 * 6 * ANGLE_TOL  # inside for m = 6, outside for m = 3
    for m, inside in ((6, True), (3, False)):
        base = [PI / m] * m
        base[-1] += off
        assert circling(cb_system(cycle_graph(m), base)).exists is inside


def test_issue_case_offset_2e9_on_a_3_cycle_agrees():
    s = cb_system("1>2,2>3,3>1", [FIG2B_CYCLE[0], FIG2B_CYCLE[1], FIG2B_CYCLE[2] + 2e-9])
    circ, ps = circling(s), pure_shape(s, 1)
    assert circ.exists and ps.details["same_as_circling"]
    assert circ.details["lambda_dot_computed"] == pytest.approx(1.1547e-9, rel=1e-3)


@pytest.mark.parametrize("factor", [-2.0, -0.5, 0.5, 2.0])
def test_degenerate_station_rule_circling(factor):
    """|sin(alpha_b - tau)| <= ANGLE_TOL: the branch agent sits on its target."""
    delta = factor * ANGLE_TOL
    s = cb_system("1>2,2>3,3>1,4>1", (*FIG2B_CYCLE, delta))
    eq = circling(s)
    if abs(factor) < 1:
        assert not eq.exists and "agent 4" in eq.reason and "degenerate" in eq.reason
    elif delta > 0:
        assert eq.exists
        assert eq.stations[4].rho_tilde == pytest.approx(math.sin(delta) / math.sin(PI / 3))
    else:  # the opposite sign to the reference agent's
        assert not eq.exists and "opposite sign" in eq.reason


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_degenerate_station_rule_pure_shape(factor):
    """Fig 2c's cycle: tau_1 = pi/3; agent 4 at alpha = tau + delta."""
    delta = factor * ANGLE_TOL
    s = cb_system("1>2,2>3,3>1,4>1", (2 * PI / 3,) * 3 + (PI / 3 + delta,))
    eq = pure_shape(s, 1)
    assert eq.tau == pytest.approx(PI / 3, abs=1e-15)
    assert eq.exists == (factor > 1)
    if eq.exists:
        rt = math.sin(delta) / math.sin(2 * PI / 3 - PI / 3)
        assert eq.stations[4].rho_tilde == pytest.approx(rt, rel=1e-6)


@pytest.mark.parametrize("factor", [0.5, 2.0])
def test_half_plane_rule(factor):
    """Largest gap pi - delta: the cycle closes with equal headings iff delta > ANGLE_TOL."""
    delta = factor * ANGLE_TOL
    eq = rectilinear(cb_system("1>2,2>3,3>1", (0.0, 2.0, PI + delta)))
    assert eq.exists == (factor > 1)
    assert not eq.details.get("collinear", False)


@pytest.mark.parametrize("factor", [-2.0, -0.5, 0.5, 2.0])
def test_collinear_rule(factor):
    """(a, a, a + pi + delta): collinear with both directions iff |delta| <= ANGLE_TOL."""
    delta = factor * ANGLE_TOL
    eq = rectilinear(cb_system("1>2,2>3,3>1", (0.4, 0.4, 0.4 + PI + delta)))
    assert eq.exists == (abs(factor) < 1)
    if eq.exists:
        assert eq.details["collinear"] and eq.details["cycle_continuum_dim"] == 1


# ====================================================== slow spirals: adaptive horizon
def slow_spiral():
    """A 2-cycle spiral (lambda' ~ 0.0097) whose branch station sits at rho_tilde ~ 100.

    tau = asin(1.46/3), alpha_1 = tau + 0.01, alpha_2 = alpha_1 + pi - 0.02 (k = 1),
    alpha_3 = tau + pi/2: the branch block has trace -3 sin(tau)/rho~ = -0.0146 and
    det 2 sin^2(0.01), so its modes decay at only ~0.0073 per unit tau.
    Agent 3 starts at rho_tilde 80, theta 0.3 off its station.
    """
    tau = math.asin(1.46 / 3)
    a1 = tau + 0.01
    s = cb_system("1>2,2>1,3>1", [a1, a1 + PI - 0.02, tau + PI / 2])
    eq = pure_shape(s, 1)
    x0 = state_from_shape(s, eq.theta + np.array([0.0, 0.0, 0.3]), np.array([1.0, 1.0, 80.0]))
    return s, simulate(s, x0, np.linspace(0.0, 20.0, 201))


def branch_rate(s, eq) -> float:
    """Slowest decay rate of the branch block (its closed form, written here)."""
    a1, a3 = s.alpha[0], s.alpha[2]
    tau = eq.tau
    trace = -(math.sin(a1 - tau) / math.sin(a3 - tau)) * (2 * math.cos(a3 - 2 * tau) - math.cos(a3))
    det = 2 * math.sin(a1 - tau) ** 2
    disc = complex(trace**2 / 4 - det) ** 0.5
    return -max((trace / 2 + disc).real, (trace / 2 - disc).real)


def test_slow_spiral_is_pure_shape_at_the_default_horizon():
    s, traj = slow_spiral()
    assert traj.status == "success"
    out = classify(traj)
    assert out.kind == "pure_shape", out.message
    rate = branch_rate(s, pure_shape(s, 1))
    assert rate == pytest.approx(0.0073, abs=5e-5)
    assert out.numbers["slowest_rate_tau"] == pytest.approx(rate, rel=1e-9)
    assert out.numbers["candidate"] == "pure_shape k=1"
    assert out.numbers["tau_horizon_cap_hit"] is False
    assert out.numbers["tau_horizon"] > 600  # beyond the old fixed 3 x 200
    # the old fixed horizon did not settle it
    fixed = classify(traj, max_extensions=0, tau_horizon=600.0)
    assert fixed.kind == "undetermined"


def test_slow_spiral_long_independent_run_reaches_the_station():
    """numpy + scipy in tau from the run's end: agent 3 reaches Prop 3.2's station."""
    s, traj = slow_spiral()
    eq = pure_shape(s, 1)
    targets, alpha = np.asarray(s.graph.targets), np.asarray(s.alpha)
    x = traj.final_state.reshape(-1, 3)
    z = x[:, 0] + 1j * x[:, 1]
    w = (z - z[0]) / (z[1] - z[0])

    def rhs(_, y):
        wf = w.copy()
        wf[2] = y[0] + 1j * y[1]
        out = similarity_rhs_numpy(targets, 0, alpha, wf)[2]
        return [out.real, out.imag]

    sol = solve_ivp(rhs, (0, 4000), [w[2].real, w[2].imag], method="DOP853", rtol=1e-10, atol=1e-10)
    w3 = sol.y[0, -1] + 1j * sol.y[1, -1]
    station = math.sin(alpha[2] - eq.tau) / math.sin(alpha[0] - eq.tau)
    assert abs(w3) == pytest.approx(station, rel=1e-8)  # rho_tilde_3 = |w_1 - w_3|
    assert abs(abs(w[2]) - station) > 5.0  # it started far from it


def test_slow_spiral_cap_is_reported():
    _, traj = slow_spiral()
    out = classify(traj, tau_cap=1000.0)
    assert out.kind == "undetermined"
    assert out.numbers["tau_horizon_cap_hit"] is True
    assert out.numbers["tau_horizon"] == pytest.approx(1000.0)
    assert "0.0073 per unit tau" in out.message and "tau_cap = 1000" in out.message


def test_slow_spiral_beside_a_settled_component():
    """Two components: the circling 2-cycle settles at once, the spiral sets the horizon."""
    tau = math.asin(1.46 / 3)
    a1 = tau + 0.01
    s = cb_system("1>2,2>1,3>1,4>5,5>4", [a1, a1 + PI - 0.02, tau + PI / 2, PI / 3, 2 * PI / 3])
    eq = pure_shape(component_system(s, 0), 1)
    theta = np.concatenate([eq.theta + np.array([0.0, 0.0, 0.3]), [2 * PI / 3, PI / 3]])
    frames = np.array([[0.0, 0.0, 0.0], [500.0, 0.0, 0.0]]).T
    x0 = state_from_shape(s, theta, np.array([1.0, 1.0, 80.0, 1.0, 1.0]), frame=frames)
    out = classify(simulate(s, x0, np.linspace(0.0, 20.0, 201)))
    assert out.kind == "pure_shape", out.message
    assert out.numbers["candidate"] == "pure_shape k=1 (component 0)"
    assert out.numbers["slowest_rate_tau"] == pytest.approx(0.0073, abs=5e-5)


def test_settled_runs_do_not_look_up_equilibria(monkeypatch):
    """Ordinary cases stay cheap: no stability analysis when the first horizon settles."""
    import sys

    cls = sys.modules["cbopt.classify"]  # the package's `classify` shadows the module

    def boom(*_):
        raise AssertionError("stability looked up for a settled run")

    monkeypatch.setattr(cls, "stability", boom)
    monkeypatch.setattr(cls, "equilibria", boom)
    s = cb_system("1>2,2>3,3>1,4>1", (*FIG2B_CYCLE, PI / 6))
    traj = simulate(s, manifold_state(s, seed=1), np.linspace(0, 40, 401))
    out = classify(traj)
    assert out.kind == "circling" and out.numbers["tau_horizon_cap_hit"] is False
    assert "slowest_rate_tau" not in out.numbers


# ================================================== placement: no degenerate suggestion
def fig2b_cycle():
    return cb_system("1>2,2>3,3>1", FIG2B_CYCLE)


def test_forced_parent_on_its_own_station_suggests_no_degenerate_station():
    p = place_agent(fig2b_cycle(), 4, 0.0, parents=[1])
    assert not p.success
    assert "alpha 0 deg (margin 0.000)" not in p.message
    assert "degenerate station, not suggested" in p.message
    assert "via 2, alpha 60 deg gives margin 0.250" in p.message  # what would work


def test_forced_parent_compromise_is_the_non_degenerate_one():
    """Lag 300 deg via 1: stable stations (cos alpha_b >= 0) lie at lags (0, 180] deg."""
    p = place_agent(fig2b_cycle(), 4, math.radians(300), parents=[1])
    assert not p.success
    assert p.alpha == pytest.approx(PI / 2, abs=1e-6)  # the stable end away from alpha = 0
    assert math.cos(p.alpha) >= -1e-8  # margin >= 0 (stable iff cos alpha_b > 0)
    assert p.error == pytest.approx(math.radians(120), abs=1e-6)
    assert "down to 60 deg off" in p.message and "degenerate" in p.message


def test_a_small_exact_lag_is_still_placed():
    lag = 1e-4  # alpha_b = 5e-5, five times DEGENERATE: small but a real station
    p = place_agent(fig2b_cycle(), 4, lag, parents=[1])
    assert p.success and p.alpha == pytest.approx(lag / 2, abs=1e-7)  # EXACT in the lag


# ============================================== careful collision path: safe steps
def full_rhs_numpy(targets, alpha, mu):
    """The unicycle CB model (paper eqs 1, 6), numpy: u = mu sin(kappa - alpha) + w."""

    def f(_, y):
        x = y.reshape(-1, 3)
        d = x[targets, :2] - x[:, :2]
        rho = np.hypot(d[:, 0], d[:, 1])
        los = np.arctan2(d[:, 1], d[:, 0])
        kappa, theta = los - x[:, 2], los + PI - x[targets, 2]
        u = mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho
        return np.column_stack([np.cos(x[:, 2]), np.sin(x[:, 2]), u]).ravel()

    return f


def min_arc_over(x0, h, targets, alpha, mu):
    """Smallest arc length on [0, h] from x0 (scipy, tight tolerances, dense samples)."""
    sol = solve_ivp(
        full_rhs_numpy(targets, alpha, mu), (0, h), x0, rtol=1e-11, atol=1e-13, dense_output=True
    )
    assert sol.status == 0
    xs = sol.sol(np.linspace(0, h, 2001)).T.reshape(2001, -1, 3)
    d = xs[:, targets, :2] - xs[:, :, :2]
    return float(np.min(np.hypot(d[..., 0], d[..., 1])))


@st.composite
def near_contact_states(draw):
    """Fig 2's graph with agent 4 just above d_c behind agent 1 (tail chase or not)."""
    d_c = draw(st.sampled_from([1e-3, 1e-2]))
    a4 = draw(st.floats(-PI, PI))
    alpha = np.array([2 * PI / 3, 2 * PI / 3, 2 * PI / 3, a4])
    mu = np.array(draw(st.lists(st.floats(0.2, 2.0), min_size=4, max_size=4)))
    theta4 = draw(st.one_of(st.just(PI + a4), st.floats(-PI, PI)))  # tail chase or any
    kick = np.array([0.0, 0.0, 0.0, draw(st.floats(-0.5, 0.5))])  # agent 4 off the manifold
    rho4 = d_c * draw(st.floats(1.05, 5.0))
    s = cb_system("1>2,2>3,3>1,4>1", alpha)
    x0 = state_from_shape(s, [PI, PI, PI, theta4], [1.0, 1.0, 1.0, rho4], kappa=alpha + kick)
    return np.asarray(x0), alpha, mu, d_c


@hypothesis_settings(max_examples=60)
@given(near_contact_states())
def test_safe_steps_keep_every_arc_above_the_collision_distance(case):
    x0, alpha, mu, d_c = case
    targets = np.array([1, 2, 0, 0])
    h = float(safe_steps(x0[None, :], targets, alpha, mu, d_c)[0])
    assert h > 0
    assert min_arc_over(x0, h, targets, alpha, mu) >= d_c * (1 - 1e-9)


def test_safe_steps_are_exact_head_on_and_long_in_a_tail_chase():
    # head on, 1 apart: rho = 1 - 2t reaches d_c at exactly (1 - d_c)/2
    x = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, PI]])
    (h,) = safe_steps(x, np.array([1, 0]), np.zeros(2), np.ones(2), 1e-3)
    assert h == pytest.approx((1 - 1e-3) / 2, rel=1e-12)
    # Fig 2c's agent 4 tail-chasing agent 1 at 1.2 d_c: far beyond the first-order gap/2
    alpha = np.array([2 * PI / 3] * 3 + [-PI / 5])
    s = cb_system("1>2,2>3,3>1,4>1", alpha)
    x0 = state_from_shape(s, [PI, PI, PI, PI - PI / 5], [150.0, 150.0, 150.0, 1.2e-3])
    targets, mu = np.array([1, 2, 0, 0]), np.ones(4)
    (h,) = safe_steps(np.asarray(x0)[None, :], targets, alpha, mu, 1e-3)
    assert h > 100 * 0.5 * 0.2e-3
    assert min_arc_over(np.asarray(x0), h, targets, alpha, mu) >= 1e-3


@pytest.mark.parametrize(
    ("d0", "dtheta", "t_ref"), [(2e-3, 0.2, 4.0822715), (1.5e-3, 0.5, 2.7285345)]
)
def test_tail_chase_collision_time_matches_scipy(d0, dtheta, t_ref):
    """Agent 4 closes slowly on agent 1 (Fig 2c's cycle, alpha_4 = -pi/5).

    t_ref: scipy LSODA with a terminal event at rtol 1e-12 (4.08227148, 2.72853449), and
    Radau agrees to 1e-6; the crossing is slow, so its time is sensitive to the tolerance.
    """
    alpha = (2 * PI / 3,) * 3 + (-PI / 5,)
    s = cb_system("1>2,2>3,3>1,4>1", alpha)
    x0 = state_from_shape(s, [PI, PI, PI, PI - PI / 5 + dtheta], [1.0, 1.0, 1.0, d0])
    traj = simulate(s, x0, np.linspace(0, 20, 81), rtol=1e-10, atol=1e-12)
    assert traj.status == "collision" and traj.collision.agents == (4, 1)
    assert traj.collision.time == pytest.approx(t_ref, abs=2e-6)
    assert np.all(np.isfinite(traj.states)) and traj.rho.min() >= 1e-3 * (1 - 1e-9)


# ================================================================ accuracy study
def test_accuracy_study_rows_converge_and_the_table_lists_them(tmp_path):
    rows = accuracy_rows(cases=("fig2d_periodic",), rtols=(1e-6, 1e-10), quick=True)
    assert len(rows) == 4 and all(isinstance(r, AccuracyRow) for r in rows)
    with pytest.raises(dataclasses.FrozenInstanceError):
        rows[0].rtol = 1.0
    by = {(r.method.split()[0], r.rtol): r for r in rows}
    for method in ("cbopt", "scipy"):
        loose, tight = by[(method, 1e-6)], by[(method, 1e-10)]
        assert tight.end_error < 1e-2 * loose.end_error  # four orders of rtol buy >= two
        assert tight.e_drift < 1e-2 * loose.e_drift
        assert tight.e_drift < 1e-7
    # E drift, recomputed here from a cbopt run at the same settings
    s = cb_system("1>2,2>3,3>1,4>1", (PI / 3, 7 * PI / 12, PI / 12, PI / 2))
    eq = circling(s)
    x0 = state_from_shape(
        s, [*eq.theta[:3], PI / 2 + 0.6], [*eq.rho_tilde[:3], 1 / math.sin(PI / 3)]
    )
    traj = simulate(s, x0, np.linspace(0, 10.0, 201), rtol=1e-10, atol=1e-12)
    rt = traj.rho[:, 3] / traj.rho[:, 0]
    energy = rt * (1 + np.sin(traj.theta[:, 3])) - rt**2 * math.sin(PI / 3)
    assert by[("cbopt", 1e-10)].e_drift == pytest.approx(np.ptp(energy), rel=0.5, abs=1e-12)
    path = write_accuracy(tmp_path / "accuracy.md", rows)
    table = [line for line in path.read_text().splitlines() if line.startswith("| fig2d")]
    assert len(table) == 4 and "| 1e-10 | 1e-12 |" in table[-1]
