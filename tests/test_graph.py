"""Tests for cbopt.graph: parsing, validation, decomposition and editing."""

import ast
import dataclasses
import re
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbopt.errors import GraphError
from cbopt.graph import (
    Component,
    PursuitGraph,
    chain,
    cycle,
    cycle_with_branches,
    random_graph,
)

PAPER_GRAPHS = {
    "1>2,2>3,3>1,4>1": dict(tier=(0, 0, 0, 1), attach=(0, 1, 2, 0), cycle=(0, 1, 2)),
    "1>2,2>1,3>1": dict(tier=(0, 0, 1), attach=(0, 1, 0), cycle=(0, 1)),
    "1>2,2>3,3>1,4>1,5>4,6>5": dict(
        tier=(0, 0, 0, 1, 2, 3), attach=(0, 1, 2, 0, 0, 0), cycle=(0, 1, 2)
    ),
}


def raises(message: str):
    """Expect a GraphError whose message contains `message` literally."""
    return pytest.raises(GraphError, match=re.escape(message))


# --- independent brute-force reference computations -------------------------------------


def brute_on_cycle(targets):
    """Agents that return to themselves by following targets."""
    n = len(targets)
    result = set()
    for i in range(n):
        v = targets[i]
        for _ in range(n):
            if v == i:
                result.add(i)
                break
            v = targets[v]
    return result


def brute_components(targets):
    """Weakly connected components as frozensets, by undirected flood fill."""
    n = len(targets)
    neighbours = [set() for _ in range(n)]
    for i, t in enumerate(targets):
        neighbours[i].add(t)
        neighbours[t].add(i)
    seen, parts = set(), set()
    for s in range(n):
        if s in seen:
            continue
        part, stack = {s}, [s]
        while stack:
            for w in neighbours[stack.pop()] - part:
                part.add(w)
                stack.append(w)
        seen |= part
        parts.add(frozenset(part))
    return parts


def functional_graphs(max_n: int = 30):
    """Strategy: target lists of random maps i -> f(i) != i."""

    @st.composite
    def build(draw):
        n = draw(st.integers(2, max_n))
        raw = draw(st.lists(st.integers(0, n - 2), min_size=n, max_size=n))
        return tuple(r + (r >= i) for i, r in enumerate(raw))

    return build()


# --- parsing and round trips ------------------------------------------------------------


def test_from_string_orders_agents_by_first_appearance_as_pursuer():
    g = PursuitGraph.from_string("2>1,1>2,7>2")
    assert g.labels == (2, 1, 7)
    assert g.targets == (1, 0, 0)
    assert g.n == 3


def test_from_string_ignores_whitespace_around_tokens():
    g = PursuitGraph.from_string("  1 > 2 ,2>3,\t3 >1 , 4>1 ")
    assert g == PursuitGraph.from_string("1>2,2>3,3>1,4>1")


@pytest.mark.parametrize(
    "spec",
    [*PAPER_GRAPHS, "a>b,b>a,c>a", "1>a,a>1", "x.1>y_2,y_2>x-3,x-3>x.1", "10>20,20>10"],
)
def test_string_round_trip(spec):
    g = PursuitGraph.from_string(spec)
    assert g.to_string() == spec
    assert str(g) == spec
    assert PursuitGraph.from_string(g.to_string()) == g


def test_label_types_are_kept():
    g = PursuitGraph.from_string("1>a,a>1,_b>1")
    assert g.labels == (1, "a", "_b")
    assert [type(label) for label in g.labels] == [int, str, str]


def test_from_edges_matches_from_string_and_keeps_ints():
    edges = [(1, 2), (2, 3), (3, 1), (4, 1)]
    g = PursuitGraph.from_edges(edges)
    assert g == PursuitGraph.from_string("1>2,2>3,3>1,4>1")
    assert all(type(label) is int for label in g.labels)
    assert PursuitGraph.from_edges(iter(edges)) == g


def test_from_edges_normalises_numpy_ints_and_digit_strings():
    g = PursuitGraph.from_edges([(np.int64(1), np.int64(2)), ("2", "1")])
    assert g.labels == (1, 2)
    assert all(type(label) is int for label in g.labels)


