"""Tests for cbopt.steering: transient station placement and feedback station holding.

References, best first: closed forms (stations and lags, the general
branch block and its d/d alpha_b column, the branch eigenvalues), independent
computations (a numpy model of paper eqs. 1 and 6 integrated by scipy's
solve_ivp, station errors and lags recomputed from positions, numpy eigenvalues,
scipy's continuous-time Riccati solver), then agreement between cbopt's own
methods (NLP prediction vs `cbopt.simulate`, python-control's poles vs numpy's).
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from matplotlib.figure import Figure
from scipy.integrate import solve_ivp
from scipy.linalg import solve_continuous_are

from cbopt import ParameterError, cb_system
from cbopt.plotting import (
    feedback_demo,
    plot_feedback,
    plot_steering,
    save_feedback_figure,
    save_steering_figure,
)
from cbopt.steering import (
    ShootingOptions,
    branch_station,
    corotating_positions,
    heading_model,
    hold_station,
    station_error,
    station_state,
    steer_to_station,
    write_summary,
)

PI = math.pi
FIG2B = ("1>2,2>3,3>1,4>1", [PI / 3, PI / 4, 5 * PI / 12, PI / 6])
RTOL = 1e-8  # the NLP's CVODES tolerance (steer_to_station's default)


# ------------------------------------------------------- independent model
def _shape(x: np.ndarray, targets: np.ndarray):
    """kappa, theta, rho of every arc from a flat full state (paper eq. 3), numpy."""
    s = x.reshape(-1, 3)
    d = s[targets, :2] - s[:, :2]
    los = np.arctan2(d[:, 1], d[:, 0])
    return los - s[:, 2], los + PI - s[targets, 2], np.hypot(d[:, 0], d[:, 1])


def _rhs(x, alpha, mu, targets):
    """Unicycles with the CB law (paper eqs. 1 and 6), written from the paper."""
    kappa, theta, rho = _shape(x, targets)
    u = mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho
    phi = x.reshape(-1, 3)[:, 2]
    return np.column_stack([np.cos(phi), np.sin(phi), u]).ravel()


def _errors(x, b, theta_star, rt_star, targets, ref=0):
    """Station error (theta, rho_tilde) of agent b, recomputed here."""
    _, theta, rho = _shape(x, targets)
    d = np.angle(np.exp(1j * (theta[b] - theta_star)))
    return np.array([d, rho[b] / rho[ref] - rt_star])


def _wrapped(a):
    return np.angle(np.exp(1j * np.asarray(a)))


# ---------------------------------------------------------------- stations
def test_station_alpha_lag_and_margin_follow_the_closed_forms():
    s = cb_system(*FIG2B)
    st = branch_station(s, 4, lag=math.radians(200.0))
    a1, ab = PI / 3, math.radians(100.0)
    assert st.alpha == pytest.approx(ab, abs=1e-15)
    assert st.theta == pytest.approx(PI - ab, abs=1e-12)
    assert st.rho_tilde == pytest.approx(math.sin(ab) / math.sin(a1), abs=1e-12)
    # general branch block (tau = 0): complex pair with real part trace/2
    trace = -(math.sin(a1) / math.sin(ab)) * math.cos(ab)
    assert st.margin == pytest.approx(-trace / 2, abs=1e-9)
    assert st.margin == pytest.approx(-0.0764, abs=5e-5)
    # the lag, recomputed from positions about the circle's centre
    x = st.equilibrium.full_state()
    pos = corotating_positions(st, x)[0]
    assert np.hypot(*pos[0]) == pytest.approx(1 / (2 * math.sin(a1)), abs=1e-12)
    assert pos[0, 1] == pytest.approx(0.0, abs=1e-12)
    lag = np.mod(-np.arctan2(pos[3, 1], pos[3, 0]), 2 * PI)
    assert lag == pytest.approx(math.radians(200.0), abs=1e-12)
    assert np.allclose(station_error(st, x), 0.0, atol=1e-12)


def test_station_for_clockwise_circling_and_by_alpha():
    s = cb_system("1>2,2>3,3>1,4>1", [-a for a in FIG2B[1]])
    st = branch_station(s, 4, lag=math.radians(200.0))
    assert st.sense == "cw"
    assert st.alpha == pytest.approx(-math.radians(100.0))
    assert branch_station(s, 4, alpha=st.alpha).lag == pytest.approx(st.lag, abs=1e-12)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"label": 1, "lag": 1.0}, "on the cycle"),
        ({"label": 4, "lag": 7.0}, "lag must be"),
        ({"label": 4, "lag": 1.0, "alpha": 0.5}, "exactly one"),
    ],
)
def test_station_input_errors(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        branch_station(cb_system(*FIG2B), **kwargs)


# -------------------------------------------------------- transient steering
# (u_max, safety distance, which constraint binds): the start (d_theta, d_rho_tilde)
# = (1.5, -0.3) off Fig 2b's 60-deg station, three time units to arrive.
CASES = {"u_bound_active": (1.78, 0.25, "u"), "safety_active": (2.0, 0.254, "rho")}


@pytest.fixture(scope="module", params=list(CASES))
def steered(request):
    u_max, d_safe, active = CASES[request.param]
    s = cb_system(*FIG2B)
    st = branch_station(s, 4, alpha=PI / 6)
    x0 = station_state(st, (1.5, -0.3))
    res = steer_to_station(
        s, 4, x0, st, 3.0, u_max=u_max, safety_distance=d_safe, options=ShootingOptions(segments=10)
    )
    return res, x0, active


def test_steering_meets_every_constraint_on_the_verification_grid(steered):
    res, _, active = steered
    assert res.success, res.message
    assert res.stats["ipopt_success"] and res.stats["max_gap"] < 1e-8
    assert res.alpha[-1] == res.station.alpha  # the final segment holds the station
    assert res.open_loop_error > 10 * res.tol  # constant alpha* would not arrive in time
    sim = res.simulated_samples()
    targets = np.asarray(res.system.graph.targets)
    mu = np.asarray(res.system.mu)
    # |u_4| and every arc recomputed from the simulated states, segment by segment
    u_abs, rho_min = [], []
    for traj, a in zip(res.simulated, res.alpha, strict=True):
        alpha = np.array([*res.system.alpha[:3], a])
        assert traj.system.alpha == tuple(alpha)  # only agent 4's alpha is scheduled
        for x in traj.states.reshape(len(traj.time), -1):
            kappa, theta, rho = _shape(x, targets)
            u = mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho
            u_abs.append(abs(u[3]))
            rho_min.append(rho.min())
    assert len(u_abs) == 10 * 17
    assert max(u_abs) <= res.u_max * (1 + 1e-9)
    assert min(rho_min) >= res.safety_distance
    assert sim["clearance"].min() >= res.safety_distance
    assert max(u_abs) == pytest.approx(res.max_abs_u, abs=1e-12)
    st = res.station
    err = _errors(sim["states"][-1].ravel(), 3, st.theta, st.rho_tilde, targets)
    assert np.hypot(*err) <= res.tol
    assert abs(_wrapped(_shape(sim["states"][-1].ravel(), targets)[0][3] - st.alpha)) <= res.tol
    # the constraint that shapes the schedule binds at the NLP's back-off bound
    if active == "u":
        assert res.stats["nlp_max_abs_u"] == pytest.approx(res.u_max * 0.99, rel=1e-6)
    else:
        assert res.stats["nlp_min_rho"] == pytest.approx(res.safety_distance * 1.01, rel=1e-6)


def test_steering_prediction_agrees_with_the_independent_simulation(steered):
    res, _, _ = steered
    # CVODES at rtol 1e-8 in the NLP, 1e-10 in the check: agreement to ~1e3 rtol
    assert res.final_mismatch < 1e3 * RTOL
    assert abs(res.simulated_error - res.predicted_error) < 1e3 * RTOL
    # at each segment's end the NLP's last path point matches the simulation
    for k, traj in enumerate(res.simulated):
        j = 5 * k + 4  # samples per segment: its start, then 4 path points
        assert res.predicted_time[j] == pytest.approx(traj.time[-1])
        assert np.max(np.abs(res.predicted_states[j] - traj.states[-1])) < 1e3 * RTOL


def test_steering_schedule_replayed_by_scipy(steered):
    res, x0, _ = steered
    targets = np.asarray(res.system.graph.targets)
    mu = np.asarray(res.system.mu)
    x = x0.copy()
    for a, t0, t1 in zip(res.alpha, res.segment_times[:-1], res.segment_times[1:], strict=True):
        alpha = np.array([*res.system.alpha[:3], a])
        sol = solve_ivp(
            lambda t, y, al=alpha: _rhs(y, al, mu, targets),
            (t0, t1),
            x,
            method="DOP853",
            rtol=1e-11,
            atol=1e-12,
        )
        x = sol.y[:, -1]
    assert np.max(np.abs(x - res.simulated[-1].final_state)) < 1e-6
    st = res.station
    err = _errors(x, 3, st.theta, st.rho_tilde, targets)
    assert np.hypot(*err) == pytest.approx(res.simulated_error, abs=1e-6)
    assert res.final_lag == pytest.approx(st.lag, abs=2 * res.tol)


def test_steering_rejects_a_start_inside_the_safety_distance():
    s = cb_system(*FIG2B)
    st = branch_station(s, 4, alpha=PI / 6)
    x0 = station_state(st, (1.5, -0.3))
    with pytest.raises(ParameterError, match="safety distance"):
        steer_to_station(s, 4, x0, st, 3.0, u_max=2.0, safety_distance=0.3)
    with pytest.raises(ParameterError, match="alpha_limits"):
        steer_to_station(s, 4, x0, st, 3.0, u_max=2.0, safety_distance=0.1, alpha_limits=(1, 2))


def test_steering_rejects_a_station_inside_the_safety_distance():
    # Fig 2b's cycle circles rigidly; the 140 deg station of agent 4 sits next to
    # agent 3 (the cycle agents' positions do not depend on agent 4's schedule)
    s = cb_system(*FIG2B)
    start = branch_station(s, 4, alpha=PI / 6).equilibrium.full_state()
    target = branch_station(s, 4, lag=math.radians(140.0))
    pos = target.equilibrium.full_state().reshape(-1, 3)[:, :2]
    gap = np.linalg.norm(pos[:3] - pos[3], axis=1)  # independent: the equilibrium itself
    nearest = int(np.argmin(gap))
    assert gap[nearest] < 0.2
    with pytest.raises(ParameterError, match=rf"lies {gap[nearest]:.3g} from agent {nearest + 1}"):
        steer_to_station(
            s, 4, start, target, 6.0, u_max=3.0, safety_distance=0.2, options=ShootingOptions(4)
        )
    # below that gap the request is admitted: the check is the station's, not a blanket refusal
    # (a few IPOPT iterations show the NLP is built and run; solving it is not the point)
    res = steer_to_station(
        s,
        4,
        start,
        target,
        6.0,
        u_max=3.0,
        safety_distance=0.05,
        options=ShootingOptions(segments=4, ipopt_options={"ipopt.max_iter": 3}),
    )
    assert res.station.lag == target.lag
    assert res.stats["ipopt_status"] == "Maximum_Iterations_Exceeded"


def test_string_labels_name_int_agents():
    s = cb_system(*FIG2B)
    by_int, by_str = branch_station(s, 4, alpha=PI / 6), branch_station(s, "4", alpha=PI / 6)
    assert by_str.label == 4
    assert (by_str.alpha, by_str.lag, by_str.margin) == (by_int.alpha, by_int.lag, by_int.margin)


# ------------------------------------------------------------- feedback
@pytest.fixture(scope="module")
def held():
    s = cb_system(*FIG2B)
    lag = math.radians(200.0)
    return {d: hold_station(s, 4, lag, design=d, t_final=60.0) for d in ("shape", "heading")}


def test_block_and_input_column_are_the_closed_forms(held):
    res = held["shape"]
    ab, a1 = math.radians(100.0), PI / 3
    theta, rt = PI - ab, math.sin(ab) / math.sin(a1)
    block = [
        [math.cos(theta) / rt, -(math.sin(ab) + math.sin(theta)) / rt**2],
        [math.sin(theta), 0],
    ]
    assert np.allclose(res.a_b, block, atol=1e-12)
    # d/d alpha_b of paper eqs. 13-14 at fixed (theta, rho_tilde)
    assert np.allclose(res.b_b, [math.cos(ab) / rt, math.sin(ab)], atol=1e-12)
    assert res.open_loop_eigenvalues.real.max() == pytest.approx(-res.station.margin, abs=1e-12)


@pytest.mark.parametrize("design", ["shape", "heading"])
def test_feedback_holds_the_unstable_station_and_the_open_loop_drifts(held, design):
    res = held[design]
    assert res.success, res.message
    assert res.final_error < 1e-3
    assert res.initial_error == pytest.approx(math.hypot(0.02, 0.02), rel=1e-9)
    assert res.open_final_error > 10 * res.initial_error
    assert res.open_loop.status == "success"
    lo, hi = res.alpha_limits
    assert np.all((res.closed_alpha >= lo) & (res.closed_alpha <= hi))
    # errors recomputed from the closed-loop positions
    targets = np.asarray(res.station.equilibrium.system.graph.targets)
    st = res.station
    e = _errors(res.closed_states[-1].ravel(), 3, st.theta, st.rho_tilde, targets)
    assert np.hypot(*e) == pytest.approx(res.final_error, abs=1e-12)


@pytest.mark.parametrize("design", ["shape", "heading"])
def test_closed_loop_poles_and_gain_against_numpy_and_scipy(held, design):
    res = held[design]
    a, b = res.design_a, res.design_b[:, None]
    poles = np.linalg.eigvals(a + b @ res.gain[None, :])
    assert np.all(poles.real < 0)
    assert np.allclose(np.sort_complex(poles), np.sort_complex(res.closed_loop_poles), atol=1e-12)
    assert np.allclose(np.sort_complex(poles), np.sort_complex(res.lqr_poles), atol=1e-9)
    s = solve_continuous_are(a, b, res.q, res.r)
    k = np.linalg.solve(res.r, b.T @ s).ravel()
    assert np.allclose(res.gain, -k, atol=1e-9)
    assert np.allclose(res.riccati, s, atol=1e-9)


def test_heading_lag_poles_predict_the_nonlinear_decay(held):
    """The shape design's true decay is set by the heading lag, not its design poles."""
    for res in held.values():
        a3, b3 = heading_model(res.a_b, res.b_b, mu=1.0)
        g3 = np.r_[res.gain, 0.0][:3]
        assert np.allclose(
            np.sort_complex(np.linalg.eigvals(a3 + np.outer(b3, g3))),
            np.sort_complex(res.heading_poles),
        )
        err = np.hypot(*res.closed_error[:, :2].T)
        keep = (res.time >= 5.0) & (err > 1e-7)  # above the integration noise floor
        t, e = res.time[keep], err[keep]
        period = 2 * PI / np.abs(res.heading_poles.imag).max()
        starts = np.arange(t[0], t[-1] - period, period)
        peaks = np.array([e[(t >= a) & (t < a + period)].max() for a in starts])
        slope = np.polyfit(starts, np.log(peaks), 1)[0]
        assert slope == pytest.approx(res.heading_poles.real.max(), rel=0.3)
    shape = held["shape"]
    assert shape.heading_poles.real.max() > 0.2 * shape.closed_loop_poles.real.max()


