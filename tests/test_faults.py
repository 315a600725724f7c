"""Faults lose nothing and explain themselves: damaged and read-only stores, the compile
cache, pools whose parent is killed, shared memory, events after a collision, and study
files that cannot run code. Every fault is made with real files and real processes."""

from __future__ import annotations

import glob
import os
import shutil
import sqlite3
import subprocess
import sys
import time

import pytest

from cbopt.cli import main
from cbopt.study import load_study, run_study, store_path

STUDY = """
name = "faults"
task = "simulate"
[fixed]
graph = "1>2,2>1"
alpha = [1.0, 1.2]
t_final = 5
[sweep.grid]
seed = "range(0, 3)"
"""


def _write_study(folder):
    path = folder / "faults.toml"
    path.write_text(STUDY)
    return path


@pytest.fixture(scope="module")
def good_store(tmp_path_factory):
    """Bytes of a finished store of `STUDY` (3 cases done)."""
    tmp = tmp_path_factory.mktemp("good")
    spec = load_study(_write_study(tmp))
    assert run_study(spec, results=tmp, executor="serial", progress=False).done == 3
    db = store_path(spec, tmp)
    con = sqlite3.connect(db)
    con.execute("PRAGMA wal_checkpoint(TRUNCATE)")
    con.close()
    return db.read_bytes()


def _damage(db, kind: str, good: bytes) -> None:
    db.parent.mkdir(parents=True, exist_ok=True)
    if kind == "directory":
        db.mkdir()
        return
    data = {
        "zero_length": b"",
        "truncated": good[: len(good) // 2],
        "random_bytes": os.urandom(len(good)),
        "bad_page": good[:4096] + os.urandom(len(good) - 4096),
    }.get(kind)
    if data is not None:
        db.write_bytes(data)
        return
    con = sqlite3.connect(db)
    if kind == "wrong_schema":
        con.execute("CREATE TABLE cases (a, b)")
    else:  # an SQLite file of something else
        con.execute("CREATE TABLE notes (text)")
    con.commit()
    con.close()


@pytest.mark.parametrize(
    "kind",
    [
        "zero_length",
        "truncated",
        "random_bytes",
        "bad_page",
        "wrong_schema",
        "other_database",
        "directory",
    ],
)
def test_a_damaged_store_is_refused_by_every_verb_and_left_untouched(
    tmp_path, capsys, good_store, kind
):
    study = _write_study(tmp_path)
    db = store_path(load_study(study), tmp_path / "r")
    _damage(db, kind, good_store)
    before = None if db.is_dir() else db.read_bytes()
    for verb in ("run", "status", "report", "export"):
        args = ["study", verb, str(study), "--results", str(tmp_path / "r")]
        assert main([*args, "--executor", "serial"] if verb == "run" else args) == 2, verb
        err = capsys.readouterr().err
        assert f"the store at {db} is damaged (" in err, (verb, err)
        assert len(err.strip().splitlines()) <= 3, err
        if before is None:
            assert db.is_dir() and not any(db.iterdir())
        else:
            assert db.read_bytes() == before, f"{verb} changed the damaged store"
    assert not (db.parent / "manifest.json").exists()  # nothing started


def _unprivileged(cmd: list[str]) -> list[str]:
    """`cmd` such that file permissions bind it (root: without capabilities)."""
    if os.geteuid() != 0:
        return cmd
    setpriv = shutil.which("setpriv")
    if setpriv is None:
        pytest.skip("running as root without setpriv: permissions cannot be enforced")
    return [setpriv, "--inh-caps=-all", "--bounding-set=-all", "--", *cmd]


def _cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "cbopt.cli", *args]


