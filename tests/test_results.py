"""One result vocabulary: every result that can fail has success, message and read-only stats.

Each result type is computed once (small cases), then: no field can be rebound,
no mapping or array it holds can be written, `success`, `message` and `stats`
exist and agree with the type's own domain fields (`status`, `exists`, `kind`,
`holds`, `verdict`, `ok`), and reprs stay short and name agents by their labels.
"""

import dataclasses
import math
from collections.abc import Mapping

import numpy as np
import pytest

from cbopt import PursuitGraph, cb_system, cycle, manifold_state, random_state, simulate
from cbopt.batch import simulate_batch
from cbopt.classify import classify
from cbopt.equilibria import circling, pure_shape
from cbopt.linear import controllability, damping_table, linearize
from cbopt.paper import claim_rectilinear
from cbopt.periodic import orbit_through
from cbopt.placement import place_agent, place_agents
from cbopt.schedule import Loss, simulate_schedule
from cbopt.stability import stability
from cbopt.steering import SteeringResult, branch_station, hold_station
from cbopt.verify import verify

PI = math.pi
FIG2B = ("1>2,2>3,3>1,4>1", [PI / 3, PI / 4, 5 * PI / 12, PI / 6])


def _steering_result(system, station, traj) -> SteeringResult:
    """A SteeringResult put together from real parts (solving the NLP is tested elsewhere)."""
    return SteeringResult(
        success=False,
        message="IPOPT: Maximum_Iterations_Exceeded",
        station=station,
        system=system,
        t_final=1.0,
        u_max=2.0,
        safety_distance=0.1,
        tol=1e-3,
        segment_times=np.array([0.0, 1.0]),
        alpha=np.array([station.alpha]),
        predicted_time=traj.time.copy(),
        predicted_states=traj.states.copy(),
        predicted_u=traj.controls[:, 3].copy(),
        predicted_error=0.5,
        simulated=(traj,),
        simulated_error=0.5,
        final_lag=1.0,
        max_abs_u=1.0,
        min_rho=0.5,
        min_clearance=0.5,
        final_mismatch=0.0,
        open_loop_error=0.5,
        stats={"ipopt_status": "Maximum_Iterations_Exceeded", "nlp_integrator": {"rtol": 1e-8}},
    )


@pytest.fixture(scope="module")
def results() -> dict:
    s = cb_system(*FIG2B)
    duo = cb_system("1>2,2>1", [1.0, 2.0])
    hit = simulate(duo, random_state(duo.graph, seed=0), np.linspace(0, 5, 11))
    traj = simulate(s, manifold_state(s, seed=0), np.linspace(0.0, 20.0, 41))
    station = branch_station(s, 4, alpha=PI / 6)
    x0 = np.array([[0, 0, 0, 1, 0, 1.0], [0, 0, 0, 2, 0, 1.0]])
    eq = circling(s)
    three = cb_system("1>2,2>3,3>1", [PI / 3, PI / 4, 5 * PI / 12])
    return {
        "trajectory": hit,
        "batch": simulate_batch(duo, x0, np.linspace(0, 5, 11)),
        "outcome": classify(traj),
        "equilibrium": eq,
        "absent_equilibrium": pure_shape(s, 0),
        "stability": stability(eq),
        "claim": claim_rectilinear(),
        "placement": place_agent(three, 4, math.radians(200)),
        "multi_placement": place_agents(three, {4: math.radians(200), 5: math.radians(300)}),
        "steering": _steering_result(s, station, traj),
        "feedback": hold_station(s, 4, station, t_final=5.0, samples=51),
        "schedule": simulate_schedule(s, traj.final_state, [0.0, 1.0, 2.0], [Loss(1.0, 4)]),
        "orbit": orbit_through(
            cb_system("1>2,2>1,3>1", [PI / 3, 2 * PI / 3, PI / 2]), 3, PI / 2, 1.0
        ),
        "verification": verify(eq, horizon=1.0),
    }


