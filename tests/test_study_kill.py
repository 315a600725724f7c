"""Killing the runner mid-study loses nothing that was finished, and a rerun completes it.

The runner runs as ``python -m cbopt.cli study run ...`` in a subprocess with the
process executor (2 workers, one case per chunk); the test polls the SQLite
store until some but not all cases are done, then sends SIGKILL (or SIGINT).
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time

import pytest

from cbopt.study import load_study, plan_study, run_study, store_path

STUDY = """
name = "killme"
task = "simulate"
chunk_size = 1

[fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]
t_final = 60

[sweep.grid]
seed = "range(0, 10)"
start = ["random", "manifold"]
"""
N = 20


def _done(db) -> int:
    if not db.exists():
        return 0
    try:
        con = sqlite3.connect(f"file:{db}?mode=ro", uri=True, timeout=1)
        try:
            return con.execute("SELECT COUNT(*) FROM cases WHERE status = 'done'").fetchone()[0]
        finally:
            con.close()
    except sqlite3.OperationalError:
        return 0


def _start(path, results):
    cmd = [
        sys.executable,
        "-m",
        "cbopt.cli",
        "study",
        "run",
        str(path),
        "--results",
        str(results),
        "--workers",
        "2",
        "--json",
    ]
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _interrupt_midway(proc, db, sig) -> int:
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        done = _done(db)
        if 0 < done < N // 2:
            proc.send_signal(sig)
            return done
        if proc.poll() is not None:
            break
        time.sleep(0.01)
    proc.kill()
    pytest.fail(f"could not catch the run midway (done = {_done(db)}, rc = {proc.poll()})")


def _rows(db) -> list[tuple]:
    con = sqlite3.connect(db)
    try:
        return con.execute("SELECT id, status, result, attempts FROM cases ORDER BY id").fetchall()
    finally:
        con.close()


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted serial run of the same study: id -> result JSON."""
    tmp = tmp_path_factory.mktemp("reference")
    path = tmp / "killme.toml"
    path.write_text(STUDY)
    spec = load_study(path)
    run_study(spec, results=tmp, executor="serial", progress=False)
    return spec, {cid: json.loads(result) for cid, _, result, _ in _rows(store_path(spec, tmp))}


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGINT], ids=["sigkill", "sigint"])
def test_interrupted_run_resumes_without_loss_or_duplicates(tmp_path, reference, sig):
    spec, expected = reference
    path = tmp_path / "killme.toml"
    path.write_text(STUDY)
    db = store_path(load_study(path), tmp_path)
    proc = _start(path, tmp_path)
    seen = _interrupt_midway(proc, db, sig)
    out, err = proc.communicate(timeout=60)
    if sig == signal.SIGKILL:
        assert proc.returncode == -signal.SIGKILL
    else:
        assert proc.returncode == 130, err
        assert "interrupted:" in err and f"of {N} cases done and saved" in err
    partial = _rows(db)
    con = sqlite3.connect(db)
    killed_workers = {w for (w,) in con.execute("SELECT DISTINCT worker FROM cases")}
    con.close()
    assert seen <= len(partial) < N
    assert all(status == "done" for _, status, _, _ in partial)

    rerun = _start(path, tmp_path)
    out, err = rerun.communicate(timeout=300)
    assert rerun.returncode == 0, err
    summary = json.loads(out)
    assert summary["ran"] == N - len(partial) and summary["skipped"] == len(partial)
    rows = _rows(db)
    ids = [cid for cid, _, _, _ in rows]
    assert len(ids) == len(set(ids)) == N
    assert set(ids) == set(plan_study(spec).unique()) == set(expected)
    assert all(attempts == 1 and status == "done" for _, status, _, attempts in rows)
    assert {cid: json.loads(result) for cid, _, result, _ in rows} == expected
    if sig == signal.SIGKILL:  # the killed run's workers saw their parent die and exited
        _assert_gone({int(w.rsplit(":", 1)[1]) for w in killed_workers})


def _assert_gone(pids: set[int], timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    alive = set(pids)
    while alive and time.monotonic() < deadline:
        for pid in list(alive):
            try:
                os.kill(pid, 0)
            except ProcessLookupError:
                alive.discard(pid)
        time.sleep(0.1)
    assert not alive, f"worker processes {sorted(alive)} outlived the killed runner"
