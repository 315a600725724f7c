"""Tests for cbopt.placement: station placement on circling and pure-shape equilibria.

References, best first: closed forms (docs: theory, 'Stations and lags' and 'The general
branch block'); cbopt.equilibria's stations and cbopt.stability's exact Jacobian margins
(independent of placement's own closed forms); central finite differences; and full-state
simulation. Every placement returned is simulated: the collective starts on its circling
equilibrium with the new agent's position kicked by 1e-3 of its arc length (heading put
back on the CB manifold, so only the agent's own 2x2 block is excited); the agent must
return to its requested lag (measured as the polar angle about the circle's centre relative
to the reference agent) within 1e-4 rad, and the decay rate fitted to the station error
must match the reported margin within 10 %.

Decay-rate fit: the linearised station error of one agent is a two-exponential signal
``e(tau) = c1 exp(l1 tau) + c2 exp(l2 tau)`` (complex pair or two reals), so it obeys the
recurrence ``e[k+2] = a1 e[k+1] + a2 e[k]`` on a uniform grid; a least-squares fit of
(a1, a2) gives ``z = exp(l h)`` and ``rate = -max Re(log z)/h`` (Prony). Unlike a straight
line through log|e| this is unbiased for oscillating or nearly defective blocks. The plain
log-envelope fit is also checked on the paper's 200-deg example.
"""

import itertools
import json
import math

import numpy as np
import pytest

from cbopt import CBSystem, PursuitGraph, cb_system, on_manifold, simulate
from cbopt.cli import main
from cbopt.equilibria import circling, pure_shape, rectilinear
from cbopt.errors import CBoptError, ParameterError
from cbopt.placement import (
    branch_values,
    cover,
    place_agent,
    place_agents,
    place_pure_shape,
    place_rectilinear,
)
from cbopt.stability import stability

PI = math.pi
DEG = PI / 180
FIG2B = ("1>2,2>3,3>1", (PI / 3, PI / 4, 5 * PI / 12))
LAG_TOL = 1e-4  # converged station, rad
RATE_TOL = 0.10  # measured decay rate vs reported margin, relative
FD_STEP = 1e-6


def fig2b(sense=1):
    graph, alpha = FIG2B
    return cb_system(graph, [sense * a for a in alpha])


def wrap(x):
    return np.angle(np.exp(1j * np.asarray(x, dtype=float)))


# --------------------------------------------------------------- simulation helpers
def simulate_station(system, label, margin, kick=1e-3, h=0.05):
    """Kick `label` off its circling station and measure its lag behind the reference.

    Returns tau (= t / rho_ref, rho_ref = 1 here) and the measured lag, both arrays.
    """
    g = system.graph
    b, ref = g.index(label), g.components[0].reference
    x = circling(system).full_state().reshape(-1, 3)
    los = x[g.targets[b], :2] - x[b, :2]  # kick 1e-3 of the arc, 30 deg off the line of sight
    c, s = math.cos(PI / 6), math.sin(PI / 6)
    x[b, :2] += kick * np.array([[c, -s], [s, c]]) @ los
    x0 = on_manifold(system, x.reshape(-1))
    t = np.arange(0.0, min(60.0, 16.0 / margin), h)
    traj = simulate(system, x0, t, rtol=1e-11, atol=1e-13)
    assert traj.status == "success", traj.message
    rho_ref = traj.rho[:, ref]
    assert np.ptp(rho_ref) < 1e-8 and abs(rho_ref[0] - 1) < 1e-12
    s_ref = math.sin(system.alpha[ref])
    sense, radius = math.copysign(1.0, s_ref), 1.0 / (2 * abs(s_ref))
    pos, phi = traj.positions, traj.states[:, ref, 2]
    centre = pos[:, ref] + sense * radius * np.column_stack([-np.sin(phi), np.cos(phi)])
    rel = pos - centre[:, None, :]
    psi = np.arctan2(rel[..., 1], rel[..., 0])
    lag = np.mod(sense * (psi[:, ref] - psi[:, b]), 2 * PI)
    return traj.time / rho_ref, lag


