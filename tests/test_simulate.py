"""Tests for cbopt.simulate: input checks, accuracy, collisions, determinism.

References, best first: closed forms (mutual pursuit on the CB manifold has
rho' = -(cos alpha_1 + cos alpha_2) exactly, so the collision time is known,
Prop 4.1); an independent numpy right-hand side integrated by
`scipy.integrate.solve_ivp` (DOP853, rtol 1e-12); agreement of cvodes and rk.
"""

import itertools
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt import cb_system, classify, manifold_state, random_state, simulate, state_from_shape
from cbopt.errors import ParameterError, SimulationError

PI = math.pi
FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = (PI / 3, PI / 4, 5 * PI / 12, PI / 6)
FIG2C_BAD_BRANCH = (2 * PI / 3,) * 3 + (-PI / 5,)  # agent 4 closes in on agent 1


def numpy_rhs(t, x, targets, alpha, mu):
    """Paper eqs. 1 and 6 from scratch: unit speed, phi' = u_CB (autonomous in t)."""
    xs = np.reshape(x, (-1, 3))
    tg = np.asarray(targets)
    d = xs[tg, :2] - xs[:, :2]
    rho = np.hypot(d[:, 0], d[:, 1])
    los = np.arctan2(d[:, 1], d[:, 0])
    kappa = los - xs[:, 2]
    theta = los + PI - xs[tg, 2]
    u = mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho
    return np.column_stack([np.cos(xs[:, 2]), np.sin(xs[:, 2]), u]).reshape(-1)


def mutual_pursuit(a1=0.3, a2=0.3, rho0=2.0):
    """'1>2,2>1' on the CB manifold with agents rho0 apart."""
    system = cb_system("1>2,2>1", [a1, a2])
    x0 = np.array([0.0, 0.0, -a1, rho0, 0.0, PI - a2])  # heading = line of sight - alpha
    return system, x0


# --- input validation --------------------------------------------------------------------


@pytest.fixture
def fig2b():
    system = cb_system(FIG2, FIG2B)
    return system, random_state(system.graph, seed=0)


def test_wrong_state_shape_is_rejected(fig2b):
    system, x0 = fig2b
    with pytest.raises(SimulationError, match=r"shape \(12,\) or \(4, 3\)"):
        simulate(system, x0[:-1], [0.0, 1.0])
    with pytest.raises(SimulationError, match="initial_state must have shape"):
        simulate(system, x0.reshape(3, 4), [0.0, 1.0])


def test_state_of_shape_n_by_3_is_accepted(fig2b):
    system, x0 = fig2b
    t = np.linspace(0, 2, 5)
    a, b = simulate(system, x0, t), simulate(system, x0.reshape(4, 3), t)
    np.testing.assert_array_equal(a.states, b.states)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_state_is_rejected(fig2b, bad):
    system, x0 = fig2b
    x = x0.copy()
    x[5] = bad
    with pytest.raises(SimulationError, match="non-finite"):
        simulate(system, x, [0.0, 1.0])


@pytest.mark.parametrize(
    "timepts", [[0.0, 1.0, 1.0], [1.0, 0.0], [0.0, 2.0, 1.0], [0.0], [], [0.0, np.nan]]
)
def test_non_increasing_timepts_are_rejected(fig2b, timepts):
    system, x0 = fig2b
    with pytest.raises(SimulationError, match="strictly increasing"):
        simulate(system, x0, timepts)


def test_unknown_method_is_rejected(fig2b):
    system, x0 = fig2b
    with pytest.raises(SimulationError, match=r"unknown method 'euler'.*cvodes, rk"):
        simulate(system, x0, [0.0, 1.0], method="euler")


@pytest.mark.parametrize("kw", [dict(rtol=0.0), dict(atol=-1.0), dict(steps_per_interval=0)])
def test_bad_integrator_options_are_rejected(fig2b, kw):
    system, x0 = fig2b
    with pytest.raises(SimulationError, match="must be > 0"):
        simulate(system, x0, [0.0, 1.0], **kw)


def test_initial_collision_is_rejected_and_names_the_agents(fig2b):
    system, x0 = fig2b
    x = x0.reshape(4, 3).copy()
    x[3, :2] = x[0, :2] + [1e-4, 0.0]  # agent 4 on top of its target, agent 1
    with pytest.raises(SimulationError, match=r"agents 4 and 1 start .* collision distance"):
        simulate(system, x, [0.0, 1.0])
    with pytest.raises(SimulationError, match="collision_distance must be finite"):
        simulate(system, x0, [0.0, 1.0], collision_distance=0.0)