def test_closed_loop_model_matches_an_independent_integration(held):
    res = held["heading"]
    st = res.station
    eq = st.equilibrium
    targets = np.asarray(eq.system.graph.targets)
    mu = np.asarray(eq.system.mu)
    lo, hi = res.alpha_limits

    def rhs(t, x):
        kappa, theta, rho = _shape(x, targets)
        e = [_wrapped(theta[3] - st.theta), rho[3] / rho[0] - st.rho_tilde]
        e.append(_wrapped(kappa[3] - st.alpha))
        alpha = np.array(eq.system.alpha)
        alpha[3] = np.clip(st.alpha + res.gain @ np.array(e), lo, hi)
        return _rhs(x, alpha, mu, targets)

    x0 = res.closed_states[0].ravel()
    sol = solve_ivp(rhs, (0.0, 20.0), x0, t_eval=res.time[res.time <= 20.0], rtol=1e-11, atol=1e-12)
    k = sol.y.shape[1]
    assert np.max(np.abs(sol.y.T - res.closed_states[:k].reshape(k, -1))) < 1e-6


def test_saturated_feedback_stays_within_its_limits():
    s = cb_system(*FIG2B)
    st = branch_station(s, 4, lag=math.radians(200.0))
    lim = (st.alpha - 0.05, st.alpha + 0.05)
    res = hold_station(s, 4, st, design="heading", alpha_limits=lim, perturbation=(0.1, 0.05),
                       t_final=40.0, samples=401)  # fmt: skip
    assert np.all((res.closed_alpha >= lim[0] - 1e-15) & (res.closed_alpha <= lim[1] + 1e-15))
    assert res.stats["saturated_fraction"] > 0.0
    assert res.success, res.message