def prony_rate(tau, err, floor=1e-9):
    """Decay rate of a two-exponential signal (see the module docstring)."""
    n = int(np.nonzero(np.abs(err) > floor)[0].max()) + 1
    e = err[:n]
    a = np.column_stack([e[1:-1], e[:-2]])
    coef = np.linalg.lstsq(a, e[2:], rcond=None)[0]
    z = np.roots([1.0, -coef[0], -coef[1]]).astype(complex)
    return -float(np.max(np.log(z).real)) / (tau[1] - tau[0])


def envelope_rate(tau, err):
    """Slope of log|e| through its local maxima (the plain log fit), for oscillating e."""
    a = np.abs(err)
    peak = np.nonzero((a[1:-1] > a[:-2]) & (a[1:-1] >= a[2:]) & (a[1:-1] > 1e-8))[0] + 1
    return -np.polyfit(tau[peak], np.log(a[peak]), 1)[0]


def assert_holds_station(system, label, target_lag_ref, margin):
    tau, lag = simulate_station(system, label, margin)
    err = wrap(lag - target_lag_ref)
    assert np.abs(err).max() > 1e-5  # the kick moved it
    assert abs(err[-1]) < LAG_TOL
    rate = prony_rate(tau, err)
    assert abs(rate - margin) < RATE_TOL * margin, (rate, margin)
    return tau, err


# ----------------------------------------------------------------- one agent
def test_fig2b_200deg_chooses_the_stable_parent():
    s = fig2b()
    p = place_agent(s, 4, 200 * DEG)
    assert p.success and p.pursues == 3
    assert p.alpha == pytest.approx(25 * DEG, abs=1e-9)
    assert p.margin == pytest.approx(0.929, abs=5e-4)
    assert p.lag_ref == pytest.approx(200 * DEG, abs=1e-9)
    by_parent = {c.parent: c for c in p.candidates}
    assert set(by_parent) == {1, 2, 3}  # every agent tried, with its own record
    assert by_parent[1].exact_alpha == pytest.approx(100 * DEG)
    assert by_parent[1].exact_margin == pytest.approx(-0.076, abs=5e-4)
    assert by_parent[3].exact_alpha == pytest.approx(25 * DEG)
    for c in p.candidates:
        assert c.status and isinstance(c.feasible, bool) and c.margin >= -1e-8
    # independent references: the equilibrium's station and the exact-Jacobian margin
    eq = circling(p.system)
    assert eq.stations[4].lag_ref == pytest.approx(200 * DEG, abs=1e-9)
    assert eq.stations[3].lag_ref == pytest.approx(150 * DEG, abs=1e-9)
    assert stability(eq).agents[4].margin == pytest.approx(p.margin, abs=1e-9)
    tau, err = assert_holds_station(p.system, 4, 200 * DEG, p.margin)
    assert abs(envelope_rate(tau, err) - p.margin) < RATE_TOL * p.margin


def test_infeasible_message_names_the_binding_constraint_and_what_works():
    p = place_agent(fig2b(), 4, 200 * DEG, parents=[1])
    assert not p.success
    assert (
        "lag 200 deg behind 1 needs alpha 100 deg via 1 (margin -0.076); "
        "via 3, alpha 25 deg gives margin 0.929" in p.message
    )
    assert p.message.startswith("margin >= 0 binds")
    assert p.margin >= -1e-8  # the compromise returned still meets min_margin


def test_min_margin_beyond_reach_reports_the_best_achievable():
    p = place_agent(fig2b(), 4, 200 * DEG, min_margin=1.3)
    assert not p.success
    assert "best achievable at this station: via 3, alpha 25 deg gives margin 0.929" in p.message
    peak = math.sqrt(2) * math.sin(PI / 3)  # the margin ceiling of any agent on this circle
    assert f"{peak:.4f}" in p.message


def test_alpha_bounds_bind():
    p = place_agent(fig2b(), 4, 200 * DEG, parents=[3], alpha_bounds=(0.0, 20 * DEG))
    assert not p.success and p.message.startswith("alpha_bounds binds")
    assert p.alpha == pytest.approx(20 * DEG, abs=1e-8)
    with pytest.raises(ParameterError, match="half range"):
        place_agent(fig2b(), 4, 200 * DEG, alpha_bounds=(-1.0, -0.5))


