"""Memory is proportional to what the user asked to keep.

A run holds its requested samples and nothing of the finer grid its collision
screening integrates on; classification continues the run chunk by chunk and
decides exactly as it would on the whole sample array; a request whose estimate
exceeds the memory one request may use is refused up front with the estimate.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import cbopt._limits as limits
import cbopt._tau_run as tau_run
from cbopt import cb_system, classify, manifold_state, random_state, simulate
from cbopt.cli import main
from cbopt.cli.simulate import MAX_DEFAULT_SAMPLES, _timepts
from cbopt.errors import TooLargeError
from cbopt.sampling import KeptSamples

FIG2B = cb_system("1>2,2>3,3>1,4>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])


def _root(a: np.ndarray) -> np.ndarray:
    while a.base is not None:
        a = a.base
    return a


@pytest.mark.parametrize("t_final", [5.0, 500.0])
def test_a_run_keeps_exactly_the_samples_asked_for(t_final):
    traj = simulate(FIG2B, random_state(FIG2B.graph, seed=0), np.linspace(0.0, t_final, 11))
    assert traj.success and traj.states.shape == (11, 4, 3)
    # the memory behind the states is those 11 samples, not the screening's finer grid
    assert _root(traj.states).nbytes == 11 * 12 * 8


def test_a_collision_keeps_the_samples_up_to_it():
    s = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    traj = simulate(s, random_state(s.graph, seed=0), np.linspace(0, 5, 11))
    assert traj.status == "collision" and traj.time[-1] < 5.0
    assert _root(traj.states).nbytes == traj.time.size * 6 * 8


def test_kept_samples_refuse_more_than_asked():
    kept = KeptSamples(np.zeros(3), np.array([0.0, 1.0]))
    kept.extend([np.ones(3)], [1.0])
    with pytest.raises(ValueError, match="more than the 2 samples"):
        kept.extend([np.ones(3)], [2.0])


def test_the_estimate_grows_with_the_samples_kept_not_the_duration():
    a, b = limits.run_bytes(1001, 4), limits.run_bytes(2001, 4)
    assert b > a and limits.run_bytes(1001, 40) > a
    assert _timepts(1e6, None, 4).size == MAX_DEFAULT_SAMPLES  # a long run's default output
    assert _timepts(50.0, None, 4).size == 501


def test_a_request_beyond_the_memory_budget_is_refused_up_front(monkeypatch):
    monkeypatch.setattr(limits, "memory_budget", lambda: 2**20)
    t = np.linspace(0.0, 10.0, 100_001)
    with pytest.raises(TooLargeError, match=r"100001 samples of 4 agents needs about .* MiB"):
        simulate(FIG2B, random_state(FIG2B.graph, seed=0), t)


def test_the_cli_refuses_it_with_exit_2_and_the_estimate(monkeypatch, capsys):
    monkeypatch.setattr(limits, "memory_budget", lambda: 2**20)
    argv = ["simulate", "--graph", "1>2,2>1", "--alpha", "1,2", "--samples", "100000"]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) <= 3 and "needs about" in err[0] and "fewer --samples" in err[0]


CASES = {
    "circling": (FIG2B, 40.0),
    "periodic": (cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, math.pi / 2]), 30.0),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_chunked_classification_equals_the_whole_array(name, monkeypatch):
    system, t_final = CASES[name]
    traj = simulate(system, manifold_state(system, seed=1), np.linspace(0.0, t_final, 301))
    whole = classify(traj)
    monkeypatch.setattr(tau_run, "KEEP_BYTES", 0)  # the last half is integrated again
    chunked = classify(traj)
    assert whole.kind == name and chunked.kind == name
    assert dict(chunked.numbers) == dict(whole.numbers)


def test_classify_does_not_compute_every_samples_shape():
    """Only the last sample's shape is read: the run's (K, n) shape arrays stay unbuilt."""
    traj = simulate(FIG2B, manifold_state(FIG2B, seed=1), np.linspace(0.0, 40.0, 301))
    classify(traj)
    assert "_shape_controls" not in vars(traj)


def test_the_bench_reads_the_peak_of_its_subprocess_alone():
    from cbopt.bench.memory import peak_of

    _, small = peak_of(("-c", "pass"))
    _, big = peak_of(("-c", "import numpy as np; a = np.ones(25_000_000); a += 1"))
    assert big - small == pytest.approx(200.0, abs=30.0)  # 25e6 doubles = 200 MB
