"""Non-ideal agents (cbopt.robot): saturation, noise, mismatch, delay, speeds."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt import _law as law
from cbopt import cb_system
from cbopt.models import GraphStructure
from cbopt.robot import RobotModel, RobotModelError
from cbopt.robot.functions import Options, robot_jacobian
from cbopt.simulate import simulate

ALPHA = [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6]
X0 = np.array([0, 0, 0, 2, 0, 1, 1, 2, 2, -1, 1, 0.0])
T = np.linspace(0.0, 10.0, 101)


@pytest.fixture(scope="module")
def fig2b():
    return cb_system("1>2,2>3,3>1,4>1", ALPHA)


@pytest.mark.parametrize("kind", ["smooth", "hard"])
def test_saturation_never_exceeded_and_matches_scipy(fig2b, kind):
    traj = simulate(fig2b, X0, T, robot=RobotModel(u_max=0.5, saturation=kind), rtol=1e-10)
    u = np.asarray(traj.stats["turn_rates"])
    assert np.max(np.abs(u)) <= 0.5 and traj.success
    # heading rates by finite differences obey the limit too (independent of the output)
    assert np.max(np.abs(np.diff(traj.states[:, :, 2], axis=0) / np.diff(T)[:, None])) <= 0.5 + 1e-9
    a, mu, tg = np.array(ALPHA), np.ones(4), np.array(fig2b.graph.targets)

    def rhs(_, x):
        m = x.reshape(-1, 3)
        robot = law.RobotLaw(u_max=0.5, saturation=kind)
        hx, hy, uu, _ = law.full_dynamics(
            law.NUMPY, m[:, 0], m[:, 1], m[:, 2], np.cos(a), np.sin(a), mu, tg, robot
        )
        return np.stack([hx, hy, uu], 1).ravel()

    ref = solve_ivp(rhs, (0, 10), X0, t_eval=T, method="DOP853", rtol=1e-13, atol=1e-13)
    assert np.abs(traj.states.reshape(len(T), -1) - ref.y.T).max() < 1e-7


def test_noise_reproducible_by_seed_and_different_across_seeds(fig2b):
    runs = [
        simulate(fig2b, X0, T, robot=RobotModel(noise=0.05, noise_dt=0.25, seed=s))
        for s in (1, 1, 2)
    ]
    assert np.array_equal(runs[0].states, runs[1].states)
    assert np.abs(runs[0].states - runs[2].states).max() > 1e-3


def test_zero_mismatch_reproduces_nominal_bit_for_bit(fig2b):
    nominal = simulate(fig2b, X0, T)
    zero = simulate(fig2b, X0, T, robot=RobotModel(alpha_error=(0.0,) * 4, mu_error=0.0))
    assert np.array_equal(nominal.states, zero.states)
    assert np.array_equal(nominal.time, zero.time)
    shifted = simulate(fig2b, X0, T, robot=RobotModel(alpha_error=0.01))
    same = simulate(fig2b.__class__(fig2b.graph, tuple(np.add(ALPHA, 0.01)), fig2b.mu), X0, T)
    assert np.array_equal(shifted.states, same.states)


def test_delay_converges_to_a_fine_step_reference(fig2b):
    robot = RobotModel(delay=0.3)
    ref = simulate(fig2b, X0, np.linspace(0, 5, 401), robot=robot, rtol=1e-11, atol=1e-13)
    errs = []
    for k in (26, 51):
        run = simulate(fig2b, X0, np.linspace(0, 5, k), robot=robot, rtol=1e-11, atol=1e-13)
        errs.append(np.abs(run.states[:: (k - 1) // 25] - ref.states[::16]).max())
    assert errs[1] < errs[0] / 8 and errs[1] < 1e-5  # about fourth order in the step


def test_speeds_simulated_and_analysis_refuses(fig2b):
    robot = RobotModel(speed=(1.0, 1.2, 0.8, 1.0))
    traj = simulate(fig2b, X0, T, robot=robot)
    step = np.linalg.norm(np.diff(traj.states[:, 1, :2], axis=0), axis=1)
    assert np.all(step <= 1.2 * 0.1 + 1e-12) and step.max() > 1.19 * 0.1
    with pytest.raises(RobotModelError, match="unit speed"):
        robot.require_analysable(4)
    with pytest.raises(RobotModelError, match="smooth"):
        RobotModel(u_max=1.0, saturation="hard").require_analysable(4)
    with pytest.raises(RobotModelError, match="smooth"):
        robot_jacobian(GraphStructure.of(fig2b.graph), Options("hard", False, False))


def test_smooth_jacobian_matches_finite_differences(fig2b):
    from cbopt.robot.functions import param_size

    st = GraphStructure.of(fig2b.graph)
    f = robot_jacobian(st, Options("smooth", False, False))
    from cbopt.robot.functions import robot_functions

    dyn = robot_functions(st, Options("smooth", False, False)).dynamics
    p = np.zeros(param_size(4))
    p[:4], p[4:8], p[16:20], p[20] = ALPHA, 1.0, 1.0, 0.7
    jac = np.asarray(f(X0, p, 0.0))
    h = 1e-6
    fd = np.column_stack(
        [
            (np.asarray(dyn(X0 + h * e, p, 0.0)) - np.asarray(dyn(X0 - h * e, p, 0.0))).ravel()
            / (2 * h)
            for e in np.eye(12)
        ]
    )
    assert np.abs(jac - fd).max() < 1e-7


@pytest.mark.parametrize(
    "kwargs",
    [{"u_max": -1.0}, {"saturation": "soft"}, {"noise": -0.1}, {"noise_dt": 0.0}, {"seed": -1},
     {"speed": (1.0, 0.0)}, {"delay": math.inf}],
)  # fmt: skip
def test_bad_models_are_refused(kwargs):
    with pytest.raises(RobotModelError):
        RobotModel(**kwargs)


def test_collision_found_as_in_the_nominal_run():
    from cbopt import random_state

    s = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    x0, t = random_state(s.graph, seed=0), np.linspace(0, 5, 11)
    nominal = simulate(s, x0, t)
    # a hard limit far above every turn rate before the collision: the same dynamics
    robot = simulate(s, x0, t, robot=RobotModel(u_max=1e6, saturation="hard"))
    assert robot.status == nominal.status == "collision"
    assert robot.collision.agents == nominal.collision.agents
    assert robot.collision.time == pytest.approx(nominal.collision.time, abs=1e-6)
    assert np.all(np.isfinite(robot.states)) and robot.collision.distance >= 1e-3