@pytest.mark.parametrize(
    ("sense", "lag_deg", "behind"),
    [(1, 20, None), (1, 330, None), (-1, 200, None), (-1, 100, 2), (1, 10, 3)],
)
def test_placement_matches_equilibrium_stability_and_simulation(sense, lag_deg, behind):
    s = fig2b(sense)
    p = place_agent(s, 4, lag_deg * DEG, behind=behind, min_margin=0.05)
    assert p.success, p.message
    eq = circling(p.system)
    base = 0.0 if behind is None else eq.stations[behind].lag_ref
    target = (base + lag_deg * DEG) % (2 * PI)
    assert wrap(eq.stations[4].lag_ref - target) == pytest.approx(0, abs=1e-9)
    assert np.sign(math.sin(p.alpha)) == sense  # exists: same sign as the collective
    assert stability(eq).agents[4].margin == pytest.approx(p.margin, abs=1e-9)
    assert p.margin >= 0.05 - 1e-9
    assert_holds_station(p.system, 4, target, p.margin)


def test_sensitivities_match_central_differences():
    s = fig2b()
    p = place_agent(s, 4, 200 * DEG)

    def lag_and_margin(alpha):
        eq = circling(s.with_agent(4, p.pursues, alpha))
        return eq.stations[4].lag, stability(eq).agents[4].margin

    (l_hi, m_hi), (l_lo, m_lo) = (
        lag_and_margin(p.alpha + FD_STEP),
        lag_and_margin(p.alpha - FD_STEP),
    )
    assert p.sensitivities["lag"] == pytest.approx((l_hi - l_lo) / (2 * FD_STEP), rel=1e-6)
    assert p.sensitivities["margin"] == pytest.approx((m_hi - m_lo) / (2 * FD_STEP), rel=1e-5)
    # the vectorised closed forms agree on both sides of the real/complex switch
    for alpha in (5 * DEG, 15 * DEG, 30 * DEG, 80 * DEG):
        v = branch_values(alpha, PI / 3)
        eq = lambda a: circling(s.with_agent(4, 1, a))  # noqa: E731
        fd = (
            stability(eq(alpha + FD_STEP)).agents[4].margin
            - stability(eq(alpha - FD_STEP)).agents[4].margin
        ) / (2 * FD_STEP)
        assert v["d_margin"][0] == pytest.approx(fd, rel=1e-5, abs=1e-8)


def test_bad_input_raises():
    s = fig2b()
    with pytest.raises(CBoptError, match="already exists"):
        place_agent(s, 3, 1.0)
    with pytest.raises(CBoptError, match="unknown agent"):
        place_agent(s, 4, 1.0, behind=9)
    spiral = cb_system("1>2,2>3,3>1", [PI / 3, PI / 4, PI / 12])
    with pytest.raises(ParameterError, match="no circling equilibrium: the cycle's alphas sum"):
        place_agent(spiral, 4, 1.0)
    mixed = cb_system("1>2,2>1,3>1", [PI / 3, 2 * PI / 3, -0.4])
    with pytest.raises(ParameterError, match=r"sin\(alpha\) of agent 3"):
        place_agents(mixed, {4: 1.0})


# ------------------------------------------------------------------ many agents
def test_chain_holds_a_station_a_single_branch_cannot():
    s = fig2b()
    single = place_agent(s, 4, 1.6 * PI, parents=[1], min_margin=0.05)
    assert not single.success and "alpha 144 deg via 1" in single.message
    r = place_agents(s, [(4, 0.8 * PI), (5, 1.6 * PI)], parents={4: 1, 5: 4}, min_margin=0.05)
    assert r.success, r.message
    assert r.agents[5].pursues == 4
    for lab in (4, 5):
        assert r.agents[lab].alpha == pytest.approx(0.4 * PI, abs=1e-8)
    report = stability(circling(r.system))
    for lab in (4, 5):
        a = r.agents[lab]
        assert report.agents[lab].margin == pytest.approx(a.margin, abs=1e-9)
        assert_holds_station(r.system, lab, a.target_lag_ref, a.margin)


