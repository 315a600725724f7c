"""Runs of one study at the same time share its cases: none is computed twice.

Claims on cases live in the store (`cbopt.study.claims`): two real `cbopt study
run` processes split the work; a run leaves the cases a live run holds to it
and waits for them; the claims of a dead run are taken over.
"""

from __future__ import annotations

import json
import os
import socket
import sqlite3
import subprocess
import sys
import threading
import time

from cbopt.study import Store, claims, load_study, plan_study, run_study, store_path

STUDY = """
name = "shared"
task = "simulate"
[fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]
t_final = 20
[sweep.grid]
seed = "range(0, {n})"
"""


def _spec(tmp_path, n: int):
    path = tmp_path / "shared.toml"
    path.write_text(STUDY.format(n=n))
    return path, load_study(path)


def _rows(db) -> dict[str, tuple]:
    con = sqlite3.connect(db)
    try:
        rows = con.execute("SELECT id, status, attempts, worker FROM cases").fetchall()
        return {cid: rest for cid, *rest in rows}
    finally:
        con.close()


def _left(db) -> tuple[int, int]:
    con = sqlite3.connect(db)
    try:
        query = "SELECT COUNT(*) FROM {}"
        return tuple(con.execute(query.format(t)).fetchone()[0] for t in ("claims", "runs"))
    finally:
        con.close()


def test_two_runs_at_once_share_the_cases(tmp_path):
    n = 24
    path, spec = _spec(tmp_path, n)
    cmd = [sys.executable, "-m", "cbopt.cli", "study", "run", str(path)]
    cmd += ["--results", str(tmp_path), "--executor", "serial", "--json"]
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)]
    procs.append(subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
    outs = [p.communicate(timeout=300) for p in procs]
    assert [p.returncode for p in procs] == [0, 0], [e for _, e in outs]
    a, b = (json.loads(out) for out, _ in outs)
    # every case computed exactly once, by one of the two runs
    assert a["ran"] + b["ran"] == n
    assert a["ran"] + a["others"] + a["skipped"] == n == b["ran"] + b["others"] + b["skipped"]
    assert a["done"] == b["done"] == n
    rows = _rows(store_path(spec, tmp_path))
    assert set(rows) == set(plan_study(spec).unique())
    assert all(status == "done" and attempts == 1 for status, attempts, _ in rows.values())
    pids = {int(w.rsplit(":", 1)[1]) for _, _, w in rows.values()}
    assert pids <= {p.pid for p in procs}
    assert _left(store_path(spec, tmp_path)) == (0, 0)  # both runs cleaned up


def _hold(db, ids, pid: int, host: str | None = None, age: float = 0.0) -> claims.Owner:
    """Register a run (pid on host, heartbeat `age` s old) holding claims on `ids`."""
    owner = claims.Owner(f"other-{pid}", host or socket.gethostname(), pid)
    con = sqlite3.connect(db, isolation_level=None)
    con.execute("BEGIN IMMEDIATE")
    claims.join(con, owner)
    con.execute("UPDATE runs SET heartbeat = heartbeat - ? WHERE owner = ?", (age, owner.token))
    con.executemany("INSERT INTO claims VALUES (?, ?)", [(i, owner.token) for i in ids])
    con.execute("COMMIT")
    con.close()
    return owner


def _dead_pid() -> int:
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def test_the_claims_of_a_dead_run_are_taken_over(tmp_path):
    n = 6
    _, spec = _spec(tmp_path, n)
    db = store_path(spec, tmp_path)
    ids = list(plan_study(spec).unique())
    Store(db).close()  # an empty store
    _hold(db, ids[:2], _dead_pid())  # killed on this host: its pid is gone
    _hold(db, ids[2:4], 1, host="elsewhere", age=2 * claims.STALE_AFTER)  # silent too long
    if claims.birth(os.getpid()) is not None:  # its pid now belongs to another process
        reused = _hold(db, ids[4:], os.getpid())
        con = sqlite3.connect(db)
        con.execute("UPDATE runs SET birth = birth - 1 WHERE owner = ?", (reused.token,))
        con.commit()
        con.close()
    else:
        _hold(db, ids[4:], _dead_pid())
    summary = run_study(spec, results=tmp_path, executor="serial", progress=False)
    assert (summary.ran, summary.others, summary.done) == (n, 0, n)
    assert all(attempts == 1 for _, attempts, _ in _rows(db).values())
    assert _left(db) == (0, 0)


def test_cases_a_live_run_holds_are_left_to_it(tmp_path):
    n = 4
    _, spec = _spec(tmp_path, n)
    db = store_path(spec, tmp_path)
    ids = list(plan_study(spec).unique())
    Store(db).close()
    # held by a live run on another host (fresh heartbeat), and by a live pid here
    _hold(db, ids[:1], 1, host="elsewhere")
    _hold(db, ids[1:2], os.getpid())
    out = {}

    def run() -> None:
        out["s"] = run_study(spec, results=tmp_path, executor="serial", progress=False)

    runner = threading.Thread(target=run)
    runner.start()
    deadline = time.monotonic() + 60
    while len(_rows(db)) < n - 2 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(3 * 0.5)  # a few of the runner's looks at the held cases
    assert runner.is_alive() and set(_rows(db)) == set(ids[2:])  # it waits for the two
    # the other runs finish their cases: the waiting run counts them and ends
    with Store(db) as other:
        for cid in ids[:2]:
            other.record(_fake_result(cid), "simulate", "{}")
    runner.join(timeout=60)
    assert not runner.is_alive()
    s = out["s"]
    assert (s.ran, s.others, s.done, s.pending) == (n - 2, 2, n, 0)
    assert all(attempts == 1 for _, attempts, _ in _rows(db).values())


def _fake_result(cid: str):
    from cbopt.study.store import CaseResult

    finished = "2024-01-01T00:00:00+00:00"
    return CaseResult(cid, "done", "{}", None, None, 0.0, "elsewhere:1", finished)
