"""The study runner: executors agree, resume skips, failures are recorded, Ctrl-C keeps work."""

from __future__ import annotations

import json
import sqlite3
import textwrap

import pytest

from cbopt.study import (
    Param,
    load_study,
    plan_study,
    register_task,
    run_study,
    store_path,
    study_status,
)

STUDY = """
name = "agree"

[parts.sim]
task = "simulate"
[parts.sim.fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]
t_final = 30
[parts.sim.sweep.grid]
seed = "range(0, 6)"
start = ["random", "manifold"]

[parts.broken]
task = "simulate"
[parts.broken.fixed]
graph = "1>2,2>1"
alpha = [1.0, 2.0]
collision_distance = 100.0  # every start is within it: the case fails

[parts.stab]
task = "stability"
[parts.stab.fixed]
graph = "1>2,2>1,3>1"
alpha = { 1 = 1.6, 2 = 1.1 }
[parts.stab.sweep.grid]
alpha.3 = "linspace(-pi, pi, 5)"
mu.3 = [1.0, 2.0]
"""


def _study(tmp_path, text: str = STUDY, name: str = "study.toml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return load_study(path)


def _stored(spec, results) -> dict[str, tuple]:
    con = sqlite3.connect(store_path(spec, results))
    rows = con.execute("SELECT id, status, result, error, attempts FROM cases").fetchall()
    con.close()
    return {r[0]: r[1:] for r in rows}


def _results(spec, results) -> dict[str, tuple]:
    """Per case id: status, parsed result JSON and error line (no timing/worker)."""
    return {
        cid: (status, json.loads(result) if result else None, error)
        for cid, (status, result, error, _) in _stored(spec, results).items()
    }


@pytest.mark.slow
def test_process_and_dask_executors_match_serial(tmp_path):
    from dask.distributed import LocalCluster

    spec = _study(tmp_path)
    planned = set(plan_study(spec).unique())
    serial = run_study(spec, results=tmp_path / "serial", executor="serial", progress=False)
    assert (serial.done, serial.failed, serial.pending) == (len(planned) - 1, 1, 0)
    reference = _results(spec, tmp_path / "serial")
    assert set(reference) == planned

    runs = {
        "process": {"executor": "process", "workers": 2, "chunk_size": 3},
        "dask": {"executor": "dask", "workers": 2},
    }
    for name, options in runs.items():
        summary = run_study(spec, results=tmp_path / name, progress=False, **options)
        assert summary.workers == 2 and summary.ran == len(planned), name
        assert _results(spec, tmp_path / name) == reference, name
    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=":0"
    ) as cluster:
        joined = run_study(
            spec,
            results=tmp_path / "joined",
            executor="dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert joined.workers == 2
    assert _results(spec, tmp_path / "joined") == reference

    con = sqlite3.connect(store_path(spec, tmp_path / "process"))
    workers = {w for (w,) in con.execute("SELECT worker FROM cases")}
    mode = con.execute("PRAGMA journal_mode").fetchone()[0]
    assert len(workers) >= 1 and mode == "wal"


def test_rerun_skips_finished_cases_and_never_overwrites(tmp_path):
    spec = _study(tmp_path)
    first = run_study(spec, results=tmp_path, executor="serial", progress=False)
    before = (
        sqlite3.connect(store_path(spec, tmp_path))
        .execute("SELECT id, finished_at, result, attempts FROM cases ORDER BY id")
        .fetchall()
    )
    again = run_study(spec, results=tmp_path, executor="serial", progress=False)
    assert (again.ran, again.skipped) == (0, first.planned)
    after = (
        sqlite3.connect(store_path(spec, tmp_path))
        .execute("SELECT id, finished_at, result, attempts FROM cases ORDER BY id")
        .fetchall()
    )
    assert after == before

    grown = _study(tmp_path, STUDY.replace("range(0, 6)", "range(0, 7)"), "grown.toml")
    more = run_study(grown, results=tmp_path, executor="serial", progress=False)
    assert more.ran == 2 and more.skipped == first.planned
    shrunk = _study(tmp_path, STUDY.replace("range(0, 6)", "range(0, 5)"), "shrunk.toml")
    status = study_status(shrunk, tmp_path)
    assert status.other == 4 and status.pending == 0
    assert {p.part: p.failed for p in status.parts} == {"sim": 0, "broken": 1, "stab": 0}

    manifest = json.loads((tmp_path / "agree" / "manifest.json").read_text())
    assert len(manifest["runs"]) == 3 and manifest["runs"][-1]["status"] == "finished"
    assert manifest["versions"]["cbopt"] and manifest["versions"]["casadi"]
    assert manifest["seeds"]["sim"]["case_seeds"] == list(range(7))
    assert manifest["study"]["parts"]["sim"]["task_version"] == "1"


_FLAKY = {"fail": True}


def flaky_task(params):
    """Fails on odd seeds while _FLAKY["fail"] is set."""
    if _FLAKY["fail"] and params["seed"] % 2:
        raise ValueError(f"odd seed {params['seed']}\nsecond line")
    return {"seed": params["seed"]}


def interrupting_task(params):
    """Ctrl-C arrives while case seed 3 runs."""
    if params["seed"] == 3:
        raise KeyboardInterrupt
    return {"seed": params["seed"]}


register_task("flaky", flaky_task, 1, {"seed": Param("int", 0)}, system=False)
register_task("interrupting", interrupting_task, 1, {"seed": Param("int", 0)}, system=False)


def test_failures_are_recorded_and_retried(tmp_path):
    text = 'name = "flaky"\ntask = "flaky"\n[sweep.grid]\nseed = "range(6)"\n'
    spec = _study(tmp_path, text)
    _FLAKY["fail"] = True
    first = run_study(spec, results=tmp_path, executor="serial", progress=False)
    assert (first.done, first.failed, first.ran_failed) == (3, 3, 3)
    con = sqlite3.connect(store_path(spec, tmp_path))
    errors = con.execute("SELECT error, traceback FROM cases WHERE status = 'failed'").fetchall()
    assert {e for e, _ in errors} == {f"ValueError: odd seed {s}" for s in (1, 3, 5)}
    assert all("Traceback" in tb and "flaky_task" in tb for _, tb in errors)

    _FLAKY["fail"] = False
    assert run_study(spec, results=tmp_path, executor="serial", progress=False).ran == 0
    retry = run_study(spec, results=tmp_path, executor="serial", retry_failed=True, progress=False)
    assert (retry.ran, retry.done, retry.failed) == (3, 6, 0)
    rows = dict(con.execute("SELECT json_extract(result, '$.seed'), attempts FROM cases"))
    assert rows == {0: 1, 1: 2, 2: 1, 3: 2, 4: 1, 5: 2}


def test_keyboard_interrupt_keeps_finished_cases(tmp_path):
    text = 'name = "ctrlc"\ntask = "interrupting"\n[sweep.grid]\nseed = "range(6)"\n'
    spec = _study(tmp_path, text)
    summary = run_study(spec, results=tmp_path, executor="serial", progress=False)
    assert summary.interrupted and (summary.done, summary.pending) == (3, 3)
    manifest = json.loads((tmp_path / "ctrlc" / "manifest.json").read_text())
    assert manifest["runs"][-1]["status"] == "interrupted"


def test_cli_run_status_report_export(tmp_path, capsys):
    from cbopt.cli import main

    path = tmp_path / "study.toml"
    path.write_text(STUDY)
    args = ["--results", str(tmp_path / "r")]
    assert main(["study", "status", str(path), *args, "--json"]) == 0
    status = json.loads(capsys.readouterr().out)
    assert status["pending"] == status["planned"] == 23
    # one case fails by design: exit code 1, everything else done
    assert main(["study", "run", str(path), *args, "--executor", "serial", "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert (out["done"], out["failed"], out["ran"]) == (22, 1, 23)
    assert (tmp_path / "r" / "agree" / "report.md").exists()
    assert main(["study", "status", str(path), *args]) == 0
    text = capsys.readouterr().out
    assert "22/23 done, 1 failed, 0 pending" in text and "broken (simulate)" in text
    assert main(["study", "export", str(path), *args, "--format", "csv", "--json"]) == 0
    files = json.loads(capsys.readouterr().out)["files"]
    assert sorted(p.rsplit("/", 1)[1] for p in files) == ["broken.csv", "sim.csv", "stab.csv"]
    assert main(["study", "report", str(path), *args]) == 0
    assert "report.md" in capsys.readouterr().out
    assert (
        main(
            [
                "study",
                "run",
                str(path),
                *args,
                "--executor",
                "serial",
                "--scheduler",
                "tcp://localhost:1",
            ]
        )
        == 2
    )