def test_place_agents_with_separation_and_free_parents():
    s = fig2b()
    r = place_agents(
        s, {4: 200 * DEG, 5: 300 * DEG, 6: 30 * DEG}, min_margin=0.1, min_separation=10 * DEG
    )
    assert r.success, r.message
    assert r.smallest_gap >= 10 * DEG - 1e-9
    assert r.tried and all("status" in t and "rule" in t for t in r.tried)
    eq = circling(r.system)
    for lab, a in r.agents.items():
        assert eq.stations[lab].lag_ref == pytest.approx(a.target_lag_ref, abs=1e-7)
        assert a.margin >= 0.1 - 1e-8
        assert a.d_lag_d_alpha == pytest.approx(2.0)
        assert_holds_station(r.system, lab, a.target_lag_ref, a.margin)


def test_separation_that_cannot_hold_is_reported():
    r = place_agents(fig2b(), {4: 200 * DEG, 5: 205 * DEG}, min_separation=10 * DEG)
    assert not r.success
    assert "separation 10 deg from" in r.message


def _best_split(arcs, k):
    """Independent enumeration of every split n_1 + ... = k of the new agents."""
    best = 0.0
    for split in itertools.product(range(k + 1), repeat=len(arcs)):
        if sum(split) == k:
            best = max(best, min(a / (n + 1) for a, n in zip(arcs, split, strict=True)))
    return best


def test_coverage_reaches_the_max_min_gap():
    s = fig2b()
    stations = sorted(st.lag_ref for st in circling(s).stations.values())
    assert np.degrees(stations) == pytest.approx([0, 150, 240])
    arcs = np.diff([*stations, 2 * PI])
    best = _best_split(arcs, 6)
    assert math.degrees(best) == pytest.approx(37.5)
    r = cover(s, 6, min_margin=0.1)
    assert r.success, r.message
    assert abs(r.smallest_gap - best) < 1e-6
    lags = np.sort([st.lag_ref for st in circling(r.system).stations.values()])
    assert np.diff([*lags, lags[0] + 2 * PI]).min() == pytest.approx(r.smallest_gap, abs=1e-9)
    report = stability(circling(r.system))
    for lab, a in r.agents.items():
        assert a.margin >= 0.1 - 1e-8
        assert report.agents[lab].margin == pytest.approx(a.margin, abs=1e-9)
        assert_holds_station(r.system, lab, a.lag_ref, a.margin)


def _sub_collective(system, label):
    """The cycle plus `label`'s chain to it: the agent's motion depends on nothing else."""
    g = system.graph
    keep = set(g.components[0].cycle)
    i = g.index(label)
    while i not in keep:
        keep.add(i)
        i = g.targets[i]
    idx = sorted(keep)
    edges = [(g.label(i), g.label(g.targets[i])) for i in idx]
    return CBSystem(
        PursuitGraph.from_edges(edges),
        tuple(system.alpha[i] for i in idx),
        tuple(system.mu[i] for i in idx),
    )


