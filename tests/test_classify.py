"""Tests for cbopt.classify: outcomes of simulated runs and the numbers behind them.

References (corrected where the printed paper is wrong): the four Fig 2 scenarios and their
outcomes; closed forms for the circling turn rate 2 sin(alpha_1), the spiral's
lambda' = 2 sin(tau_k) sin(alpha_1 - tau_k) and turn rate sin(alpha_1) +
sin(theta_21) = 2 sin(alpha_1 - tau_k) cos(tau_k), the small-amplitude period
2 pi / (sqrt(2) |sin alpha_1|) of the alpha_n = pi/2 branch, its conserved
E = rho_tilde (1 + sin theta) - rho_tilde^2 sin alpha_1, mutual-pursuit collision
time rho_12(0) / (cos alpha_1 + cos alpha_2), and the circling station
psi_target - psi_i = 2 alpha_i.
"""

import math

import numpy as np
import pytest

from cbopt import (
    cb_system,
    classify,
    manifold_state,
    random_state,
    simulate,
    state_from_shape,
)

PI = math.pi
FIG2 = "1>2,2>3,3>1,4>1"
SCENARIOS = {  # Fig 2 (a)-(d): alphas and the expected outcome
    "a_rectilinear": ((PI / 3, 4 * PI / 3, PI / 3, PI / 6), "rectilinear"),
    "b_circling": ((PI / 3, PI / 4, 5 * PI / 12, PI / 6), "circling"),
    "c_spiral": ((2 * PI / 3, 2 * PI / 3, 2 * PI / 3, 2 * PI / 5), "pure_shape"),
    "d_periodic": ((PI / 3, 7 * PI / 12, PI / 12, PI / 2), "periodic"),
}
STARTS = 20
MAX_COLLISIONS = 4  # a few generic starts end in a collision, a real outcome
T_RUN = np.linspace(0, 200, 2001)


def circling_state(alpha, branch_theta=None, branch_rt=None, rho12=1.0):
    """Fig 2 graph at the cycle's circling equilibrium (corrected Prop 3.1(2)).

    theta_i = pi - alpha_i and rho_i = rho12 sin(alpha_i) / sin(alpha_1); the branch
    defaults to its own circling station.
    """
    alpha = np.asarray(alpha, dtype=float)
    theta = PI - alpha
    rho = rho12 * np.sin(alpha) / np.sin(alpha[0])
    if branch_theta is not None:
        theta[3] = branch_theta
    if branch_rt is not None:
        rho[3] = rho12 * branch_rt
    return state_from_shape(cb_system(FIG2, alpha), theta, rho)


def polar_angles_about_centre(x, alpha_1, rho12):
    """Agents' polar angles about the circling centre r_1 + R x_1^perp."""
    xs = np.reshape(x, (-1, 3))
    z = xs[:, 0] + 1j * xs[:, 1]
    radius = rho12 / (2 * np.sin(alpha_1))
    centre = z[0] + 1j * radius * np.exp(1j * xs[0, 2])
    return np.angle(z - centre)


# --- acceptance: the paper's four Fig 2 scenarios ---------------------------------------


@pytest.mark.slow
@pytest.mark.parametrize("name", SCENARIOS)
def test_fig2_scenarios_from_random_starts(name):
    alpha, expected = SCENARIOS[name]
    system = cb_system(FIG2, alpha)
    outcomes = []
    for seed in range(STARTS):
        traj = simulate(system, random_state(system.graph, seed=seed), T_RUN)
        outcome = classify(traj)
        outcomes.append(outcome)
        assert outcome.kind in (expected, "collision"), (seed, outcome.kind, outcome.message)
        if outcome.kind == "collision":
            assert traj.status == "collision" or "ahead" in outcome.message
            continue
        nums = outcome.numbers
        assert nums["manifold_error"] < 1e-4
        a1 = alpha[0]
        if expected == "rectilinear":
            assert abs(nums["lambda_dot"]) < 1e-6
            assert nums["heading_spread"] < 1e-6
        elif expected == "circling":  # every agent turns at u = 2 sin(alpha_1) / rho_12
            assert abs(nums["lambda_dot"]) < 1e-6
            assert nums["turn_rate_tau"] == pytest.approx(2 * np.sin(a1), abs=1e-6)
        elif expected == "pure_shape":  # Prop 3.2, k = 1: tau = pi/3
            tau = (sum(alpha[:3]) - PI) / 3
            assert tau == pytest.approx(PI / 3)
            lam = 2 * np.sin(tau) * np.sin(a1 - tau)
            assert lam == pytest.approx(1.5)
            assert nums["lambda_dot"] == pytest.approx(lam, abs=1e-5)
            omega = 2 * np.sin(a1 - tau) * np.cos(tau)
            assert nums["turn_rate_tau"] == pytest.approx(omega, abs=1e-5)
            assert "expanding" in outcome.message
        else:  # periodic: the cycle circles, agent 4 moves on an orbit
            assert abs(nums["lambda_dot"]) < 1e-6
            assert nums["turn_rate_tau"] == pytest.approx(2 * np.sin(a1), abs=1e-6)
            assert nums["period_tau"] > 0
    collisions = sum(o.kind == "collision" for o in outcomes)
    assert collisions <= MAX_COLLISIONS, [o.message for o in outcomes if o.kind == "collision"]


