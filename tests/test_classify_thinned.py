"""The thinned first pass of `classify_many`: classify's kinds, decided on fewer samples.

The pass reads every COARSE-th sample of classify's continuation grid and
settles only plainly settled shapes; everything else is continued on the full
grid. These tests check the kinds against `classify` run by run on graphs
with every settled kind and a periodic one, that the pass really settles
runs (it is not bypassed), that classify finds those runs settled too, and
the pass's resolution guard against eigenvalues of a finite-difference
Jacobian.
"""

from __future__ import annotations

import numpy as np
import pytest

import cbopt._classify_batch as stacked
from cbopt import cb_system, classify, manifold_state, random_state
from cbopt.batch import simulate_batch
from cbopt.study.batched import case_trajectory

from _helpers import FIG2, FIG2_GRAPH

GRAPHS = [
    (FIG2_GRAPH, FIG2["a"]),  # rectilinear
    (FIG2_GRAPH, FIG2["b"]),  # circling
    (FIG2_GRAPH, FIG2["c"]),  # pure shape
    (FIG2_GRAPH, FIG2["d"]),  # periodic: never settled by the thinned pass
    ("1>2,2>3,3>4,4>1,5>1,6>5", (0.9, 0.9, 0.9, 0.9, 0.5, 0.3)),  # a two-tier branch
]


def _runs(graph, alpha, count=4):
    system = cb_system(graph, alpha)
    x0 = np.stack(
        [manifold_state(system, seed=k) for k in range(count)]
        + [random_state(system.graph, seed=k) for k in range(count)]
    )
    res = simulate_batch(system, x0, np.linspace(0.0, 40.0, 401), engine="heyoka")
    return [case_trajectory(res, c, system) for c in range(len(x0))]


@pytest.fixture
def passes(monkeypatch):
    """How many runs each pass (thinned, full) was asked to continue."""
    seen = {"thin": 0, "full": 0}
    first_horizon = stacked._stacked_first_horizon

    def spy(conts, horizon, engine, thin=1):
        seen["thin" if thin > 1 else "full"] += len(conts)
        return first_horizon(conts, horizon, engine, thin)

    monkeypatch.setattr(stacked, "_stacked_first_horizon", spy)
    return seen


@pytest.mark.parametrize(("graph", "alpha"), GRAPHS, ids=["a", "b", "c", "d", "branch"])
def test_thinned_pass_gives_classify_kinds(graph, alpha, passes):
    runs = _runs(graph, alpha)
    many = stacked.classify_many(runs, engine="heyoka")
    one = [classify(r) for r in runs]
    assert [o.kind for o in many] == [o.kind for o in one]
    settled = sum(o.kind in stacked.SETTLED_KINDS for o in one)
    if settled:
        assert passes["thin"] >= settled and passes["full"] < passes["thin"]
    if "periodic" in {o.kind for o in one}:
        assert passes["full"] >= sum(o.kind == "periodic" for o in one)
    for a, b in zip(many, one, strict=True):
        if a.kind in stacked.SETTLED_KINDS:
            if a.numbers["shape_drift"] < stacked.SETTLED_MARGIN * 1e-6:  # settled thinned
                assert b.numbers["shape_drift"] < 1e-6
            for key in ("lambda_dot", "heading_spread", "turn_rate_tau"):
                assert a.numbers[key] == pytest.approx(b.numbers[key], rel=1e-6, abs=1e-7)


def test_thinned_pass_with_cvodes_continuations(passes):
    runs = _runs(FIG2_GRAPH, FIG2["b"], count=3)
    many = stacked.classify_many(runs, engine="cvodes")
    assert [o.kind for o in many] == [classify(r).kind for r in runs]
    assert passes["thin"] > 0


def _fd_jacobian(model, w, alpha, h=1e-6):
    flat = w.reshape(-1, order="F")
    cols = []
    for j in range(flat.size):
        step = np.zeros_like(flat)
        step[j] = h
        plus = np.asarray(
            model.similarity_dynamics((flat + step).reshape(w.shape, order="F"), alpha)[0]
        )
        minus = np.asarray(
            model.similarity_dynamics((flat - step).reshape(w.shape, order="F"), alpha)[0]
        )
        cols.append((plus - minus).reshape(-1, order="F") / (2 * h))
    return np.stack(cols, axis=1)


def test_resolution_guard_matches_the_shape_modes():
    from cbopt._tau_run import Continuation
    from cbopt.classify import CONTINUATION_METHOD, final_shape

    run = _runs(FIG2_GRAPH, FIG2["b"], count=1)[0]
    cont = Continuation(run, CONTINUATION_METHOD, final_shape(run))
    nf = cont.nf
    w = cont.start[: 2 * nf].reshape(2, nf, order="F")
    omega = np.abs(np.linalg.eigvals(_fd_jacobian(cont.model, w, cont.alpha)).imag).max()
    assert omega > 0.1  # Fig 2b's shape modes turn
    limit = np.pi / 4 / omega
    y = cont.start[None, :]
    assert stacked._resolved([cont], y, 0.99 * limit)[0]
    assert not stacked._resolved([cont], y, 1.01 * limit)[0]