def test_thousand_agent_placement_solves_in_few_iterations():
    s = fig2b()
    k = 1000
    step = 2 * PI / (k + 1)
    lags = np.arange(1, k + 1) * step
    for st in circling(s).stations.values():  # keep clear of the cycle's own stations
        lags = lags[np.abs(wrap(lags - st.lag_ref)) > 0.6 * step]
    r = place_agents(
        s, [(10 + j, lag) for j, lag in enumerate(lags)], min_margin=0.1, min_separation=0.25 * step
    )
    assert r.success, r.message
    # the work does not grow with k: 2 solves of 27 to 30 IPOPT iterations in all for
    # 250, 500 and 1000 agents (speed itself is `cbopt bench`'s placement rows)
    assert r.stats["solves"] <= 3
    assert r.stats["iterations"] <= 60
    margins = np.array([a.margin for a in r.agents.values()])
    assert margins.min() >= 0.1 - 1e-8
    eq = circling(r.system)
    errors = [abs(wrap(eq.stations[lab].lag_ref - a.target_lag_ref)) for lab, a in r.agents.items()]
    assert max(errors) < 1e-7
    chained = [lab for lab, a in r.agents.items() if a.pursues not in (1, 2, 3)]
    assert chained  # small lags need chains to keep margin >= 0.1
    for lab in (chained[0], chained[len(chained) // 2], 10 + len(lags) - 1):
        sub = _sub_collective(r.system, lab)
        a = r.agents[lab]
        assert_holds_station(sub, lab, a.target_lag_ref, a.margin)


# ----------------------------------------------------------- pure shape, rectilinear
def test_pure_shape_least_squares_and_residual():
    s = cb_system("1>2,2>3,3>1", [2 * PI / 3] * 3)  # Fig 2c's cycle, tau_1 = pi/3
    tau = pure_shape(s, 1).tau
    alpha0 = 1.9
    rho0 = math.sin(alpha0 - tau) / math.sin(2 * PI / 3 - tau)
    theta0 = PI - alpha0 + 2 * tau
    p = place_pure_shape(s, 4, rho0, theta0, 1, 1)
    assert p.success and p.alpha == pytest.approx(alpha0, abs=1e-7) and p.error < 1e-7
    eq = pure_shape(p.system, 1)
    assert eq.exists and eq.stations[4].rho_tilde == pytest.approx(rho0, abs=1e-9)
    assert stability(eq).agents[4].margin == pytest.approx(p.margin, abs=1e-9)
    # both values cannot be met with one parameter: residual reported
    q = place_pure_shape(s, 4, rho0 + 0.3, theta0, 1, 1)
    assert q.success and q.error > 0.05 and "cannot meet both" in q.message
    rho, th = q.station["rho_tilde"], q.station["theta"]
    assert q.error == pytest.approx(
        math.sqrt((rho - rho0 - 0.3) ** 2 + 2 * (1 - math.cos(th - theta0))), rel=1e-9
    )

    def station(alpha):
        eq = pure_shape(s.with_agent(4, 1, alpha), 1)
        return eq.stations[4].rho_tilde, stability(eq).agents[4].margin

    (r_hi, m_hi), (r_lo, m_lo) = station(q.alpha + FD_STEP), station(q.alpha - FD_STEP)
    assert q.sensitivities["rho_tilde"] == pytest.approx((r_hi - r_lo) / (2 * FD_STEP), rel=1e-6)
    assert q.sensitivities["margin"] == pytest.approx((m_hi - m_lo) / (2 * FD_STEP), rel=1e-5)


def test_pure_shape_station_is_held_in_simulation():
    s = cb_system("1>2,2>3,3>1", [2 * PI / 3] * 3)
    p = place_pure_shape(s, 4, 1.0, PI / 3 + 2 * PI / 3 - 0.2, 1, 1)
    assert p.margin > 0.5
    eq = pure_shape(p.system, 1)
    x = eq.full_state().reshape(-1, 3)
    x[3, :2] += 1e-3 * np.array([0.6, 0.8])
    # the spiral expands (d rho_12/dt = lambda' = 1.5): a uniform grid in rescaled time
    tau = np.arange(0.0, 8.0 / p.margin, 0.05)
    t = np.expm1(eq.lambda_dot * tau) / eq.lambda_dot
    traj = simulate(p.system, on_manifold(p.system, x.reshape(-1)), t, rtol=1e-11, atol=1e-13)
    assert traj.status == "success", traj.message
    tau_sim = np.log(traj.rho[:, 0] / traj.rho[0, 0]) / eq.lambda_dot  # measured tau
    assert tau_sim == pytest.approx(tau, abs=1e-8)
    e_theta = wrap(traj.theta[:, 3] - p.station["theta"])
    e_rho = traj.rho[:, 3] / traj.rho[:, 0] - p.station["rho_tilde"]
    assert np.abs(e_theta).max() > 1e-4
    assert abs(e_theta[-1]) < LAG_TOL and abs(e_rho[-1]) < LAG_TOL
    for err in (e_theta, e_rho):
        assert abs(prony_rate(tau, err) - p.margin) < RATE_TOL * p.margin


def test_rectilinear_places_only_the_bearing():
    s = cb_system("1>2,2>3,3>1", [PI / 3, 4 * PI / 3, PI / 3])  # Fig 2a's cycle
    p = place_rectilinear(s, 4, 1.2 * PI, 1)
    assert p.alpha == pytest.approx(wrap(0.2 * PI))
    assert "distance is neutral" in p.message and "rho_tilde" not in p.station
    eq = rectilinear(p.system)
    assert eq.stations[4].theta == pytest.approx(wrap(1.2 * PI))
    x = eq.full_state().reshape(-1, 3)  # branch at rho_tilde = 1: rate cos(alpha)/1
    x[3, :2] += 1e-3 * np.array([0.6, 0.8])
    tau = np.arange(0.0, 12.0 / p.margin, 0.05)
    traj = simulate(p.system, on_manifold(p.system, x.reshape(-1)), tau, rtol=1e-11, atol=1e-13)
    err = wrap(traj.theta[:, 3] - p.station["theta"])
    assert abs(err[-1]) < LAG_TOL
    rho_end = traj.rho[-1, 3] / traj.rho[-1, 0]  # wherever it settled: the distance is neutral
    assert abs(prony_rate(tau, err) - p.margin / rho_end) < RATE_TOL * p.margin


# ------------------------------------------------------------------------- CLI
ARGS = ["place", "--graph", "1>2,2>3,3>1", "--alpha", "pi/3,pi/4,5*pi/12"]


def run_cli(capsys, *extra):
    code = main([*ARGS, *extra])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_json_contract(capsys):
    code, out, _ = run_cli(capsys, "--add", "4:lag=200deg", "--json")
    assert code == 0
    data = json.loads(out)
    assert {"success", "message", "agents", "solver"} <= set(data)
    assert data["success"] is True
    agent = data["agents"]["4"]
    assert {"pursues", "alpha", "lag", "margin"} <= set(agent)
    assert agent["pursues"] == 3
    assert agent["alpha"] == pytest.approx(25 * DEG)
    assert agent["lag"] == pytest.approx(200 * DEG)  # behind the reference, radians
    assert agent["margin"] == pytest.approx(0.929, abs=5e-4)
    assert set(data["solver"]) == {"status", "iterations", "time"}
    assert len(data["candidates"]) == 3
    code, out, _ = run_cli(capsys, "--add", "4:lag=50deg,behind=3", "--json")
    assert code == 0 and json.loads(out)["agents"]["4"]["lag"] == pytest.approx(200 * DEG)


def test_cli_infeasible_exit_1(capsys):
    code, out, _ = run_cli(capsys, "--add", "4:lag=200deg", "--parent", "4>1", "--json")
    assert code == 1
    data = json.loads(out)
    assert data["success"] is False
    assert "needs alpha 100 deg via 1 (margin -0.076); via 3, alpha 25 deg" in data["message"]


def test_cli_many_and_coverage(capsys):
    code, out, _ = run_cli(
        capsys,
        "--add",
        "4:lag=200deg",
        "--add",
        "5:lag=5.236",
        "--min-separation",
        "10deg",
        "--min-margin",
        "0.1",
        "--json",
    )
    data = json.loads(out)
    assert code == 0 and set(data["agents"]) == {"4", "5"}
    assert data["agents"]["5"]["lag"] == pytest.approx(5.236, abs=1e-7)
    code, out, _ = run_cli(capsys, "--coverage", "6", "--min-margin", "0.1", "--json")
    data = json.loads(out)
    assert code == 0 and len(data["agents"]) == 6
    assert data["smallest_gap"] == pytest.approx(37.5 * DEG, abs=1e-6)


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        (["--add", "4:lagg=200deg"], "bad --add"),
        (["--add", "4-200deg"], "bad --add"),
        (["--add", "4:lag=200deg,behind=9"], "unknown agent '9'"),
        (["--add", "2:lag=1"], "agent 2 already exists"),
        (["--add", "4:lag=1", "--parent", "5>1"], "not an agent given by --add"),
        (["--coverage", "3", "--add", "4:lag=1"], "--coverage"),
    ],
)
def test_cli_bad_input_exit_2(capsys, extra, needle):
    code, out, err = run_cli(capsys, *extra)
    assert code == 2 and out == ""
    assert needle in err and err.count("\n") == 1


def test_cli_non_circling_says_which_condition_fails(capsys):
    code = main(
        ["place", "--graph", "1>2,2>3,3>1", "--alpha", "pi/3,pi/4,pi/12", "--add", "4:lag=1"]
    )
    err = capsys.readouterr().err
    reason = circling(cb_system("1>2,2>3,3>1", [PI / 3, PI / 4, PI / 12])).reason
    assert code == 2 and reason in err and err.count("\n") == 1
