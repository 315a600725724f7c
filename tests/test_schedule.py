"""Join / leave / loss schedules (paper: branch agents can leave without disturbing others)."""

import numpy as np
import pytest

from cbopt import cb_system, manifold_state, random_state, simulate
from cbopt.errors import SimulationError
from cbopt.schedule import Join, Loss, parse_event, simulate_schedule

PI = np.pi
FIG2B_CHAIN = cb_system("1>2,2>3,3>1,4>1,5>4", [PI / 3, PI / 4, 5 * PI / 12, PI / 6, 0.3])


@pytest.mark.parametrize("lost", [5, 4])
def test_losing_a_leaf_branch_agent_changes_no_other_trajectory_rk(lost):
    # With fixed-step RK4 on the same grid the others' arithmetic is identical:
    # the lost agent never enters anyone else's right-hand side.
    s = FIG2B_CHAIN if lost == 5 else FIG2B_CHAIN.without_agent(5)
    x0 = random_state(s.graph, seed=3)
    t = np.linspace(0, 80, 801)
    run = simulate_schedule(s, x0, t, [Loss(40.0, lost)], method="rk", steps_per_interval=10)
    ref = simulate(s, x0, t, method="rk", steps_per_interval=10)
    assert run.status == "success"
    for label in s.graph.labels:
        if label == lost:
            continue
        times, states = run.path(label)
        np.testing.assert_allclose(times, t)
        assert np.max(np.abs(states - ref.agent(label))) < 1e-12


def test_losing_a_branch_agent_unchanged_to_integrator_tolerance_cvodes():
    s = FIG2B_CHAIN
    x0 = random_state(s.graph, seed=3)
    t = np.linspace(0, 100, 1001)
    run = simulate_schedule(s, x0, t, [Loss(60.0, 5)], rtol=1e-12, atol=1e-12)
    ref = simulate(s.without_agent(5), np.delete(x0, [12, 13, 14]), t, rtol=1e-12, atol=1e-12)
    for label in (1, 2, 3, 4):
        _, states = run.path(label)
        # adaptive steps differ between the runs: agreement is at tolerance level
        assert np.max(np.abs(states - ref.agent(label))) < 1e-8


def test_join_starts_on_the_manifold_behind_its_target():
    s = cb_system("1>2,2>3,3>1", [PI / 3, PI / 4, 5 * PI / 12])
    t = np.linspace(0, 60, 601)
    run = simulate_schedule(s, manifold_state(s, seed=1), t, [Join(30.0, 4, 1, PI / 6)])
    first, second = run.segments
    assert first.graph.n == 3 and second.graph.n == 4
    assert second.time[0] == pytest.approx(30.0)
    x1 = first.states[-1, 0]
    x4 = second.states[0, 3]
    np.testing.assert_allclose(x4[:2], x1[:2] - np.array([np.cos(x1[2]), np.sin(x1[2])]))
    assert second.kappa[0, 3] == pytest.approx(PI / 6)
    # the cycle's trajectory is continuous across the event
    np.testing.assert_allclose(second.states[0, :3], first.states[-1], atol=1e-14)


def test_losing_a_cycle_agent_needs_a_rule():
    s = FIG2B_CHAIN
    x0 = random_state(s.graph, seed=0)
    t = np.linspace(0, 20, 201)
    with pytest.raises(SimulationError, match="cannot remove agent 1"):
        simulate_schedule(s, x0, t, [Loss(10.0, 1)])
    run = simulate_schedule(s, x0, t, [Loss(10.0, 1, retarget="target")])
    assert run.segments[-1].graph.target_of(3) == 2
    assert run.segments[-1].graph.target_of(4) == 2


def test_schedule_is_checked_before_simulating():
    s = FIG2B_CHAIN
    x0 = random_state(s.graph, seed=0)
    t = np.linspace(0, 20, 201)
    with pytest.raises(SimulationError, match="outside"):
        simulate_schedule(s, x0, t, [Loss(30.0, 5)])
    with pytest.raises(SimulationError, match="unknown agent"):
        simulate_schedule(s, x0, t, [Loss(5.0, 5), Loss(6.0, 5)])
    with pytest.raises(SimulationError, match="9"):
        simulate_schedule(s, x0, t, [Join(5.0, 6, 9, 0.2)])


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("40:join 5>4 alpha=pi/6", Join(40.0, 5, 4, PI / 6)),
        ("60:lose 2", Loss(60.0, 2)),
        ("60:leave b retarget=target", Loss(60.0, "b", "target", "left")),
        ("1.5: join x>y alpha=30deg mu=2", Join(1.5, "x", "y", PI / 6, 2.0)),
    ],
)
def test_parse_event(text, expected):
    got = parse_event(text)
    assert type(got) is type(expected)
    for field in expected.__dataclass_fields__:
        a, b = getattr(got, field), getattr(expected, field)
        assert a == pytest.approx(b) if isinstance(b, float) else a == b


@pytest.mark.parametrize(
    "text", ["join 5>4", "40:join 5 alpha=1", "40:join 5>4", "40:lose 2 foo=1", "40:fly 2"]
)
def test_parse_event_errors(text):
    with pytest.raises(SimulationError, match="bad event"):
        parse_event(text)