# --- periodic branch near its centre ----------------------------------------------------


def test_periodic_branch_small_amplitude_period_and_conserved_energy():
    """Centre (pi/2, 1/sin alpha_1), eigenvalues +-j sqrt(2)|sin alpha_1| (corrected)."""
    alpha, _ = SCENARIOS["d_periodic"]
    a1 = alpha[0]
    x0 = circling_state(alpha, branch_theta=PI / 2 + 0.01, branch_rt=1 / np.sin(a1))
    system = cb_system(FIG2, alpha)
    traj = simulate(system, x0, T_RUN, rtol=1e-10, atol=1e-12)
    assert traj.status == "success"
    # E is conserved along the real-time run (the cycle stays at its equilibrium)
    rt = traj.rho[:, 3] / traj.rho[:, 0]
    energy = rt * (1 + np.sin(traj.theta[:, 3])) - rt**2 * np.sin(a1)
    assert np.ptp(energy) < 1e-8
    assert 0 < energy[0] < 1 / np.sin(a1)  # a libration: 0 < E < E_c = 1 / sin(alpha_1)
    outcome = classify(traj)
    assert outcome.kind == "periodic", outcome.message
    nums = outcome.numbers
    assert nums["amplitude"] < 0.05  # small: the linear period applies
    period = 2 * PI / (np.sqrt(2) * abs(np.sin(a1)))
    assert nums["period_tau"] == pytest.approx(period, rel=1e-4)
    assert nums["turn_rate_tau"] == pytest.approx(2 * np.sin(a1), abs=1e-8)


def test_periodic_branch_large_amplitude_has_a_different_period():
    """The linear period is a small-amplitude statement: a wide libration differs."""
    alpha, _ = SCENARIOS["d_periodic"]
    a1 = alpha[0]
    x0 = circling_state(alpha, branch_theta=PI / 2 + 0.8, branch_rt=1 / np.sin(a1))
    traj = simulate(cb_system(FIG2, alpha), x0, T_RUN, rtol=1e-10, atol=1e-12)
    outcome = classify(traj)
    assert outcome.kind == "periodic", outcome.message
    period = 2 * PI / (np.sqrt(2) * abs(np.sin(a1)))
    assert abs(outcome.numbers["period_tau"] / period - 1) > 1e-2


# --- stations on the circle -------------------------------------------------------------


def test_stable_branch_settles_at_its_station():
    """Fig 2b: cos(alpha_4) > 0, agent 4 trails agent 1 by 2 alpha_4 = 60 deg."""
    alpha, _ = SCENARIOS["b_circling"]
    x0 = circling_state(alpha, branch_theta=PI - alpha[3] + 0.3, branch_rt=0.8)
    traj = simulate(cb_system(FIG2, alpha), x0, T_RUN, rtol=1e-10, atol=1e-12)
    outcome = classify(traj)
    assert outcome.kind == "circling", outcome.message
    psi = polar_angles_about_centre(traj.final_state, alpha[0], traj.rho[-1, 0])
    assert np.angle(np.exp(1j * (psi[0] - psi[3]))) == pytest.approx(2 * alpha[3], abs=1e-5)
    rt = traj.rho[-1, 3] / traj.rho[-1, 0]
    assert rt == pytest.approx(np.sin(alpha[3]) / np.sin(alpha[0]), abs=1e-5)