@pytest.mark.parametrize("where", ["store_file", "study_folder", "results_root"])
def test_a_read_only_store_is_refused_before_any_case_runs(tmp_path, good_store, where):
    study = _write_study(tmp_path)
    results = tmp_path / "r"
    db = store_path(load_study(study), results)
    if where != "results_root":
        db.parent.mkdir(parents=True)
        db.write_bytes(good_store)
        con = sqlite3.connect(db)
        con.execute("DELETE FROM cases WHERE rowid = 1")  # one case is left to run
        con.commit()
        con.close()
        before = db.read_bytes()
    else:
        results.mkdir()
    locked = {"store_file": db, "study_folder": db.parent, "results_root": results}[where]
    locked.chmod(0o444 if where == "store_file" else 0o555)
    try:
        cmd = _cli("study", "run", str(study), "--results", str(results), "--executor", "serial")
        proc = subprocess.run(_unprivileged(cmd), capture_output=True, text=True, timeout=120)
    finally:
        locked.chmod(0o755)
    assert proc.returncode == 2, proc.stderr
    refused = ("cannot be written" in proc.stderr and "nothing was run" in proc.stderr) or (
        "cannot create anything in" in proc.stderr  # the --results check, before the study
    )
    assert refused, proc.stderr
    assert len(proc.stderr.strip().splitlines()) <= 3 and "Traceback" not in proc.stderr
    assert not (db.parent / "manifest.json").exists()  # refused before the run began
    if where == "results_root":
        assert not db.parent.exists()
    else:
        assert db.read_bytes() == before


def test_status_reads_a_store_in_a_read_only_folder(tmp_path, good_store):
    import json

    study = _write_study(tmp_path)
    db = store_path(load_study(study), tmp_path / "r")
    db.parent.mkdir(parents=True)
    db.write_bytes(good_store)  # no write-ahead log beside it: nothing is pending
    db.parent.chmod(0o555)
    try:
        cmd = _cli("study", "status", str(study), "--results", str(tmp_path / "r"), "--json")
        proc = subprocess.run(_unprivileged(cmd), capture_output=True, text=True, timeout=120)
    finally:
        db.parent.chmod(0o755)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["done"] == 3
    assert sorted(p.name for p in db.parent.iterdir()) == ["store.sqlite"]


# ------------------------------------------------------ study files cannot run code
FAKE_MODULE = """
from pathlib import Path

from cbopt.study import Param, register_task

Path(__file__).with_name("imported.marker").write_text("{module}")


def shifted_square(params):
    return {{"value": params["x"] ** 2 + 1.0}}


TASK = register_task("{task}", shifted_square, 1, {{"x": Param("number", 0.0)}}, system=False)
NOT_A_TASK = 42
"""


def _fake_distribution(root, monkeypatch, entry: str = "TASK") -> tuple[str, object]:
    """An installed distribution (dist-info on sys.path) whose module marks its import."""
    tag = root.name.replace("-", "_").replace(".", "_")[-24:]
    module, task = f"fake_cbopt_tasks_{tag}", f"shifted_square_{tag}"
    site = root / "site"
    info = site / f"{module}-1.0.dist-info"
    info.mkdir(parents=True)
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {module}\nVersion: 1.0\n")
    (info / "entry_points.txt").write_text(f"[cbopt.tasks]\n{task} = {module}:{entry}\n")
    (site / f"{module}.py").write_text(FAKE_MODULE.format(module=module, task=task))
    monkeypatch.syspath_prepend(str(site))
    return task, site / "imported.marker"


def test_tasks_of_other_packages_come_from_entry_points_only_when_named(tmp_path, monkeypatch):
    task, marker = _fake_distribution(tmp_path, monkeypatch)
    study = _write_study(tmp_path)
    load_study(study)  # a built-in task: no entry point is loaded
    assert main(["study", "status", str(study), "--results", str(tmp_path / "r")]) == 0
    assert not marker.exists()
    path = tmp_path / "ep.toml"
    path.write_text(f'name = "ep"\ntask = "{task}"\n[sweep.grid]\nx = [0.5, 2.0]\n')
    spec = load_study(path)
    assert marker.exists() and spec.parts[0].task.name == task
    summary = run_study(spec, results=tmp_path / "r", executor="serial", progress=False)
    assert (summary.done, summary.failed) == (2, 0)
    con = sqlite3.connect(store_path(spec, tmp_path / "r"))
    values = sorted(v for (v,) in con.execute("SELECT json_extract(result, '$.value') FROM cases"))
    con.close()
    assert values == [0.5**2 + 1.0, 2.0**2 + 1.0]