@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_non_finite_alpha_or_gain_is_a_parameter_error(bad):
    with pytest.raises(ParameterError, match="alpha for agent 2 is not finite"):
        cb_system("1>2,2>1", [0.3, bad])
    with pytest.raises(ParameterError, match="mu for agent 1"):
        cb_system("1>2,2>1", [0.3, 0.3], mu=[bad, 1.0])


# --- accuracy ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    "spec,alpha,seed",
    [(FIG2, FIG2B, 5), ("1>2,2>3,3>1,4>1,5>4,6>5", (*FIG2B, 0.4 * PI, 0.3), 1)],
)
def test_cvodes_and_rk_agree(spec, alpha, seed):
    system = cb_system(spec, alpha)
    x0 = random_state(system.graph, seed=seed)
    t = np.linspace(0, 10, 51)
    a = simulate(system, x0, t, rtol=1e-12, atol=1e-12)
    assert a.status == "success"
    assert a.rho.min() > 0.3  # RK4's error constant grows like (1/rho)^5 near a collision
    b = simulate(system, x0, t, method="rk", steps_per_interval=2000)
    assert b.status == "success"
    assert b.stats["method"] == "rk"
    np.testing.assert_allclose(b.states, a.states, atol=1e-6)


def hand_rk4(f, x0, t, steps):
    """Classical RK4 with `steps` equal steps between consecutive output times."""
    out, x = [np.asarray(x0, float)], np.asarray(x0, float)
    for t0, t1 in itertools.pairwise(t):
        h = (t1 - t0) / steps
        for _ in range(steps):
            k1 = f(x)
            k2 = f(x + h / 2 * k1)
            k3 = f(x + h / 2 * k2)
            k4 = f(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("steps", [1, 4, 16])
def test_rk_takes_steps_per_interval_rk4_steps_between_output_times(steps):
    """Docstring: fixed-step RK4 with `steps_per_interval` steps between output times.

    Reference: the same RK4 scheme by hand with the same steps, so the two must agree
    to round-off. Far from any collision (all rho > 4, output step 0.2), so there is
    no oversampling or collision refinement to change the steps.
    """
    system = cb_system(FIG2, FIG2B)
    alpha = np.asarray(FIG2B)
    rho = 8.0 * np.sin(alpha) / np.sin(alpha[0])  # circling equilibrium, rho_12 = 8
    x0 = state_from_shape(system, PI - alpha, rho).reshape(-1, 3)
    x0[:, 2] += [0.5, -0.4, 0.3, 0.6]  # off the CB manifold: kappa relaxes at rate mu
    x0 = x0.reshape(-1)
    t = np.linspace(0.0, 2.0, 11)
    traj = simulate(system, x0, t, method="rk", steps_per_interval=steps)
    assert traj.status == "success"
    assert traj.rho.min() > 4.0
    ref = hand_rk4(lambda x: numpy_rhs(0.0, x, system.graph.targets, alpha, 1.0), x0, t, steps)
    np.testing.assert_allclose(traj.states.reshape(len(t), -1), ref, rtol=0, atol=1e-12)


@pytest.mark.parametrize(
    "spec,alpha,seed",
    [
        (FIG2, FIG2B, 0),
        (FIG2, (2 * PI / 3,) * 3 + (2 * PI / 5,), 3),
        ("1>2,2>1,3>1", (2.0, 2.2, 0.4), 2),  # cos a1 + cos a2 < 0: expanding
        ("1>2,2>3,3>4,4>1,5>2,6>5,7>2", (0.9, 1.1, 0.7, 1.2, 0.6, 0.5, 1.4), 4),
    ],
)
def test_cvodes_matches_scipy_dop853_on_independent_rhs(spec, alpha, seed):
    mu = np.linspace(0.5, 2.0, len(alpha))
    system = cb_system(spec, alpha, mu)
    x0 = random_state(system.graph, seed=seed)
    t = np.linspace(0, 8, 81)
    traj = simulate(system, x0, t, rtol=1e-10, atol=1e-12)
    assert traj.status == "success"
    ref = solve_ivp(
        numpy_rhs,
        (t[0], t[-1]),
        x0,
        method="DOP853",
        t_eval=t,
        rtol=1e-12,
        atol=1e-12,
        args=(system.graph.targets, np.asarray(alpha), mu),
    )
    assert ref.success
    np.testing.assert_allclose(traj.states.reshape(len(t), -1), ref.y.T, atol=1e-7)
    np.testing.assert_array_equal(traj.time, t)


def test_trajectory_shape_variables_and_controls_match_states():
    system = cb_system(FIG2, FIG2B)
    traj = simulate(system, random_state(system.graph, seed=1), np.linspace(0, 5, 11))
    xs = traj.states
    d = xs[:, list(system.graph.targets), :2] - xs[:, :, :2]
    np.testing.assert_allclose(traj.rho, np.hypot(d[..., 0], d[..., 1]), rtol=1e-14)
    for k, x in enumerate(xs):
        np.testing.assert_allclose(
            traj.controls[k],
            numpy_rhs(0.0, x.reshape(-1), system.graph.targets, np.asarray(FIG2B), 1.0)[2::3],
            atol=1e-12,
        )
    assert not traj.states.flags.writeable


# --- collisions --------------------------------------------------------------------------


def assert_no_nan(traj):
    for name in ("time", "states", "controls", "kappa", "theta", "rho"):
        assert np.all(np.isfinite(getattr(traj, name))), name


def test_mutual_pursuit_rho_is_linear_on_the_manifold():
    """Prop 4.1: rho_12' = -(cos a1 + cos a2) exactly on the CB manifold."""
    a1, a2, rho0 = 0.3, 1.1, 2.0
    system, x0 = mutual_pursuit(a1, a2, rho0)
    t = np.linspace(0, 0.8, 41)
    traj = simulate(system, x0, t, rtol=1e-12, atol=1e-12)
    assert traj.status == "success"
    np.testing.assert_allclose(traj.rho[:, 0], rho0 - (np.cos(a1) + np.cos(a2)) * t, atol=1e-9)


GRIDS = {
    "fine": np.linspace(0, 2.0, 201),
    "3 samples": np.array([0.0, 0.3, 1.7]),
    "3 samples, even": np.array([0.0, 1.0, 2.0]),
    "2 samples": np.array([0.0, 5.0]),
}


def check_mutual_pursuit_collision(traj, timepts, t_star, d_c, tol):
    assert traj.status == "collision", traj.message
    assert set(traj.collision.agents) == {1, 2}
    assert traj.collision.time == pytest.approx(t_star, abs=tol)
    assert traj.t_final == traj.collision.time
    assert traj.collision.distance == pytest.approx(d_c, abs=1e-8)
    assert traj.rho[-1, 0] == pytest.approx(d_c, abs=1e-8)
    assert "collision" in traj.message
    # every user sample before the collision is kept, nothing after it
    np.testing.assert_array_equal(traj.time[:-1], timepts[timepts < t_star])
    assert_no_nan(traj)


@pytest.mark.parametrize("grid", GRIDS)
def test_mutual_pursuit_collision_time_closed_form(grid):
    """Collision at t* = rho_12(0) / (cos a1 + cos a2); the run stops at rho = d_c."""
    a1 = a2 = 0.3
    rho0, d_c = 2.0, 1e-3
    system, x0 = mutual_pursuit(a1, a2, rho0)
    traj = simulate(system, x0, GRIDS[grid], rtol=1e-10, atol=1e-12)
    t_star = (rho0 - d_c) / (np.cos(a1) + np.cos(a2))
    check_mutual_pursuit_collision(traj, GRIDS[grid], t_star, d_c, 1e-7)


@pytest.mark.parametrize("grid", GRIDS)
def test_mutual_pursuit_collision_with_rk(grid):
    """Fixed-step RK4, 50 steps per output interval: on the fine grid (h = 2e-4) the
    collision time is as accurate as with CVODES; a coarse grid must still catch it."""
    a1 = a2 = 0.3
    rho0, d_c = 2.0, 1e-3
    system, x0 = mutual_pursuit(a1, a2, rho0)
    traj = simulate(system, x0, GRIDS[grid], method="rk", steps_per_interval=50)
    t_star = (rho0 - d_c) / (np.cos(a1) + np.cos(a2))
    check_mutual_pursuit_collision(traj, GRIDS[grid], t_star, d_c, 1e-7 if grid == "fine" else 1e-3)


@pytest.mark.parametrize("grid", ["fine", "3 samples"])
def test_head_on_branch_collision_closed_form(grid):
    """A rectilinear pair (alpha = pi/2, -pi/2: side by side, straight) and agent 3
    (alpha_3 = 0) straight ahead of agent 1, heading at it: rho_31' = -2 exactly."""
    system = cb_system("1>2,2>1,3>1", [PI / 2, -PI / 2, 0.0])
    # theta_21 = kappa_2 = alpha_2, theta_12 = alpha_1; theta_13 = 0: 3 dead ahead of 1
    x0 = state_from_shape(system, theta=[-PI / 2, PI / 2, 0.0], rho=[1.0, 1.0, 3.0])
    timepts = np.linspace(0, 2.0, 201) if grid == "fine" else np.array([0.0, 0.5, 4.0])
    traj = simulate(system, x0, timepts, rtol=1e-10, atol=1e-12)
    assert traj.status == "collision", traj.message
    assert traj.collision.agents == (3, 1)
    assert traj.collision.time == pytest.approx((3.0 - 1e-3) / 2, abs=1e-7)
    np.testing.assert_allclose(traj.rho[:, :2], 1.0, atol=1e-9)  # the pair is untouched
    assert_no_nan(traj)


@pytest.mark.slow
@pytest.mark.parametrize("kind,seed", [("manifold", 0), ("manifold", 4), ("generic", 4)])
def test_fig2c_cycle_with_bad_branch_collides_or_closes_in(kind, seed):
    """Prop 3.2: cycle 2pi/3 x 3 with alpha_4 = -pi/5 has no branch equilibrium.

    Agent 4 closes in on agent 1, but not in finite rescaled time (see the next test;
    docs: theory, 'Fig 2c's cycle with alpha_4 = -pi/5'): rho_41 ~ t^-0.42 only, so it
    reaches the collision distance within the run for some starts and not for others. The
    simulation reports the collision where it happens; otherwise the classifier says
    the arc 4 -> 1 closes in (undetermined: no equilibrium for it, no collision yet).
    An arc that closes in slowly on the collision distance must not end the run as
    "failed".
    """
    system = cb_system(FIG2, FIG2C_BAD_BRANCH)
    x0 = (
        manifold_state(system, seed=seed)
        if kind == "manifold"
        else random_state(system.graph, seed=seed)
    )
    traj = simulate(system, x0, np.linspace(0, 200, 2001))
    assert traj.status != "failed", traj.message
    assert_no_nan(traj)
    if traj.status == "collision":
        assert traj.collision.agents == (4, 1)
    else:
        outcome = classify(traj)
        assert outcome.kind in ("collision", "undetermined"), outcome.message
        assert tuple(outcome.numbers["agents"]) == (4, 1)
        if outcome.kind == "undetermined":
            assert "agent 4 closes on agent 1" in outcome.message


def test_fig2c_bad_branch_closes_in_on_agent_1_algebraically():
    """What agent 4 actually does (independent asymptotics, not in the paper).

    Close behind agent 1 the fast angle settles on the tail-chase root of
    sin(alpha_4) + sin(theta) = rho u_1, theta* = pi + alpha_4 (stable: cos theta* < 0),
    where rho' = tan(theta*) u_1 rho. On the expanding spiral u_1 = omega / rho_12
    with omega = 2 sin(alpha_1 - tau) cos(tau) and rho_12 = lambda' t, lambda' = 1.5,
    so rho_41 ~ t^-p with p = tan(pi/5) omega / lambda' = 0.4195: it shrinks without
    bound but reaches a given collision distance only after a very long time.
    """
    system = cb_system(FIG2, FIG2C_BAD_BRANCH)
    t = np.concatenate([[0.0], np.geomspace(1.0, 2000.0, 300)])
    traj = simulate(system, manifold_state(system, seed=0), t)
    assert traj.status == "success"
    late = traj.time > 200
    tau_k = PI / 3
    omega = 2 * np.sin(2 * PI / 3 - tau_k) * np.cos(tau_k)
    p = np.tan(PI / 5) * omega / 1.5
    slope = np.polyfit(np.log(traj.time[late]), np.log(traj.rho[late, 3]), 1)[0]
    assert slope == pytest.approx(-p, abs=5e-3)
    assert traj.theta[-1, 3] == pytest.approx(PI + FIG2C_BAD_BRANCH[3], abs=1e-3)
    growth = np.polyfit(np.log(traj.time[late]), np.log(traj.rho[late, 0]), 1)[0]
    assert growth == pytest.approx(1.0, abs=5e-3)  # rho_12 ~ 1.5 t


def test_arc_held_just_above_collision_distance_is_not_a_failure():
    """Circling mutual pursuit, alpha = (pi/2, pi/2): rho' = -(cos a1 + cos a2) = 0.

    The pair circles forever at rho = 1, just above a collision distance of 0.9999:
    nothing collides, so the run must succeed (or at worst report a collision), not
    give up with status "failed".
    """
    system, x0 = mutual_pursuit(PI / 2, PI / 2, 1.0)
    traj = simulate(system, x0, [0.0, 50.0], collision_distance=0.9999)
    assert traj.status != "failed", traj.message
    assert traj.status == "success"
    assert traj.rho[-1, 0] == pytest.approx(1.0, abs=1e-5)


# --- determinism -------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["cvodes", "rk"])
def test_same_inputs_give_identical_trajectories(method):
    system = cb_system("1>2,2>3,3>1,4>1,5>4", (*FIG2B, 0.4 * PI))
    x0 = random_state(system.graph, seed=5)
    t = np.linspace(0, 30, 301)
    a = simulate(system, x0, t, method=method)
    b = simulate(system, x0.copy(), t.copy(), method=method)
    assert a.status == b.status
    for name in ("time", "states", "controls", "kappa", "theta", "rho"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert a.stats == b.stats
    np.testing.assert_array_equal(random_state(system.graph, seed=5), x0)


@pytest.mark.parametrize("seed", [14, 22, 45])
def test_screening_budget_changes_speed_only(seed, monkeypatch):
    """Random Fig 2 starts that collide (14, 22) or pass within 1.3 d_c (45).

    The first pass stops after `SCREEN_STEPS` CVODES steps per sample instead of
    grinding into the 1/rho singularity; whatever it gives up is redone by the
    careful path, so the outcome must be the one of an unlimited first pass.
    """
    import sys

    sim = sys.modules["cbopt.simulate"]
    system = cb_system(FIG2, FIG2B)
    x0, t = random_state(system.graph, seed=seed), np.linspace(0, 50, 501)
    fast = simulate(system, x0, t)
    monkeypatch.setattr(sim, "SCREEN_STEPS", 200_000)  # the full budget: no early stop
    full = simulate(system, x0, t)
    assert (fast.status, fast.collision) == (full.status, full.collision)
    assert fast.time.shape == full.time.shape
    np.testing.assert_allclose(fast.states, full.states, rtol=0, atol=1e-6)
    if seed != 45:
        assert fast.status == "collision"
    else:
        assert fast.status == "success" and fast.rho.min() < 1.5e-3


@pytest.mark.parametrize("seed", [3, 10, 44, 45])
def test_resampling_unsafe_samples_changes_speed_only(seed, monkeypatch):
    """Near misses (3, 10, 45: arcs down to 1.3-7 d_c) and a collision (44).

    Unsafe samples are first re-sampled finely (one integrator call) and only
    then handed to the careful step-by-step path; with re-sampling switched off
    every unsafe sample takes the careful path. Both are rigorous, so the
    outcome and the states must agree.
    """
    import sys

    sim = sys.modules["cbopt.simulate"]
    system = cb_system(FIG2, FIG2B)
    x0, t = random_state(system.graph, seed=seed), np.linspace(0, 50, 501)
    fast = simulate(system, x0, t)
    monkeypatch.setattr(sim, "RESAMPLE_MAX", 0)
    careful = simulate(system, x0, t)
    assert careful.stats["resampled_intervals"] == 0
    if seed != 44:  # the collision's approach is left to the careful path
        # vouched for without the careful path: re-sampled, or by the second-order bound
        assert fast.stats["resampled_intervals"] + fast.stats["second_order_intervals"] > 0
        assert fast.stats["refined_intervals"] <= careful.stats["refined_intervals"]
        if fast.stats["resampled_intervals"]:
            assert fast.stats["refined_intervals"] < careful.stats["refined_intervals"]
    assert fast.status == careful.status == ("collision" if seed == 44 else "success")
    assert fast.time.shape == careful.time.shape
    if seed == 44:
        assert fast.collision.agents == careful.collision.agents
        assert fast.collision.time == pytest.approx(careful.collision.time, abs=1e-6)
    np.testing.assert_allclose(fast.states, careful.states, rtol=0, atol=1e-6)
