"""Tests for many-agent placement with fixed parents (the separable NLP) at scale.

References, best first: the closed form of the circling station (corrected Prop 3.1(2): a branch
agent with bearing alpha_b lags its parent by 2 sense alpha_b, lags add along chains),
cbopt.equilibria's stations of the returned system, the eigenvalues of each agent's 2x2
block computed by numpy (det = 2 sin^2 alpha_ref, trace = -(sin alpha_ref/sin alpha_b)
cos alpha_b, the general branch block) and cbopt.stability's exact-Jacobian margins,
and agreement with the joint NLP. No timings are asserted (they belong in `cbopt bench`).
"""

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from cbopt import cb_system
from cbopt.bench.core import BenchmarkError
from cbopt.bench.placement import bench_placement_fixed, fixed_case, loop_of_1d
from cbopt.equilibria import circling
from cbopt.errors import CBoptError, GraphError, ParameterError
from cbopt.placement import AgentTable, place_agents
from cbopt.stability import stability

PI = math.pi
DEG = PI / 180
TOL = 1e-7  # rad: the station tolerance of a successful placement


def fig2b(sense=1):
    return cb_system("1>2,2>3,3>1", [sense * a for a in (PI / 3, PI / 4, 5 * PI / 12)])


def wrap(x):
    return np.angle(np.exp(1j * np.asarray(x, dtype=float)))


def block_margins(alpha_b, alpha_ref):
    """-max Re(eig) of each agent's own 2x2 block, by numpy (companion form)."""
    a = np.asarray(alpha_b, dtype=float)
    det = 2 * math.sin(alpha_ref) ** 2
    trace = -(math.sin(alpha_ref) / np.sin(a)) * np.cos(a)
    blocks = np.zeros((len(a), 2, 2))
    blocks[:, 0, 1], blocks[:, 1, 0], blocks[:, 1, 1] = -det, 1.0, trace
    return -np.linalg.eigvals(blocks).real.max(axis=1)


def station_lags(system):
    return {lab: st.lag_ref for lab, st in circling(system).stations.items()}


# ---------------------------------------------------------------- closed form
@pytest.mark.parametrize("sense", [1, -1])
def test_fixed_parents_hold_the_closed_form_station(sense):
    s = fig2b(sense)
    lag = station_lags(s)  # 0, 150, 240 deg for agents 1, 2, 3
    req = {4: 200 * DEG, 5: 300 * DEG, 6: 10 * DEG, 7: 100 * DEG}
    par = {4: 3, 5: 2, 6: 5, 7: 1}  # 6 pursues the new agent 5 (a chain)
    r = place_agents(s, req, parents=par, min_margin=0.1)
    assert r.success, r.message
    assert r.stats["method"] == "fixed parents: separable NLP"
    tgt_of = {**lag, **req}
    for lab, t in req.items():
        rel = (t - tgt_of[par[lab]]) % (2 * PI)  # lag behind the parent
        a = r.agents[lab]
        assert a.pursues == par[lab]
        assert a.alpha == pytest.approx(sense * rel / 2, abs=1e-9)
        assert a.lag == pytest.approx(rel, abs=1e-9)
        assert a.lag_ref == pytest.approx(t, abs=1e-9)
        assert a.d_lag_d_alpha == pytest.approx(2.0 * sense)
    eq = circling(r.system)  # independent: cbopt.equilibria on the returned system
    report = stability(eq)
    margins = block_margins([r.agents[lab].alpha for lab in req], s.alpha[0])
    for j, lab in enumerate(req):
        assert abs(wrap(eq.stations[lab].lag_ref - req[lab])) < 1e-9
        assert r.agents[lab].margin == pytest.approx(margins[j], abs=1e-9)
        assert report.agents[lab].margin == pytest.approx(margins[j], abs=1e-9)


def test_fixed_path_agrees_with_the_joint_nlp():
    s = fig2b()
    req = {4: 200 * DEG, 5: 300 * DEG, 6: 10 * DEG, 7: 100 * DEG}
    par = {4: 3, 5: 2, 6: 5, 7: 1}
    fast = place_agents(s, req, parents=par, min_margin=0.1)
    joint = place_agents(s, req, parents=par, min_margin=0.1, min_separation=1e-6)
    assert "method" not in joint.stats and joint.success and fast.success
    for lab in req:
        assert fast.agents[lab].alpha == pytest.approx(joint.agents[lab].alpha, abs=1e-8)


def test_thousands_of_agents_with_chains():
    system, requests, parents = fixed_case(3000, seed=3)
    r = place_agents(system, requests, parents=parents, min_margin=0.1)
    assert r.success, r.message
    assert isinstance(r.agents, AgentTable) and len(r.agents) == 3000
    cols = r.agents.columns
    assert all(np.isfinite(c).all() for c in cols.values())
    eq = circling(r.system)  # stations of all 3003 agents, by cbopt.equilibria
    labels = list(requests)
    got = np.array([eq.stations[lab].lag_ref for lab in labels])
    assert np.abs(wrap(got - np.array(list(requests.values())))).max() < TOL
    assert np.abs(wrap(got - cols["lag_ref"])).max() < 1e-9
    margins = block_margins(cols["alpha"], system.alpha[0])
    assert margins.min() >= 0.1 - 1e-8
    assert np.abs(margins - cols["margin"]).max() < 1e-9
    chained = [lab for lab in labels if parents[lab] not in (1, 2, 3)]
    assert len(chained) == 300
    base = loop_of_1d(system, dict(list(requests.items())[:200]), parents)
    assert max(abs(r.agents[lab].alpha - a) for lab, a in base.items()) < 1e-8