def test_an_entry_point_that_is_not_a_task_is_refused(tmp_path, monkeypatch):
    from cbopt.study import StudyError

    task, _ = _fake_distribution(tmp_path, monkeypatch, entry="NOT_A_TASK")
    path = tmp_path / "ep.toml"
    path.write_text(f'name = "ep"\ntask = "{task}"\n')
    with pytest.raises(StudyError, match=r"must name the Task .* got 42"):
        load_study(path)


@pytest.mark.parametrize("tiny", [False, True])
def test_a_study_file_with_imports_is_refused_without_importing(
    tmp_path, monkeypatch, capsys, tiny
):
    site = tmp_path / "site"
    site.mkdir()
    (site / "marks_its_import.py").write_text(
        "from pathlib import Path\nPath(__file__).with_name('imported.marker').write_text('x')\n"
    )
    monkeypatch.syspath_prepend(str(site))
    text = STUDY + ("[tiny]\n" if tiny else "") + 'imports = ["marks_its_import"]\n'
    if not tiny:  # top-level keys come before the tables
        text = 'imports = ["marks_its_import"]\n' + STUDY
    path = tmp_path / "imports.toml"
    path.write_text(text)
    args = ["study", "status", str(path), "--results", str(tmp_path / "r"), "--json"]
    assert main([*args, "--tiny"] if tiny else args) == 2
    captured = capsys.readouterr()
    prefix = "tiny.imports" if tiny else "imports"
    assert f"{path}: {prefix}: study files cannot import code" in captured.err
    assert "'cbopt.tasks'" in captured.err and captured.out == ""
    assert not (site / "imported.marker").exists()


# ------------------------------------------------------------------ compile cache
def _functions(tag: str):
    import casadi as ca

    x = ca.SX.sym("x", 3)
    f = ca.Function(f"cbf_{tag}", [x], [ca.sin(x) * x + x**2], ["x"], ["y"])
    other = ca.Function(f"cbo_{tag}", [x], [ca.cos(x)], ["x"], ["y"])
    return f, other