# how each type's success follows from its own domain fields
CONSISTENT = {
    "trajectory": lambda r: r.success == (r.status == "success"),
    "batch": lambda r: r.success == all(s == "success" for s in r.status),
    "outcome": lambda r: r.success == (r.kind != "undetermined"),
    "equilibrium": lambda r: r.success and r.reason == "" and "exists" in r.message,
    "absent_equilibrium": lambda r: r.success is False and r.message == r.reason != "",
    "stability": lambda r: r.success and r.message.startswith(r.verdict),
    "claim": lambda r: r.success == r.holds and r.message == r.computed,
    "placement": lambda r: isinstance(r.success, bool),
    "multi_placement": lambda r: isinstance(r.success, bool),
    "steering": lambda r: r.success is False and "IPOPT" in r.message,
    "feedback": lambda r: r.success == (r.final_error <= r.tol),
    "schedule": lambda r: r.success == (r.status == "success") and r.stats["segments"] == 2,
    "orbit": lambda r: r.success == (r.kind == "libration"),
    "verification": lambda r: r.success == r.ok,
}


@pytest.mark.parametrize("name", sorted(CONSISTENT))
def test_success_message_and_stats_exist_and_agree(results, name):
    res = results[name]
    assert isinstance(res.success, bool)
    assert isinstance(res.message, str) and res.message
    assert isinstance(res.stats, Mapping)
    assert CONSISTENT[name](res)


def _mappings_and_arrays(res):
    for f in dataclasses.fields(res):
        value = getattr(res, f.name)
        if isinstance(value, Mapping | np.ndarray):
            yield f.name, value
    yield "stats", res.stats


@pytest.mark.parametrize("name", sorted(CONSISTENT))
def test_nothing_can_be_changed(results, name):
    res = results[name]
    for f in dataclasses.fields(res):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(res, f.name, getattr(res, f.name))
    for what, value in _mappings_and_arrays(res):
        if isinstance(value, np.ndarray):
            if value.size:
                with pytest.raises(ValueError, match="read-only"):
                    value[(0,) * value.ndim] = value[(0,) * value.ndim]
            continue
        with pytest.raises(TypeError):
            value["new key"] = 1.0
        for inner in value.values():  # nested mappings are read-only too
            if isinstance(inner, Mapping):
                with pytest.raises(TypeError):
                    inner["new key"] = 1.0
        assert what  # every mapping was tried


def test_a_window_before_the_collision_is_a_success(results):
    traj = results["trajectory"]
    assert traj.status == "collision" and "collision at" in traj.message
    early = traj.window(0.0, 1.0)
    assert early.success and early.status == "success" and early.collision is None
    assert early.message.startswith("samples t = 0 to 1 (the run collides later")
    late = traj.window(0.5, traj.t_final)
    assert late.status == "collision" and late.collision == traj.collision
    assert dict(early.stats) == dict(traj.stats)
    with pytest.raises(TypeError):
        early.stats["method"] = "rk"
    assert traj.stats["method"] == "cvodes"


def test_reprs_of_big_results_are_short():
    big = cb_system(cycle(20), PI / 2 - PI / 20)
    traj = simulate(big, manifold_state(big, seed=1), np.linspace(0.0, 2.0, 201))
    batch = simulate_batch(big, np.stack([manifold_state(big, seed=k) for k in range(3)]), [0, 1])
    eq = circling(big)
    for res in (traj, batch, eq, stability(eq), big):
        assert len(repr(res)) < 300, type(res).__name__
    assert "20 agents" in repr(traj)


def test_graph_repr_uses_the_users_labels():
    g = PursuitGraph.from_string("a>b,b>a,c>a")
    assert repr(g) == "PursuitGraph.from_string('a>b,b>a,c>a')"
    assert eval(repr(g), {"PursuitGraph": PursuitGraph}) == g
    g1 = PursuitGraph((1, 2, 3), (1, 0, 0))  # targets are indices, the repr shows labels
    assert "3>1" in repr(g1) and "targets" not in repr(g1)
    assert len(repr(cycle(5000))) < 120


def test_linear_analyses_return_typed_frozen_results():
    eq = circling(cb_system(*FIG2B))
    lin = linearize(eq)
    ctrb, table = controllability(lin), damping_table(lin)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ctrb.rank = 4
    with pytest.raises(TypeError):
        ctrb.agents[5] = ctrb.agents[4]
    with pytest.raises(ValueError, match="read-only"):
        table.wn[0] = 0.0
    np.testing.assert_allclose(
        np.sort_complex(table.poles), np.sort_complex(np.linalg.eigvals(lin.a))
    )