# --------------------------------------------------------------- figures
@pytest.mark.parametrize("steered", ["u_bound_active"], indirect=True)  # one case is enough
def test_figures_and_summaries_are_written(steered, held, tmp_path):
    res = steered[0]
    fig = plot_steering(res, Figure(figsize=(12, 7)))
    assert len(fig.axes) == 6
    path = save_steering_figure(res, tmp_path / "steer.png")
    assert path.stat().st_size > 10_000 and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    fig = plot_feedback(list(held.values()), Figure(figsize=(16, 4)))
    assert len(fig.axes) == 4
    assert save_feedback_figure(held["shape"], tmp_path / "hold.png").stat().st_size > 10_000
    summary = json.loads(write_summary(res, tmp_path / "steer.json").read_text())
    assert summary["success"] and len(summary["alpha"]) == 10
    with pytest.raises(ValueError, match="PNG"):
        save_feedback_figure(held["shape"], tmp_path / "hold.pdf")


def test_feedback_demo_writes_its_outputs(tmp_path):
    out = feedback_demo(tmp_path / "feedback")
    assert out["success"]
    assert (tmp_path / "feedback" / "feedback.png").exists()
    data = json.loads((tmp_path / "feedback" / "feedback_heading.json").read_text())
    assert data["design"] == "heading" and data["final_error"] < 1e-3


def test_downstream_agents_are_those_whose_chain_passes_through_the_agent():
    from cbopt.graph import PursuitGraph
    from cbopt.steering.shooting import _downstream

    g = PursuitGraph.from_string("1>2,2>3,3>1,4>1,5>4,6>5,7>2,8>4")
    # by hand: 5 and 8 pursue 4, 6 pursues 5; 7 hangs off 2, the cycle off nothing
    assert {g.label(i) for i in _downstream(g, g.index(4))} == {5, 6, 8}
    assert {g.label(i) for i in _downstream(g, g.index(7))} == set()