def _compile(f):
    from cbopt.compiled import compiled

    return compiled(f, derivatives=False)  # the same cache, half the compile time


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh compile cache folder (not created yet) and the compiler settings cleared."""
    from cbopt.compiled import compiler

    for name in ("CBOPT_NO_COMPILE", "CBOPT_CC"):
        monkeypatch.delenv(name, raising=False)
    if compiler() is None:
        pytest.skip("no C compiler")
    folder = tmp_path / "cache"
    monkeypatch.setenv("CBOPT_CACHE_DIR", str(folder))
    return folder


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """Two functions and their libraries, compiled once into a cache of their own."""
    folder = tmp_path_factory.mktemp("built")
    f, other = _functions(f"m{os.getpid()}")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CBOPT_CACHE_DIR", str(folder))
        for name in ("CBOPT_NO_COMPILE", "CBOPT_CC"):
            mp.delenv(name, raising=False)
        if _compile(f) is None or _compile(other) is None:
            pytest.skip("no C compiler")
    return f, _library(folder, f), _library(folder, other)


def _library(folder, f):
    (path,) = folder.glob(f"{f.name()}_*.so")
    return path


def _replace(path, data: bytes) -> None:
    """New contents under the same name (a new file: a loaded library stays intact)."""
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    os.replace(tmp, path)


@pytest.mark.parametrize("kind", ["truncated", "random_bytes", "foreign", "foreign_with_sum"])
def test_a_damaged_or_foreign_library_is_rebuilt(cache, built, kind):
    import numpy as np

    from cbopt.compiled import verified

    f, good, foreign = built
    cache.mkdir(mode=0o700)
    target = cache / good.name  # a copy: this process never loaded a file of this path
    shutil.copy(good, target)
    shutil.copy(f"{good}.sha256", f"{target}.sha256")
    data = good.read_bytes()
    if kind == "truncated":
        _replace(target, data[: len(data) // 3])
    elif kind == "random_bytes":
        _replace(target, os.urandom(len(data)))
    else:  # another function's library under this one's name
        _replace(target, foreign.read_bytes())
        if kind == "foreign_with_sum":
            shutil.copy(f"{foreign}.sha256", f"{target}.sha256")
    assert not verified(target) or kind == "foreign_with_sum"
    fast = _compile(f)
    assert fast is not None and verified(target)
    x = np.array([0.3, -1.2, 2.5])
    np.testing.assert_allclose(np.asarray(fast(x)).ravel(), np.asarray(f(x)).ravel(), rtol=1e-13)


def test_a_failed_rebuild_falls_back_to_the_virtual_machine(tmp_path, monkeypatch, cache, built):
    f, good, _ = built
    cache.mkdir(mode=0o700)
    target = cache / good.name
    bad = os.urandom(good.stat().st_size)
    target.write_bytes(bad)
    shutil.copy(f"{good}.sha256", f"{target}.sha256")
    # a "compiler" with gcc's identity (same cache key) that cannot build anything
    fake = tmp_path / "fakecc"
    real = shutil.which("gcc") or shutil.which("cc")
    fake.write_text(f'#!/bin/sh\n[ "$1" = --version ] && exec {real} --version\nexit 1\n')
    fake.chmod(0o755)
    monkeypatch.setenv("CBOPT_CC", str(fake))
    with pytest.warns(RuntimeWarning, match="could not compile"):
        assert _compile(f) is None
    assert target.read_bytes() == bad  # never loaded, left for the next good build


def test_the_cache_folder_is_private_and_a_shared_one_is_not_used(tmp_path, monkeypatch, cache):
    f, other = _functions(f"private_{os.getpid()}")
    assert _compile(f) is not None
    assert cache.stat().st_mode & 0o777 == 0o700
    shared = tmp_path / "shared"
    shared.mkdir()
    shared.chmod(0o777)
    monkeypatch.setenv("CBOPT_CACHE_DIR", str(shared))
    with pytest.warns(RuntimeWarning, match="writable by other users"):
        assert _compile(other) is None
    assert not any(shared.iterdir())


COMPILE_ONE = """
import sys
import casadi as ca
import numpy as np
from cbopt.compiled import compiled
x = ca.SX.sym("x", 3)
f = ca.Function(sys.argv[1], [x], [ca.sin(x) * x + x**2], ["x"], ["y"])
g = compiled(f, derivatives=False)
v = np.array([0.3, -1.2, 2.5])
ok = g is not None and np.allclose(np.asarray(g(v)).ravel(), np.asarray(f(v)).ravel(), 0, 1e-13)
sys.exit(0 if ok else 1)
"""


def test_processes_compiling_the_same_function_at_once_share_one_library(cache):
    from cbopt.compiled import verified

    name = f"cbf_together_{os.getpid()}"
    cmd = [sys.executable, "-c", COMPILE_ONE, name]
    procs = [subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True) for _ in range(2)]
    errors = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0, 0], errors
    (target,) = cache.glob(f"{name}_*.so")
    assert verified(target)
    assert sorted(p.name for p in cache.iterdir() if not p.name.endswith(".lock")) == [
        target.name,
        f"{target.name}.sha256",
    ]


# ------------------------------------------- pools and shared memory end with the parent
def _children(pid: int) -> set[int]:
    """Pids whose parent is `pid` (Linux /proc)."""
    out = set()
    for stat in glob.glob("/proc/[0-9]*/stat"):
        try:
            fields = open(stat).read().rpartition(")")[2].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.split("/")[2]))
    return out


def _wait_until(condition, timeout: float, what: str):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = condition()
        if value:
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


def _alive(pids: set[int]) -> set[int]:
    alive = set()
    for pid in pids:
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            continue
        alive.add(pid)
    return alive


def _at_least(n: int, pids: set[int]) -> set[int] | None:
    return pids if len(pids) >= n else None


def _threads(pid: int) -> int:
    try:
        return len(os.listdir(f"/proc/{pid}/task"))
    except OSError:
        return 0


def _maps(pid: int, needle: str) -> bool:
    try:
        return needle in open(f"/proc/{pid}/maps").read()
    except OSError:
        return False


POOL_PARENT = """
import time
from cbopt.pools import process_pool
with process_pool(2) as pool:
    futures = [pool.submit(time.sleep, 120) for _ in range(2)]
    time.sleep(120)
