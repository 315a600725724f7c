"""Batched studies: chunks simulated as one batch store what the per-case path stores."""

from __future__ import annotations

import json
import sqlite3
import textwrap

import numpy as np
import pytest

import cbopt.study.batched as batched
from cbopt.study import load_study, plan_study, run_study, store_path
from cbopt.study.executors import InlineExecutor

pytest.importorskip("heyoka")

STUDY = """
name = "batched"
task = "simulate"

[fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]
t_final = 20
samples = 201

[sweep.grid]
seed = "range(12, 20)"
"""


@pytest.fixture
def spec(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY))
    return load_study(path)


def _rows(spec, results) -> dict[str, tuple]:
    con = sqlite3.connect(store_path(spec, results))
    rows = con.execute("SELECT id, status, result, attempts FROM cases").fetchall()
    con.close()
    return {cid: (status, json.loads(result), attempts) for cid, status, result, attempts in rows}


def _run(spec, results, engine, **kw):
    return run_study(
        spec,
        results=results,
        executor=InlineExecutor(),
        workers=1,
        chunk_size=3,
        progress=False,
        engine=engine,
        **kw,
    )


def test_batched_study_stores_the_per_case_outcomes(spec, tmp_path):
    """heyoka batches of 3 against CVODES case by case: same outcomes, collisions, ends."""
    per_case = _run(spec, tmp_path / "per_case", "cvodes")
    batch = _run(spec, tmp_path / "batched", "heyoka")
    assert per_case.done == batch.done == len(plan_study(spec).unique()) == 8
    a, b = _rows(spec, tmp_path / "per_case"), _rows(spec, tmp_path / "batched")
    assert a.keys() == b.keys()
    kinds = set()
    for cid in a:
        ra, rb = a[cid][1], b[cid][1]
        assert (ra["outcome"], ra["status"]) == (rb["outcome"], rb["status"]), cid
        kinds.add(ra["outcome"])
        if ra["collision"]:
            assert ra["collision"]["agents"] == rb["collision"]["agents"]
            assert ra["collision"]["time"] == pytest.approx(rb["collision"]["time"], abs=1e-5)
        assert ra["t_end"] == pytest.approx(rb["t_end"], abs=1e-5)
    assert {"collision", "circling"} <= kinds  # both branches of the batch are exercised


def test_interrupted_batch_resumes_without_duplicates(spec, tmp_path, monkeypatch):
    """Ctrl-C while the third batch runs: two whole batches are kept, the rest is run once."""
    calls = []
    real = batched.simulate_many

    def interrupting(cases, engine):
        calls.append(len(cases))
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(cases, engine)

    monkeypatch.setattr(batched, "simulate_many", interrupting)
    first = _run(spec, tmp_path, "heyoka")
    assert first.interrupted and first.done == 6 and first.pending == 2
    monkeypatch.setattr(batched, "simulate_many", real)
    second = _run(spec, tmp_path, "heyoka")
    assert (second.ran, second.skipped, second.done, second.pending) == (2, 6, 8, 0)
    rows = _rows(spec, tmp_path)
    assert len(rows) == 8 and all(attempts == 1 for _, _, attempts in rows.values())


@pytest.mark.parametrize(
    ("compiled", "engine"),
    [(True, "cvodes"), (False, "cvodes"), (True, "heyoka")],
    ids=["compiled", "numpy", "heyoka"],
)
def test_classify_many_gives_each_run_its_classify_outcome(compiled, engine, monkeypatch):
    """Stacked continuations: the kinds and numbers of `classify`, run by run.

    Fig 2b (circling) and Fig 2d (periodic) runs, a collision and a run that is
    not on the CB manifold yet (decided before any continuation); with the
    compiled feature kernels and with numpy (no compiler), continued by
    CVODES (classify's own integrator) or heyoka (another integrator: its
    numbers agree to the continuation's tolerance).
    """
    import cbopt._classify_batch as stacked
    from cbopt import cb_system, classify, manifold_state, random_state, simulate
    from cbopt._classify_batch import classify_many

    if not compiled:
        monkeypatch.setattr(stacked, "feature_kernels", lambda structure, block=0: None)

    from _helpers import FIG2, FIG2_GRAPH

    t = np.linspace(0.0, 30.0, 301)
    runs = []
    for fig, seeds in (("b", (0, 1, 2)), ("d", (0, 1))):
        system = cb_system(FIG2_GRAPH, FIG2[fig])
        runs += [simulate(system, manifold_state(system, seed=s), t) for s in seeds]
    b = cb_system(FIG2_GRAPH, FIG2["b"])
    runs.append(simulate(b, random_state(b.graph, seed=14), t))  # collides
    runs.append(simulate(b, random_state(b.graph, seed=3), t[:21]))  # not on the manifold
    many = classify_many(runs, engine=engine)
    one = [classify(r) for r in runs]
    assert [o.kind for o in many] == [o.kind for o in one]
    assert {"circling", "periodic", "collision", "undetermined"} <= {o.kind for o in one}
    for a, b_ in zip(many, one, strict=True):
        assert a.numbers.keys() == b_.numbers.keys()
        for key, value in a.numbers.items():
            if key in ("shape_drift", "period_spread", "return_spread") and value < 1e-6:
                assert b_.numbers[key] < 1e-6, key  # noise below the settling tolerance
            elif isinstance(value, float):
                assert value == pytest.approx(b_.numbers[key], rel=1e-6, abs=1e-7), key
            else:
                assert value == b_.numbers[key], key