def test_graph_is_frozen_hashable_and_compared_by_value():
    g = PursuitGraph.from_string("1>2,2>1")
    assert hash(g) == hash(PursuitGraph((1, 2), (1, 0)))
    assert g != PursuitGraph.from_string("2>1,1>2")  # agent order matters
    with pytest.raises(dataclasses.FrozenInstanceError):
        g.labels = (3, 4)  # type: ignore[misc]


def test_direct_construction_converts_sequences_to_tuples():
    g = PursuitGraph([1, 2, 3], np.array([1, 2, 0]))
    assert g.labels == (1, 2, 3)
    assert g.targets == (1, 2, 0)
    assert all(type(t) is int for t in g.targets)


# --- errors -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("", "empty pursuit graph: give arcs like '1>2,2>1'"),
        ("   ", "empty pursuit graph"),
        ("1-2", "bad arc '1-2': expected 'pursuer>target'"),
        ("1>2>3", "bad arc '1>2>3'"),
        ("1>2,,2>1", "bad arc ''"),
        ("1>2,2>1,", "bad arc ''"),
        ("1>,2>1", "bad arc '1>'"),
        ("1>2,2>-3", "bad agent '-3' in arc '2>-3'"),
        ("1>2,2>1,3a>1", "bad agent '3a'"),
        ("1>2,2>1,x y>1", "bad agent 'x y'"),
        ("3>3", "agent 3 pursues itself"),
        ("1>2,2>1,a>a", "agent a pursues itself"),
        ("1>2,2>1,4>1,4>2", "agent 4 has two targets (1 and 2)"),
        ("1>2,2>1,4>1,4>1", "arc 4>1 given twice"),
        ("1>2,2>1,4>5", "agent 5 has no target (it is pursued by 4)"),
        ("1>2,2>1,4>5,6>5,7>5", "agent 5 has no target (it is pursued by 4, 6, 7)"),
    ],
)
def test_from_string_errors(spec, message):
    with raises(message):
        PursuitGraph.from_string(spec)


def test_graph_error_is_a_value_error_with_one_line():
    with pytest.raises(ValueError, match="agent 4") as info:
        PursuitGraph.from_string("1>2,2>1,4>1,4>2")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    ("edges", "message"),
    [
        ([], "empty pursuit graph"),
        ([(3, 3)], "agent 3 pursues itself"),
        ([(1, 2), (2, 1), (4, 1), (4, 2)], "agent 4 has two targets (1 and 2)"),
        ([(1, 2), (2, 1), (4, 1), (4, 1)], "arc 4>1 given twice"),
        ([(1, 2), (2, 1), (4, 5)], "agent 5 has no target (it is pursued by 4)"),
        ([(1, 2, 3)], "bad edge (1, 2, 3)"),
        (["12", "21"], "bad edge '12'"),
        ([(1, 2), (2, 1.5)], "bad agent 1.5"),
        ([(1, 2), (2, True)], "bad agent True"),
        ([(1, 2), (2, -1)], "bad agent -1"),
        ([("a b", "c")], "bad agent 'a b'"),
        ("1>2,2>1", "use PursuitGraph.from_string"),
    ],
)
def test_from_edges_errors(edges, message):
    with raises(message):
        PursuitGraph.from_edges(edges)


@pytest.mark.parametrize(
    ("labels", "targets", "message"),
    [
        ((), (), "empty pursuit graph"),
        ((1,), (0,), "agent 1 pursues itself"),
        ((1, 2), (1,), "2 labels but 1 targets"),
        ((1, 2, 3), (1, 0, 3), "agent 3 has target 3: expected an index in 0..2"),
        ((1, 2, 3), (1, 0, -1), "agent 3 has target -1"),
        ((1, 2), (1, 0.0), "agent 2 has target 0.0"),
        ((1, 2, 1), (1, 2, 0), "agent 1 appears twice (indices 0 and 2)"),
        ((1, 2, 3), (1, 0, 2), "agent 3 pursues itself"),
        ((1, "a b"), (1, 0), "bad agent 'a b'"),
    ],
)
def test_direct_construction_errors(labels, targets, message):
    with raises(message):
        PursuitGraph(labels, targets)


# --- look-ups ---------------------------------------------------------------------------


def test_index_accepts_labels_and_their_strings():
    g = PursuitGraph.from_string("1>2,2>3,3>1,4>1")
    assert g.index(4) == 3
    assert g.index("4") == 3
    assert g.index(" 4 ") == 3
    assert g.index(np.int64(2)) == 1
    assert [g.label(i) for i in range(g.n)] == [1, 2, 3, 4]