"""

BATCH_PARENT = """
import numpy as np
from cbopt import cb_system
from cbopt.batch import simulate_batch
from cbopt.bench.batch import fig2b_cases
graph, alpha, x0 = fig2b_cases(200, seed=1)
system = cb_system(graph, alpha[0])
simulate_batch(system, x0, np.linspace(0.0, 4000.0, 4001), alpha=alpha, workers=2, max_stack=50)
"""

linux_only = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="reads /proc")


@linux_only
def test_pool_workers_end_when_their_parent_is_killed():
    parent = subprocess.Popen([sys.executable, "-c", POOL_PARENT])
    try:
        # both workers are up and watching their parent (a second thread runs)
        workers = _wait_until(
            lambda: _at_least(2, {p for p in _children(parent.pid) if _threads(p) >= 2}),
            60,
            "workers",
        )
    finally:
        parent.kill()
        parent.wait()
    assert workers
    _wait_until(lambda: not _alive(workers), 15, f"workers {sorted(workers)} to end")


@linux_only
@pytest.mark.skipif(not os.path.isdir("/dev/shm"), reason="needs /dev/shm")
def test_a_killed_batch_leaves_no_workers_and_no_shared_memory():
    parent = subprocess.Popen([sys.executable, "-c", BATCH_PARENT])
    prefix = f"/dev/shm/cbopt-batch-{parent.pid}-"
    try:
        (block,) = _wait_until(lambda: glob.glob(prefix + "*"), 60, "the shared block")
        # every pool worker has the block mapped: they are computing into it
        kids = _wait_until(
            lambda: _at_least(2, {p for p in _children(parent.pid) if _maps(p, block)}),
            60,
            "workers mapping the block",
        )
        helpers = _children(parent.pid)  # the workers and multiprocessing's resource tracker
    finally:
        parent.kill()
        parent.wait()
    assert kids <= helpers
    _wait_until(lambda: not _alive(helpers), 15, f"processes {sorted(helpers)} to end")
    _wait_until(lambda: not os.path.exists(block), 15, f"{block} to be removed")


# ----------------------------------------------------------- events after a collision
def test_events_after_a_collision_are_listed_as_not_applied(capsys):
    import json

    import numpy as np

    from cbopt import cb_system
    from cbopt.initial import random_state
    from cbopt.simulate import simulate

    # the pair 1, 2 collides on its own; agent 3 joins pursuing 1 and cannot change that
    pair = cb_system("1>2,2>1", [0.3, 0.3])
    alone = simulate(pair, random_state(pair.graph, seed=1), np.linspace(0.0, 10.0, 101))
    assert alone.status == "collision"
    hit = alone.collision.time
    before, after = f"{hit / 2:.6g}:join 3>1 alpha=0.2", f"{hit + 1:.6g}:join 4>1 alpha=0.2"
    args = ["simulate", "--graph", "1>2,2>1", "--alpha", "0.3,0.3", "--seed", "1"]
    args += ["--t-final", "10", "--event", after, "--event", before, "--json"]
    assert main(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["status"] == "collision" and out["collision"]["agents"] == [1, 2]
    assert abs(out["collision"]["time"] - hit) < 1e-6
    assert len(out["events"]) == 1 and out["events"][0]["agent"] == 3  # objects (issue 15)
    assert len(out["not_applied"]) == 1 and "agent=4" in out["not_applied"][0]
    assert set(out["final_state"]) == {"1", "2", "3"}
