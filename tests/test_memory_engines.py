"""Memory bounds hold whichever engine runs: the up-front refusal and the kept samples.

`cbopt.simulate.simulate` checks the request (`cbopt._limits.run_bytes`) before it
dispatches to an engine, so a heyoka run is refused exactly as a CVODES one, and
a heyoka run, too, holds only the samples it was asked for.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cbopt._limits as limits
import cbopt.engines.heyoka as heyoka_engine
from cbopt import cb_system, random_state, simulate
from cbopt.errors import TooLargeError

pytest.importorskip("heyoka")

FIG2B = cb_system("1>2,2>3,3>1,4>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])


def _root(a: np.ndarray) -> np.ndarray:
    while a.base is not None:
        a = a.base
    return a


@pytest.mark.parametrize("engine", ["heyoka", "auto", "cvodes"])
def test_every_engine_is_refused_before_it_runs(monkeypatch, engine):
    monkeypatch.setattr(limits, "memory_budget", lambda: 2**20)
    ran = []
    monkeypatch.setattr(heyoka_engine, "simulate_heyoka", lambda *a, **k: ran.append(a))
    t = np.linspace(0.0, 10.0, 100_001)
    with pytest.raises(TooLargeError, match=r"100001 samples of 4 agents needs about .* MiB"):
        simulate(FIG2B, random_state(FIG2B.graph, seed=0), t, engine=engine)
    assert ran == []


def test_a_heyoka_run_keeps_exactly_the_samples_asked_for():
    t = np.linspace(0.0, 200.0, 11)
    traj = simulate(FIG2B, random_state(FIG2B.graph, seed=0), t, engine="heyoka")
    assert traj.success and traj.states.shape == (11, 4, 3)
    assert _root(traj.states).nbytes == 11 * 12 * 8
    cvodes = simulate(FIG2B, random_state(FIG2B.graph, seed=0), t, engine="cvodes")
    np.testing.assert_allclose(traj.states, cvodes.states, rtol=1e-4, atol=1e-4)