@pytest.mark.parametrize("bad", ["x", 9, "9", True, None, 1.0])
def test_index_unknown_agent(bad):
    g = PursuitGraph.from_string("1>2,2>3,3>1")
    with raises(f"unknown agent {bad!r} (agents: 1, 2, 3)"):
        g.index(bad)


def test_unknown_agent_message_is_short_for_large_graphs():
    with raises("unknown agent 'x' (agents: 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, ... (500 agents))"):
        cycle(500).index("x")


@pytest.mark.parametrize("bad", [-1, 3, 99])
def test_label_out_of_range(bad):
    with raises(f"agent index {bad} out of range 0..2"):
        cycle(3).label(bad)


def test_targets_and_pursuers_with_string_labels():
    g = PursuitGraph.from_string("a>b,b>a,c>a")
    assert g.target_of("c") == "a"
    assert g.target_of("a") == "b"
    assert g.pursuers_of("a") == ("b", "c")
    assert g.pursuers_of("c") == ()
    assert g.index("c") == 2
    assert g.tier == (0, 0, 1)
    assert g.attach == (0, 1, 0)
    assert g.components == (Component((0, 1, 2), (0, 1), 0, (2,)),)


# --- decomposition ----------------------------------------------------------------------


@pytest.mark.parametrize("spec", PAPER_GRAPHS)
def test_paper_graphs(spec):
    g, expected = PursuitGraph.from_string(spec), PAPER_GRAPHS[spec]
    assert g.tier == expected["tier"]
    assert g.attach == expected["attach"]
    assert g.is_connected
    (component,) = g.components
    assert component.cycle == expected["cycle"]
    assert component.reference == 0
    assert component.agents == tuple(range(g.n))
    assert component.branch_order == tuple(range(len(expected["cycle"]), g.n))
    assert g.depth_order == tuple(range(g.n))
    assert g.component_of == (0,) * g.n


def test_cycle_order_follows_targets_not_indices():
    g = PursuitGraph.from_string("1>3,2>1,3>2")
    assert g.components[0].cycle == (0, 2, 1)


def test_reference_is_first_given_cycle_agent():
    g = PursuitGraph.from_string("4>1,1>2,2>3,3>1")
    (component,) = g.components
    assert component.reference == 1
    assert component.cycle == (1, 2, 3)
    assert component.branch_order == (0,)
    assert g.depth_order == (1, 2, 3, 0)
    assert g.tier == (1, 0, 0, 0)
    assert g.attach == (1, 1, 2, 3)


def test_branch_order_is_by_tier_then_index():
    g = PursuitGraph.from_string("9>8,1>2,2>1,8>1,7>2,6>9")
    # tiers: 9->2, 8->1, 7->1, 6->3
    assert g.tier == (2, 0, 0, 1, 1, 3)
    assert g.components[0].branch_order == (3, 4, 0, 5)
    assert g.attach == (1, 1, 2, 1, 2, 1)


def test_disconnected_graph():
    g = PursuitGraph.from_string("1>2,2>1,3>4,4>3,5>3")
    assert not g.is_connected
    first, second = g.components
    assert first == Component((0, 1), (0, 1), 0, ())
    assert second == Component((2, 3, 4), (2, 3), 2, (4,))
    assert g.label(second.reference) == 3
    assert g.component_of == (0, 0, 1, 1, 1)
    assert g.depth_order == (0, 1, 2, 3, 4)
    assert g.subgraph(1) == PursuitGraph.from_string("3>4,4>3,5>3")
    assert g.subgraph(0) == cycle(2)


def test_interleaved_components_are_ordered_by_smallest_index():
    g = PursuitGraph.from_string("5>3,1>2,3>5,2>1,4>5")
    assert [c.agents for c in g.components] == [(0, 2, 4), (1, 3)]
    assert g.component_of == (0, 1, 0, 1, 0)
    assert g.subgraph(0).to_string() == "5>3,3>5,4>5"
    assert g.subgraph(1).to_string() == "1>2,2>1"


