"""``simulate --save`` (npz, csv, parquet), event objects in JSON and text, ``--plot-time``.

Checks: a run saved to each format and read back with numpy, pandas and pyarrow
equals the in-memory run of `cbopt.schedule.simulate_schedule` from the same start
(states, shape variables, every agent over every segment); ``heading`` is ``phi``
wrapped; the events are objects with the graphs around them.
"""

import math

import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from _cli_helpers import assert_bad, run, run_json
from PIL import Image

from cbopt import cb_system
from cbopt.initial import random_state
from cbopt.runfiles import COLUMNS
from cbopt.schedule import parse_event, simulate_schedule

FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = "pi/3,pi/4,5*pi/12,pi/6"
EVENTS = ["4:lose 4", "6:join 5>1 alpha=0.3"]
ARGV = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "10", "--samples", "101"]
ARGV += ["--engine", "cvodes"]  # the library's default engine, as `reference` runs
ARGV += [x for e in EVENTS for x in ("--event", e)]


@pytest.fixture(scope="module")
def reference():
    """The run in memory, as the CLI runs it (seed 0, random start, default tolerances)."""
    system = cb_system(FIG2, [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])
    x0 = random_state(system.graph, seed=0)
    events = [parse_event(e) for e in EVENTS]
    return simulate_schedule(system, x0, np.linspace(0.0, 10.0, 101), events)


def _expected(run, label):
    """Times, states (K, 3) and kappa, theta, rho (K,) of one agent over all its segments."""
    t, x, shape = [], [], []
    for seg in run.segments:
        if label not in seg.graph.labels:
            continue
        i = seg.graph.index(label)
        start = 1 if t and t[-1][-1] == seg.time[0] else 0  # an event: the value before it
        t.append(seg.time[start:])
        x.append(seg.states[start:, i])
        shape.append(np.column_stack([seg.kappa[start:, i], seg.theta[start:, i],
                                      seg.rho[start:, i]]))  # fmt: skip
    return np.concatenate(t), np.concatenate(x), np.concatenate(shape)


def test_npz_equals_the_in_memory_run(capsys, tmp_path, reference):
    path = tmp_path / "run.npz"
    assert run_json(capsys, *ARGV, "--save", path)["saved"] == str(path)
    with np.load(path) as data:
        labels = [str(v) for v in data["labels"]]
        assert labels == ["1", "2", "3", "4", "5"]
        t = data["t"]
        assert np.all(np.diff(t) > 0) and t[0] == 0.0 and t[-1] == 10.0
        for j, lab in enumerate([1, 2, 3, 4, 5]):
            tt, xx, shape = _expected(reference, lab)
            rows = np.isin(t, tt)
            assert np.array_equal(data["states"][rows, j], xx)
            assert np.all(np.isnan(data["states"][~rows, j]))  # absent: NaN
            got = np.column_stack([data[k][rows, j] for k in ("kappa", "theta", "rho")])
            assert np.array_equal(got, shape)
        assert np.allclose(np.exp(1j * data["heading"][:, :4][:41]),
                           np.exp(1j * data["states"][:41, :4, 2]))  # fmt: skip
        assert '"alpha"' in str(data["parameters"])


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_long_tables_equal_the_in_memory_run(capsys, tmp_path, reference, suffix):
    path = tmp_path / f"run{suffix}"
    run_json(capsys, *ARGV, "--save", path)
    if suffix == ".csv":
        table = pd.read_csv(path, dtype={"agent": str})
    else:
        arrow = pq.read_table(path)
        assert b"cbopt" in arrow.schema.metadata
        table = arrow.to_pandas()
    assert tuple(table.columns) == COLUMNS
    for lab in (1, 2, 3, 4, 5):
        rows = table[table["agent"] == str(lab)]
        tt, xx, shape = _expected(reference, lab)
        assert np.array_equal(rows["t"].to_numpy(), tt)
        assert np.array_equal(rows[["x", "y", "phi"]].to_numpy(), xx)
        assert np.array_equal(rows[["kappa", "theta", "rho"]].to_numpy(), shape)
        wrapped = rows["heading"].to_numpy()
        assert np.all((wrapped > -math.pi) & (wrapped <= math.pi))
        assert np.allclose(np.exp(1j * wrapped), np.exp(1j * xx[:, 2]))


def test_phi_is_unwrapped(capsys, tmp_path):
    path = tmp_path / "long.npz"
    run_json(capsys, "simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "30",
             "--start", "manifold", "--save", path)  # fmt: skip
    out = run_json(capsys, "simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "30",
                   "--start", "manifold")  # fmt: skip
    for lab, (_, _, phi_end) in out["final_state"].items():
        assert out["final_heading"][lab] == pytest.approx(math.remainder(phi_end, 2 * math.pi))
    with np.load(path) as data:
        phi = data["states"][:, :, 2]
        assert np.abs(phi).max() > 2 * math.pi  # circling: the heading keeps turning
        assert np.abs(np.diff(phi, axis=0)).max() < 1.0  # continuous, never wrapped


def test_events_are_objects_with_graphs_and_a_timeline(capsys, tmp_path):
    out = run_json(capsys, *ARGV)
    lose, join = out["events"]
    assert lose == {"time": 4.0, "kind": "lose", "agent": 4, "retarget": "reject",
                    "graph_before": FIG2, "graph_after": "1>2,2>3,3>1"}  # fmt: skip
    assert join["kind"] == "join" and join["target"] == 1 and join["alpha"] == 0.3
    assert (join["graph_before"], join["graph_after"]) == ("1>2,2>3,3>1", "1>2,2>3,3>1,5>1")
    assert out["event_reprs"][0].startswith("Loss(")
    code, text, _ = run(capsys, *ARGV)
    assert code == 0
    lines = [line for line in text.splitlines() if line.startswith("event:")]
    assert len(lines) == 2 and "t = 4" in lines[0] and "agent 5 joins" in lines[1]


def test_plot_time_draws_a_window(capsys, tmp_path):
    png = tmp_path / "w.png"
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "20"]
    code, _, err = run(capsys, *argv, "--plot", png, "--plot-time", "5:15")
    assert code == 0, err
    assert Image.open(png).size[0] > 100
    assert_bad(capsys, [*argv, "--plot", png, "--plot-time", "15:5"], "T0 < T1")
    assert_bad(capsys, [*argv, "--plot", png, "--plot-time", "30:40"], "--plot-time")


def test_bad_save_names_exit_2(capsys, tmp_path):
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "1"]
    assert_bad(capsys, [*argv, "--save", tmp_path / "run.txt"], ".npz")
    assert_bad(capsys, [*argv, "--save", tmp_path], "folder")
    assert not list(tmp_path.iterdir())