@pytest.mark.parametrize("start", ["station", "near station", "generic 0", "generic 1"])
def test_unstable_branch_does_not_settle_at_its_station(start):
    """Fig 2b's cycle with alpha_4 = 2 pi/3: cos(alpha_4) < 0, the station is unstable
    (general branch block; trace = -(sin a1 / sin a4) cos a4 > 0)."""
    alpha = (*SCENARIOS["b_circling"][0][:3], 2 * PI / 3)
    system = cb_system(FIG2, alpha)
    if start.startswith("generic"):
        x0 = random_state(system.graph, seed=int(start.split()[1]))
    else:
        eps = 0.0 if start == "station" else 1e-3
        x0 = circling_state(alpha, branch_theta=PI - alpha[3] + eps)
    traj = simulate(system, x0, T_RUN)
    outcome = classify(traj)
    assert outcome.kind in ("periodic", "collision", "undetermined"), outcome.message
    if outcome.kind != "collision":
        psi = polar_angles_about_centre(traj.final_state, alpha[0], traj.rho[-1, 0])
        lag = np.angle(np.exp(1j * (psi[0] - psi[3])))
        rt = traj.rho[-1, 3] / traj.rho[-1, 0]
        at_station = (
            abs(lag - np.angle(np.exp(2j * alpha[3]))) < 1e-3
            and abs(rt - np.sin(alpha[3]) / np.sin(alpha[0])) < 1e-3
        )
        assert not at_station or start == "station"


# --- mutual pursuit ---------------------------------------------------------------------


def mutual_pursuit(a1, a2, rho0=2.0):
    system = cb_system("1>2,2>1", [a1, a2])
    return system, np.array([0.0, 0.0, -a1, rho0, 0.0, PI - a2])


def test_contracting_mutual_pursuit_spiral_reports_collision():
    """cos a1 + cos a2 > 0 contracts: 1 and 2 collide at rho_12(0) / (cos + cos)."""
    a1, a2, rho0, d_c = 0.3, 0.5, 2.0, 1e-3
    system, x0 = mutual_pursuit(a1, a2, rho0)
    speed = np.cos(a1) + np.cos(a2)
    traj = simulate(system, x0, np.linspace(0, 2 * rho0 / speed, 101), rtol=1e-10, atol=1e-12)
    outcome = classify(traj)
    assert outcome.kind == "collision"
    assert set(outcome.numbers["agents"]) == {1, 2}
    assert outcome.numbers["time"] == pytest.approx((rho0 - d_c) / speed, abs=1e-7)


def test_contracting_mutual_pursuit_collision_ahead_of_a_short_run():
    """The run ends before the collision; the classifier must still see it coming."""
    system, x0 = mutual_pursuit(0.3, 0.5, 2.0)
    traj = simulate(system, x0, np.linspace(0, 0.2, 21))
    assert traj.status == "success"
    outcome = classify(traj)
    assert outcome.kind == "collision", outcome.message
    assert set(outcome.numbers["agents"]) == {1, 2}


@pytest.mark.parametrize(
    "a1,a2,kind",
    [(PI / 3, 2 * PI / 3, "circling"), (2.0, 2.2, "pure_shape"), (PI / 2, -PI / 2, "rectilinear")],
)
def test_mutual_pursuit_without_collision(a1, a2, kind):
    """A 2-cycle has no free similarity coordinate: the classifier must still work.

    circling: alpha_2 = pi - alpha_1 (turn rate 2 sin alpha_1); expanding spiral:
    lambda' = -(cos a1 + cos a2) > 0; rectilinear: side by side, headings aligned.
    """
    system, x0 = mutual_pursuit(a1, a2, 2.0)
    traj = simulate(system, x0, np.linspace(0, 20, 201))
    assert traj.status == "success"
    outcome = classify(traj)
    assert outcome.kind == kind, outcome.message
    nums = outcome.numbers
    if kind == "circling":
        assert nums["turn_rate_tau"] == pytest.approx(2 * np.sin(a1), abs=1e-8)
    if kind == "pure_shape":
        assert nums["lambda_dot"] == pytest.approx(-(np.cos(a1) + np.cos(a2)), abs=1e-8)
    if kind == "rectilinear":
        assert nums["heading_spread"] < 1e-6


def test_classify_reads_runs_from_the_manifold_and_rejects_runs_off_it():
    """A run still far from the CB manifold is not classified (simulate longer)."""
    alpha, _ = SCENARIOS["b_circling"]
    system = cb_system(FIG2, alpha, mu=0.05)  # slow gain: kappa still relaxing at t = 2
    traj = simulate(system, random_state(system.graph, seed=0), np.linspace(0, 2, 21))
    outcome = classify(traj)
    assert outcome.kind == "undetermined"
    assert "not on the CB manifold" in outcome.message
    assert outcome.numbers["manifold_error"] > 1e-4
    on = simulate(system, manifold_state(system, seed=0), np.linspace(0, 2, 21))
    assert classify(on).numbers["manifold_error"] < 1e-6