@pytest.mark.parametrize("bad", [-1, 2])
def test_subgraph_out_of_range(bad):
    with raises(f"component {bad} out of range 0..1"):
        PursuitGraph.from_string("1>2,2>1,3>4,4>3").subgraph(bad)


@settings(max_examples=200, deadline=None)
@given(functional_graphs())
def test_decomposition_properties(targets):
    n = len(targets)
    g = PursuitGraph(tuple(range(n)), targets)
    on_cycle = brute_on_cycle(targets)
    parts = brute_components(targets)

    # components partition the agents exactly as a flood fill does, ordered by min agent
    assert {frozenset(c.agents) for c in g.components} == parts
    assert [min(c.agents) for c in g.components] == sorted(min(p) for p in parts)
    assert g.is_connected == (len(parts) == 1)
    for k, c in enumerate(g.components):
        assert list(c.agents) == sorted(c.agents)
        assert all(g.component_of[i] == k for i in c.agents)
        # exactly one cycle per component: its cycle is all of the component's cycle agents
        assert set(c.cycle) == on_cycle & set(c.agents)
        assert len(c.cycle) >= 2 and len(set(c.cycle)) == len(c.cycle)
        assert c.reference == c.cycle[0] == min(c.cycle)
        for a, b in zip(c.cycle, (*c.cycle[1:], c.cycle[0]), strict=True):
            assert targets[a] == b
        branch = set(c.agents) - set(c.cycle)
        assert list(c.branch_order) == sorted(branch, key=lambda i: (g.tier[i], i))

    # every agent reaches its cycle in exactly tier[i] steps, arriving at attach[i]
    for i in range(n):
        v = i
        for _ in range(g.tier[i]):
            assert v not in on_cycle
            v = targets[v]
        assert v in on_cycle
        assert v == g.attach[i]

    # depth order lists each agent once, each branch agent after its target
    position = {a: p for p, a in enumerate(g.depth_order)}
    assert sorted(g.depth_order) == list(range(n))
    assert all(position[i] > position[targets[i]] for i in range(n) if g.tier[i])


@given(functional_graphs(), st.randoms(use_true_random=False))
def test_round_trips_with_relabelled_agents(targets, random):
    names = [f"a{k}" for k in range(len(targets))]
    random.shuffle(names)
    g = PursuitGraph(tuple(names), targets)
    assert PursuitGraph.from_string(g.to_string()) == g
    assert PursuitGraph.from_edges((p, g.target_of(p)) for p in g.labels) == g
    for p in g.labels:
        assert all(g.target_of(q) == p for q in g.pursuers_of(p))
    # subgraphs are connected and keep the component's labels, order and arcs
    for k, c in enumerate(g.components):
        sub = g.subgraph(k)
        assert sub.is_connected
        assert sub.labels == tuple(g.labels[i] for i in c.agents)
        assert all(sub.target_of(p) == g.target_of(p) for p in sub.labels)


def line_events(fn) -> int:
    """Lines of Python that ``fn()`` executes: a deterministic operation count."""
    count = 0

    def tracer(frame, event, arg):
        nonlocal count
        count += event == "line"
        return tracer

    previous = sys.gettrace()
    sys.settrace(tracer)
    try:
        fn()
    finally:
        sys.settrace(previous)
    return count


