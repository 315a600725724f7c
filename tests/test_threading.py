"""The threading policy (`cbopt._threads`): solvers are per thread, results equal the serial ones.

Two threads call `simulate`, `place_agent` and `place_agents` on the same system at
the same moment (a barrier releases them together), many times; every result must
be bit-for-bit the one a serial call gives.
"""

import math
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from cbopt import cb_system, random_state, simulate
from cbopt._threads import per_thread_cache
from cbopt.placement import place_agent, place_agents

THREADS = 2
ROUNDS = 6


def _together(work, items):
    """``work(item)`` for every item, on `THREADS` threads started at once, ROUNDS times.

    Returns one list of results (in the order of `items`) per round.
    """
    barrier = threading.Barrier(THREADS, timeout=60)

    def run(k):
        barrier.wait()
        return {i: work(items[i]) for i in range(k, len(items), THREADS)}

    with ThreadPoolExecutor(THREADS) as pool:
        rounds = [list(pool.map(run, range(THREADS))) for _ in range(ROUNDS)]
    return [[{**r[0], **r[1]}[i] for i in range(len(items))] for r in rounds]


@pytest.fixture(scope="module")
def fig2b():
    return cb_system("1>2,2>3,3>1,4>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])


def test_simulate_from_two_threads_gives_the_serial_results(fig2b):
    t = np.linspace(0.0, 8.0, 41)
    cases = [random_state(fig2b.graph, seed) for seed in range(8)]
    serial = [simulate(fig2b, x, t) for x in cases]
    for results in _together(lambda x: simulate(fig2b, x, t), cases):
        for got, want in zip(results, serial, strict=True):
            assert got.status == want.status
            assert np.array_equal(got.states, want.states)
            assert np.array_equal(got.time, want.time)


def test_placement_from_two_threads_gives_the_serial_results():
    cycle = cb_system("1>2,2>3,3>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12])
    lags = [math.radians(d) for d in (40.0, 110.0, 200.0, 290.0)]

    def one(lag):
        p = place_agent(cycle, 9, lag)
        return p.success, p.pursues, p.alpha, p.margin

    def many(lag):
        p = place_agents(cycle, [(7, lag), (8, lag + 1.0)], min_margin=0.1)
        return p.success, tuple((a.pursues, a.alpha) for a in p.agents.values())

    for work in (one, many):
        serial = [work(lag) for lag in lags]
        assert all(r[0] for r in serial)  # the cases are solvable
        for results in _together(work, lags):
            assert results == serial


def test_each_thread_gets_its_own_cached_object_and_clear_reaches_all():
    @per_thread_cache(maxsize=2)
    def box(k):
        return [k]

    mine = box(1)
    with ThreadPoolExecutor(1) as pool:
        theirs = pool.submit(box, 1).result()
        assert theirs is not mine and theirs == mine
        assert pool.submit(box, 1).result() is theirs  # the same thread: cached
        box.cache_clear()
        assert pool.submit(box, 1).result() is not theirs  # cleared in that thread too
    assert box(1) is not mine
    assert box.cache_info().currsize == 1


def test_cached_solvers_are_never_shared_between_threads(fig2b):
    from cbopt.models import GraphStructure
    from cbopt.placement._common import single_solver
    from cbopt.simulate import IntegratorMethod, integrator_for

    args = (GraphStructure.of(fig2b.graph), "full", IntegratorMethod(), (0.0, 0.5, 1.0))
    for build, key in ((integrator_for, args), (single_solver, ("circling",))):
        mine = build(*key)
        assert build(*key) is mine
        with ThreadPoolExecutor(1) as pool:
            assert pool.submit(build, *key).result() is not mine
