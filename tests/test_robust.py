"""Robustness of stations (cbopt.robust): exact sensitivities and the Monte-Carlo study."""

import json
import math

import numpy as np
import pytest

from cbopt import cb_system
from cbopt.cli import main
from cbopt.equilibria import circling, equilibria
from cbopt.robot import RobotModel
from cbopt.robust.montecarlo import fraction
from cbopt.robust.sensitivity import sensitivity, stable_alpha_interval
from cbopt.simulate import simulate
from cbopt.stability import stability

GRAPH = "1>2,2>3,3>1,4>1"
ALPHA = np.array([math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])


def _spectrum(alpha, like):
    """Stability spectrum of the equilibrium nearest tau = 0, matched to `like`."""
    e = min(
        (e for e in equilibria(cb_system(GRAPH, alpha)) if e.exists and e.kind != "rectilinear"),
        key=lambda e: abs(math.remainder(e.tau, math.pi)),
    )
    v = stability(e).eigenvalues_tau
    return np.array([v[np.argmin(np.abs(v - x))] for x in like])


def test_eigenvalue_sensitivities_equal_finite_differences():
    eq = circling(cb_system(GRAPH, ALPHA))
    sens = sensitivity(eq)
    base = stability(eq).eigenvalues_tau
    order = [int(np.argmin(np.abs(sens.eigenvalues_tau - b))) for b in base]
    h = 1e-5
    for k in range(4):
        e = np.eye(4)[k] * h
        fd = (_spectrum(ALPHA + e, base) - _spectrum(ALPHA - e, base)) / (2 * h)
        assert np.abs(fd - sens.d_eigenvalues_d_alpha[order, k]).max() < 1e-6


def test_lag_and_mu_sensitivities():
    eq = circling(cb_system(GRAPH, ALPHA))
    sens = sensitivity(eq)
    # agent 4 trails its target by 2 alpha_4; a cycle error spreads over tau = sum / 3
    assert np.allclose(sens.lag, 2 * ALPHA)
    assert np.allclose(sens.d_lag_d_alpha[3], [-2 / 3, -2 / 3, -2 / 3, 2])
    assert np.allclose(sens.d_lag_d_alpha[0], [4 / 3, -2 / 3, -2 / 3, 0])
    assert np.allclose(sens.transverse_t, -1.0) and np.allclose(sens.d_transverse_d_mu_error, -1)


def test_stable_interval_of_the_branch_agent_is_its_closed_form():
    # agent 4's station exists while sin(alpha_4) > 0 and is stable while cos(alpha_4) > 0
    lo, hi = stable_alpha_interval(circling(cb_system(GRAPH, ALPHA)), 3)
    assert lo == pytest.approx(-math.pi / 6, abs=1e-5) and hi == pytest.approx(
        math.pi / 3, abs=1e-5
    )


def test_wilson_interval():
    f = fraction([True] * 8 + [False] * 2)
    # closed form: (p + z^2/2n -+ z sqrt(p q / n + z^2 / 4n^2)) / (1 + z^2 / n)
    assert (f["low"], f["high"]) == pytest.approx((0.4901625, 0.9433178), abs=1e-6)


def test_cli_robust_matches_an_independent_loop(tmp_path, capsys):
    args = ["robust", "--graph", GRAPH, "--alpha", "pi/3,pi/4,5*pi/12,pi/6", "--u-max", "1.9",
            "--noise", "0.08", "--noise-dt", "0.5", "--alpha-error", "0.05", "--mu-error", "0.2",
            "--runs", "4", "--tol", "0.08", "--t-final", "12", "--transient", "6",
            "--results", str(tmp_path), "--json"]  # fmt: skip
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    level = out["levels"][0]
    eq = circling(cb_system(GRAPH, ALPHA))
    t = np.linspace(0, 12, 121)
    held, peaks = [], []
    for seed in range(4):
        rng = np.random.default_rng([seed, 1])
        da, dm = rng.uniform(-1, 1, 4) * 0.05, rng.uniform(-1, 1, 4) * 0.2
        robot = RobotModel(u_max=1.9, saturation="hard", noise=0.08, noise_dt=0.5, seed=seed,
                           alpha_error=tuple(da), mu_error=tuple(dm))  # fmt: skip
        traj = simulate(cb_system(GRAPH, ALPHA), eq.full_state(), t, robot=robot,
                        collision_distance=1e-2)  # fmt: skip
        keep = traj.time >= 6
        dth = np.abs(np.angle(np.exp(1j * (traj.theta[keep] - eq.theta))))
        drt = np.abs(traj.rho[keep] / traj.rho[keep][:, [0]] - eq.rho_tilde)
        held.append(bool(np.maximum(dth, drt).max() <= 0.08))
        peaks.append(np.abs(traj.stats["turn_rates"]).max())
    k = sum(held) / 4
    assert level["within"]["low"] <= k <= level["within"]["high"]
    assert level["within"]["fraction"] == k
    assert level["peak_u"] == pytest.approx(max(peaks), rel=1e-9) and max(peaks) <= 1.9
    assert "stable_alpha_interval" in out["small_signal"]


def test_small_signal_refuses_what_the_theory_does_not_cover():
    from cbopt.robot import RobotModelError
    from cbopt.robust.study import small_signal

    system = cb_system(GRAPH, ALPHA)
    with pytest.raises(RobotModelError, match="unit speed"):
        small_signal(system, "circling", [1.0, 1.0, 1.0, 1.1])
    assert small_signal(system, "circling", [1.0] * 4)["stable_alpha_interval"]["4"][0] < 0
    # Fig 2b's station turns at 2 sin(pi/3) = 1.732 at rho_ref = 1
    assert small_signal(system, "circling", u_max=1.8)["turn_rate"] == pytest.approx(3**0.5)
    with pytest.raises(RobotModelError, match="saturated"):
        small_signal(system, "circling", u_max=1.7)
    with pytest.raises(RobotModelError, match="hard"):
        small_signal(system, "circling", u_max=5.0, saturation="smooth")