@pytest.mark.parametrize(
    "make",
    [
        cycle,
        lambda n: chain(3, n - 3),
        # deep chain given leaf first: the worst order for a naive recursive walk
        lambda n: PursuitGraph.from_string(
            ",".join([*(f"{k}>{k - 1}" for k in range(n, 3, -1)), "1>2,2>3,3>1"])
        ),
    ],
    ids=["cycle", "chain", "reversed-chain"],
)
def test_graph_analysis_scales_linearly(make):
    # building and decomposing is O(n log n): doubling n at most ~2.2x the lines run
    # (O(n^2) would be 4x); measured: exactly 2x. 4000 agents is past the default
    # recursion limit, so a recursive walk of the chains would fail here.
    def analyse(n):
        g = make(n)
        return g, g.components, g.tier, g.attach, g.depth_order

    n = 4000
    assert n > sys.getrecursionlimit()
    assert line_events(lambda: analyse(n)) <= 2.3 * line_events(lambda: analyse(n // 2))
    g, components, tier, attach, depth_order = analyse(n)
    assert len(depth_order) == g.n == n
    assert len(components) == 1
    assert max(tier) in (0, n - 3)
    assert set(attach) <= set(components[0].cycle)


# --- editing ----------------------------------------------------------------------------


def test_add_agent_appends_at_the_end():
    g = PursuitGraph.from_string("1>2,2>3,3>1").add_agent(4, 1).add_agent(5, "4")
    assert g == PursuitGraph.from_string("1>2,2>3,3>1,4>1,5>4")
    assert g.tier == (0, 0, 0, 1, 2)
    assert PursuitGraph.from_string("a>b,b>a").add_agent("c", "b").to_string() == "a>b,b>a,c>b"


@pytest.mark.parametrize(
    ("label", "target", "message"),
    [
        (2, 1, "agent 2 already exists"),
        ("2", 1, "agent 2 already exists"),
        (4, 9, "unknown agent 9"),
        (4, 4, "agent 4 pursues itself"),
        ("x y", 1, "bad agent 'x y'"),
    ],
)
def test_add_agent_errors(label, target, message):
    with raises(message):
        cycle(3).add_agent(label, target)


def test_remove_leaf_agent():
    g = PursuitGraph.from_string("1>2,2>3,3>1,4>1,5>4")
    assert g.remove_agent(5) == PursuitGraph.from_string("1>2,2>3,3>1,4>1")
    assert g.remove_agent("5", retarget="target") == g.remove_agent(5)


def test_remove_pursued_agent_rejected_by_default():
    g = PursuitGraph.from_string("1>2,2>1,3>1,4>3,5>3")
    with raises("cannot remove agent 3: agents 4, 5 pursue it;"):
        g.remove_agent(3)
    with raises("cannot remove agent 4: agent 5 pursues it;"):
        PursuitGraph.from_string("1>2,2>1,4>1,5>4").remove_agent(4)


def test_remove_branch_agent_retargets_its_pursuers():
    g = PursuitGraph.from_string("1>2,2>1,3>1,4>3,5>3,6>4")
    h = g.remove_agent(3, retarget="target")
    assert h == PursuitGraph.from_string("1>2,2>1,4>1,5>1,6>4")
    assert h.tier == (0, 0, 1, 1, 2)


def test_remove_cycle_agent_shortens_the_cycle():
    g = PursuitGraph.from_string("1>2,2>3,3>1,4>2")
    h = g.remove_agent(2, retarget="target")
    assert h == PursuitGraph.from_string("1>3,3>1,4>3")
    assert h.components[0].cycle == (0, 1)


def test_remove_from_two_cycle_names_the_partner():
    g = PursuitGraph.from_string("1>2,2>1,3>1")
    with raises("cannot remove agent 1: agent 2 would pursue itself"):
        g.remove_agent(1, retarget="target")
    with raises("cannot remove agent 1: agent 2 would pursue itself"):
        cycle(2).remove_agent(1, retarget="target")
    with raises("cannot remove agent 2: agent 1 pursues it"):
        cycle(2).remove_agent(2)


def test_remove_agent_bad_arguments():
    with raises("unknown agent 7"):
        cycle(3).remove_agent(7)
    with raises("retarget must be 'reject' or 'target', got 'drop'"):
        cycle(3).remove_agent(1, retarget="drop")


@given(functional_graphs(), st.data())
def test_remove_agent_with_retarget_keeps_everyone_else(targets, data):
    g = PursuitGraph(tuple(range(len(targets))), targets)
    r = data.draw(st.sampled_from(g.labels))
    on_two_cycle = g.target_of(g.target_of(r)) == r
    if on_two_cycle:
        with raises(f"agent {g.target_of(r)} would pursue itself"):
            g.remove_agent(r, retarget="target")
        return
    h = g.remove_agent(r, retarget="target")
    assert h.labels == tuple(p for p in g.labels if p != r)
    for p in h.labels:
        old = g.target_of(p)
        assert h.target_of(p) == (g.target_of(r) if old == r else old)
    if g.pursuers_of(r):
        with raises(f"cannot remove agent {r}:"):
            g.remove_agent(r)
    else:
        assert g.remove_agent(r) == h


# --- constructors -----------------------------------------------------------------------


def test_cycle():
    assert cycle(3) == PursuitGraph.from_string("1>2,2>3,3>1")
    assert cycle(3, ["x", "y", "z"]) == PursuitGraph.from_string("x>y,y>z,z>x")
    assert cycle(2).components[0].cycle == (0, 1)


@pytest.mark.parametrize(
    ("m", "labels", "message"),
    [
        (1, None, "a pursuit cycle needs m >= 2 agents, got m=1"),
        (0, None, "got m=0"),
        (3, [1, 2], "cycle(3) needs 3 labels, got 2"),
        (2, ["a", "a"], "agent a appears twice"),
        (2.0, None, "m must be an integer"),
    ],
)
def test_cycle_errors(m, labels, message):
    with raises(message):
        cycle(m, labels)


def test_cycle_with_branches():
    assert cycle_with_branches(3, [1]) == PursuitGraph.from_string("1>2,2>3,3>1,4>1")
    assert cycle_with_branches(3, [1, 4]) == PursuitGraph.from_string("1>2,2>3,3>1,4>1,5>4")
    assert cycle_with_branches(2, []) == cycle(2)
    assert cycle_with_branches(2, [1, 2, "3"]).tier == (0, 0, 1, 1, 2)


@pytest.mark.parametrize(
    ("branches", "message"),
    [
        ([5], "branch agent 4 cannot pursue 5: agents so far are 1..3"),
        ([1, 5], "branch agent 5 cannot pursue 5"),
        ([0], "branch agent 4 cannot pursue 0"),
        (["a"], "branch agent 4 cannot pursue 'a'"),
    ],
)
def test_cycle_with_branches_errors(branches, message):
    with raises(message):
        cycle_with_branches(3, branches)


def test_chain():
    assert chain(3, 3) == PursuitGraph.from_string("1>2,2>3,3>1,4>1,5>4,6>5")
    assert chain(3, 3).tier == (0, 0, 0, 1, 2, 3)
    assert chain(4, 2, attach=3) == PursuitGraph.from_string("1>2,2>3,3>4,4>1,5>3,6>5")
    assert chain(3, 0) == cycle(3)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((3, -1), "chain length must be >= 0, got -1"),
        ((3, 2, 4), "chain attach point 4 is not a cycle agent 1..3"),
        ((1, 2), "a pursuit cycle needs m >= 2"),
    ],
)
def test_chain_errors(args, message):
    with raises(message):
        chain(*args)


