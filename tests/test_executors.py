"""One executor concept: studies run on any `concurrent.futures.Executor`.

The ``serial``, ``process`` and ``dask`` executors are `concurrent.futures`
executors (the last through ``Client.get_executor()``), and so may be one of the
caller's own; a dead worker is recognised by its exception type; a process
pool is stopped without touching the stdlib pool's private parts.
"""

from __future__ import annotations

import ast
import os
import textwrap
from concurrent.futures import BrokenExecutor, Executor, Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from cbopt.pools import process_pool
from cbopt.study import Param, StudyError, load_study, register_task, run_study
from cbopt.study.executors import InlineExecutor, open_executor

ROOT = Path(__file__).resolve().parents[1] / "cbopt"


def squares(params):
    """A cheap study task (no CasADi): the square of its seed."""
    return {"square": params["seed"] ** 2}


register_task("squares", squares, 1, {"seed": Param("int", 0)}, system=False)


def _spec(tmp_path, n: int = 6):
    path = tmp_path / "sq.toml"
    text = f'name = "sq"\ntask = "squares"\n[sweep.grid]\nseed = "range({n})"\n'
    path.write_text(textwrap.dedent(text))
    return load_study(path)


def _squares(tmp_path) -> dict[int, int]:
    from cbopt.study import collect, plan_study

    records = collect(plan_study(_spec(tmp_path)), tmp_path)["main"]
    return {r.params["seed"]: r.result["square"] for r in records}


def test_the_inline_executor_is_an_executor():
    ex = InlineExecutor()
    assert isinstance(ex, Executor)
    assert ex.submit(divmod, 7, 2).result() == (3, 1)
    failed = ex.submit(divmod, 1, 0)
    assert failed.done() and isinstance(failed.exception(), ZeroDivisionError)

    def interrupted():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # Ctrl-C is the caller's, not the future's
        ex.submit(interrupted)


def test_named_executors_are_concurrent_futures_executors():
    with open_executor("serial") as ex:  # process and dask: tests/test_study_run.py
        assert isinstance(ex.executor, Executor) and (ex.name, ex.workers) == ("serial", 1)
        assert ex.executor.submit(pow, 3, 4).result() == 81
    with pytest.raises(StudyError, match="unknown executor 'threads'"):
        with open_executor("threads"):
            pass


def test_a_study_runs_on_an_executor_of_the_callers_and_leaves_it_running(tmp_path):
    with ThreadPoolExecutor(2) as pool:
        summary = run_study(_spec(tmp_path), results=tmp_path, executor=pool, progress=False)
        assert pool.submit(pow, 2, 5).result() == 32  # still the caller's, still open
    assert (summary.done, summary.executor, summary.workers) == (6, "ThreadPoolExecutor", 2)
    assert _squares(tmp_path) == {s: s * s for s in range(6)}


def test_a_study_runs_on_a_dask_client_executor(tmp_path):
    distributed = pytest.importorskip("distributed")
    with (
        distributed.LocalCluster(
            n_workers=1, processes=False, threads_per_worker=1, dashboard_address=":0"
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        executor = client.get_executor(pure=False)
        assert isinstance(executor, Executor)
        summary = run_study(
            _spec(tmp_path), results=tmp_path, executor=executor, workers=1, progress=False
        )
    assert summary.done == 6 and summary.executor == "ClientExecutor"
    assert _squares(tmp_path) == {s: s * s for s in range(6)}


class _Failing(Executor):
    """An executor whose every future fails with `error`."""

    def __init__(self, error: BaseException) -> None:
        self.error = error

    def submit(self, fn, /, *args, **kwargs) -> Future:
        future: Future = Future()
        future.set_exception(self.error)
        return future


class BrokenProcessPool(RuntimeError):
    """Named like the stdlib's, but no `BrokenExecutor`: the runner matches types, not names."""


def test_a_dead_worker_is_known_by_its_exception_type(tmp_path):
    with pytest.raises(StudyError, match="a worker process died"):
        run_study(_spec(tmp_path), results=tmp_path, executor=_Failing(BrokenExecutor("gone")))
    with pytest.raises(BrokenProcessPool):
        run_study(_spec(tmp_path), results=tmp_path, executor=_Failing(BrokenProcessPool("x")))


def test_terminate_workers_ends_a_busy_pool_at_once():
    import time

    pool = process_pool(1)
    pid = pool.submit(os.getpid).result()
    busy = pool.submit(time.sleep, 600)
    while not busy.running():  # handed to the worker (not pending, so not cancellable)
        time.sleep(0.01)
    pool.terminate_workers()  # returns when the worker is gone, not after 600 s
    assert isinstance(busy.exception(timeout=0), BrokenExecutor)
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)


def test_no_private_attribute_of_a_stdlib_pool_and_no_exception_matched_by_name():
    for path in [ROOT / "pools.py", ROOT / "batch.py", *(ROOT / "study").glob("*.py")]:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr in ("_processes", "_threads"):
                raise AssertionError(f"{path.name}:{node.lineno} reads a pool's {node.attr}")
            if isinstance(node, ast.Constant) and node.value in (
                "BrokenProcessPool",
                "KilledWorker",
            ):
                raise AssertionError(f"{path.name}:{node.lineno} matches an exception by name")