def test_a_long_chain_adds_lags():
    s = fig2b()
    k, step = 2000, 0.5  # agent j lags agent j-1 by 0.5 rad: many turns of the circle
    labels = list(range(10, 10 + k))
    req = {lab: (step * (j + 1)) % (2 * PI) for j, lab in enumerate(labels)}
    par = {lab: (1 if j == 0 else labels[j - 1]) for j, lab in enumerate(labels)}
    r = place_agents(s, req, parents=par, min_margin=0.1)
    assert r.success, r.message
    assert np.allclose(r.agents.columns["alpha"], step / 2, atol=1e-9)
    eq = circling(r.system)
    far = labels[-1]
    assert abs(wrap(eq.stations[far].lag_ref - step * k)) < TOL


def test_agent_table_is_a_read_only_mapping():
    r = place_agents(fig2b(), {4: 200 * DEG, 5: 300 * DEG}, parents={4: 3, 5: 2})
    assert list(r.agents) == [4, 5] and set(r.agents.keys()) == {4, 5}
    assert r.agents[5].pursues == 2 and 4 in r.agents and 9 not in r.agents
    with pytest.raises(ValueError):
        r.agents.columns["alpha"][0] = 0.0
    d = r.as_dict()
    assert d["agents"][4]["pursues"] == 3 and d["success"]


def test_threads_do_not_share_solvers():
    system, requests, parents = fixed_case(500, seed=1)

    def run(_):
        return place_agents(system, requests, parents=parents, min_margin=0.1)

    with ThreadPoolExecutor(2) as pool:
        results = list(pool.map(run, range(4)))
    assert all(r.success for r in results)
    ref = results[0].agents.columns["alpha"]
    for r in results[1:]:
        assert np.array_equal(r.agents.columns["alpha"], ref)


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("parents", "error", "needle"),
    [
        ({4: 9}, ParameterError, r"parents: unknown agent 9 \(the parent given for new agent 4\)"),
        ({9: 1}, ParameterError, "parents: unknown agent 9"),
        ({3: 1}, ParameterError, "agent 3 is not a new agent"),
        ({4: 4}, ParameterError, "cannot pursue itself"),
        ({4: 5, 5: 4}, ParameterError, "new agents form a cycle"),
    ],
)
def test_bad_parents_raise(parents, error, needle):
    with pytest.raises(error, match=needle):
        place_agents(fig2b(), {4: 1.0, 5: 2.0}, parents=parents)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_target_raises(bad):
    with pytest.raises(ParameterError, match="lag of new agent 5 is not finite"):
        place_agents(fig2b(), {4: 1.0, 5: bad}, parents={4: 1, 5: 1})


def test_other_bad_input_raises():
    s = fig2b()
    with pytest.raises(ParameterError, match="must be a number"):
        place_agents(s, {4: "north"}, parents={4: 1})
    with pytest.raises(ParameterError, match="min_separation must be finite"):
        place_agents(s, {4: 1.0}, parents={4: 1}, min_separation=-0.1)
    with pytest.raises(GraphError, match="agent 3 already exists"):
        place_agents(s, {3: 1.0}, parents={3: 1})
    with pytest.raises(CBoptError, match="no placement requests"):
        place_agents(s, {}, parents={})


def test_infeasible_station_is_reported_not_nan():
    s = fig2b()
    lag = station_lags(s)
    # 4 sits on its parent's own station; 5 needs a lag beyond the margin-0.1 window
    req = {4: lag[2], 5: (lag[3] + 3.0) % (2 * PI), 6: 200 * DEG}
    r = place_agents(s, req, parents={4: 2, 5: 3, 6: 3}, min_margin=0.1)
    assert not r.success
    assert "agent 4 misses" in r.message and "agent 5 misses" in r.message
    assert "margin >= 0.1 via 3 allows lags" in r.message
    assert "agent 6" not in r.message  # the feasible one is placed
    cols = r.agents.columns
    assert all(np.isfinite(c).all() for c in cols.values())
    assert cols["margin"].min() >= 0.1 - 1e-7  # the compromise keeps the margin
    assert r.agents[6].lag_error < TOL
    none = place_agents(s, {4: lag[2]}, parents={4: 2}, min_margin=None)
    assert not none.success and "choose another parent" in none.message


def test_a_missed_chain_falls_back_to_the_joint_nlp():
    s = fig2b()
    lag = station_lags(s)
    req = {4: (lag[3] + 3.0) % (2 * PI), 5: (lag[3] + 3.5) % (2 * PI)}
    r = place_agents(s, req, parents={4: 3, 5: 4}, min_margin=0.1)
    assert "method" not in r.stats  # the joint NLP's result
    assert not r.success and "agent 4 misses" in r.message
    assert r.agents[5].lag_error < 1e-6  # the pursuer makes up for its parent
    assert all(np.isfinite(c).all() for c in r.agents.columns.values())


# ---------------------------------------------------------------- bench rows
def test_fixed_bench_row_fields():
    (row,) = bench_placement_fixed((200,), repeats=1, base_n=40, progress=False)
    assert row.name == "placement_fixed" and row.n == 200 and row.budget_s == 0.2
    assert row.met is not None and row.baseline_s > 0 and "scaled" in row.note


def test_bench_rejects_a_wrong_baseline(monkeypatch):
    import cbopt.bench.placement as bp

    monkeypatch.setattr(bp, "loop_of_1d", lambda *a: {10: 0.0})
    with pytest.raises(BenchmarkError, match="bearings differ"):
        bench_placement_fixed((50,), repeats=1, base_n=10, progress=False)