@given(
    st.integers(2, 6),
    st.integers(0, 40),
    st.integers(0, 2**32 - 1),
    st.one_of(st.none(), st.integers(1, 4)),
)
def test_random_graph(m, extra, seed, max_tier):
    n = m + extra
    g = random_graph(n, m, np.random.default_rng(seed), max_tier)
    assert g == random_graph(n, m, np.random.default_rng(seed), max_tier)  # reproducible
    assert g.labels == tuple(range(1, n + 1))
    assert g.is_connected
    assert g.components[0].cycle == tuple(range(m))
    assert all(t < i for i, t in enumerate(g.targets) if i >= m)  # earlier agents only
    if max_tier is not None:
        assert max(g.tier) <= max_tier


def test_random_graph_reaches_the_tier_limit():
    g = random_graph(300, 3, np.random.default_rng(1), max_tier=2)
    assert max(g.tier) == 2
    assert max(random_graph(300, 3, np.random.default_rng(1)).tier) > 2


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((3, 4), "random_graph needs 2 <= m <= n, got n=3, m=4"),
        ((3, 1), "got n=3, m=1"),
        ((5, 3, 0), "max_tier must be >= 1 when n > m, got 0"),
    ],
)
def test_random_graph_errors(args, message):
    n, m, *rest = args
    with raises(message):
        random_graph(n, m, np.random.default_rng(0), *rest)


def test_random_graph_needs_a_generator():
    with pytest.raises(TypeError, match=re.escape("numpy.random.Generator")):
        random_graph(5, 3, 0)  # type: ignore[arg-type]


# --- layering ---------------------------------------------------------------------------


def test_graph_module_imports_no_heavy_layers():
    source = Path(__file__).parents[1] / "cbopt" / "graph.py"
    imported = set()
    for node in ast.walk(ast.parse(source.read_text())):
        if isinstance(node, ast.Import):
            imported |= {alias.name.split(".")[0] for alias in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            imported.add(node.module.split(".")[0])
    assert not imported & {"casadi", "matplotlib", "control", "dask"}
