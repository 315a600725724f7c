"""Run a study: plan, skip what is stored, run the rest in chunks, record each case.

The parent process is the only writer of the store: workers send back chunks
of finished cases and each chunk is committed in one transaction (a task with
a batch function, such as ``simulate``, runs a chunk as one batch). Each
chunk is claimed in the store just before it is submitted, and only a couple
of chunks per worker are in flight, so several runs of one study at once
(`cbopt.study.claims`) split the cases and none is computed twice; a run with
nothing left to claim waits for the cases other runs hold, and takes over
those of a run that died. Chunks run on any `concurrent.futures.Executor`
(`cbopt.study.executors`). Ctrl-C (KeyboardInterrupt) cancels what is pending,
keeps everything finished and returns a summary marked ``interrupted``; a
rerun continues where it stopped.
"""

from __future__ import annotations

import math
import sys
import time
import uuid
from collections import deque
from collections.abc import Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, Future, wait
from dataclasses import asdict, dataclass, field
from pathlib import Path
from types import MappingProxyType

from ..engines import resolve
from . import manifest
from .claims import Heartbeat
from .errors import StudyError
from .executors import Workers, open_executor
from .plan import Case, Plan, plan_study
from .records import dumps
from .spec import StudySpec
from .store import Store
from .worker import run_chunk

__all__ = [
    "DEFAULT_RESULTS",
    "WAIT_POLL",
    "RunSummary",
    "auto_chunk",
    "cases_to_run",
    "run_study",
    "store_path",
    "study_folder",
]

DEFAULT_RESULTS = "results"
WAIT_POLL = 0.5
"""Seconds between looks at the cases other runs hold, when this run has nothing to do."""


def study_folder(spec: StudySpec, results: str | Path = DEFAULT_RESULTS) -> Path:
    """``<results>/<name>`` (``<name>-tiny`` in tiny mode)."""
    return Path(results) / spec.folder


def store_path(spec: StudySpec, results: str | Path = DEFAULT_RESULTS) -> Path:
    """The study's SQLite store."""
    return study_folder(spec, results) / "store.sqlite"


@dataclass(frozen=True)
class RunSummary:
    """What a run did.

    Attributes
    ----------
    study, folder : str
        Study name and results folder.
    planned, done, failed, pending : int
        Unique cases of the plan and their state after the run.
    ran, ran_failed : int
        Cases finished by this run, and how many of them failed.
    skipped : int
        Cases already stored when this run started (not repeated).
    elapsed : float
        Wall time of the run (seconds).
    interrupted : bool
        Stopped by Ctrl-C.
    executor : str
    workers : int
    chunk_size : int
    others : int
        Cases another run of the same study finished while this one ran.
    """

    study: str
    folder: str
    planned: int
    done: int
    failed: int
    pending: int
    ran: int
    ran_failed: int
    skipped: int
    elapsed: float
    interrupted: bool
    executor: str
    workers: int
    chunk_size: int
    others: int = 0

    @property
    def rate(self) -> float:
        """Cases per second of this run."""
        return self.ran / self.elapsed if self.elapsed > 0 else 0.0

    @property
    def success(self) -> bool:
        """Whether every planned case is done: none failed, none pending, not interrupted."""
        return not self.interrupted and self.failed == 0 and self.pending == 0

    @property
    def message(self) -> str:
        """One line: what is done, failed and pending (and whether the run was stopped)."""
        text = f"{self.done}/{self.planned} done, {self.failed} failed, {self.pending} pending"
        return text + (" (interrupted)" if self.interrupted else "")

    @property
    def stats(self) -> Mapping[str, object]:
        """The summary's fields and ``rate`` (read-only)."""
        return MappingProxyType(self.as_dict())

    def as_dict(self) -> dict:
        """JSON-ready form (with ``rate``)."""
        return asdict(self) | {"rate": self.rate}


def auto_chunk(n: int, workers: int) -> int:
    """Cases per chunk: 1..64, about 8 chunks per worker."""
    return max(1, min(64, math.ceil(n / (8 * max(1, workers)))))


def _jobs(plan: Plan, cases: list[Case], size: int):
    by_part: dict[str, list[Case]] = {}
    for c in cases:
        by_part.setdefault(c.part, []).append(c)
    jobs = []
    for part, group in by_part.items():
        task = plan.spec.part(part).task
        for start in range(0, len(group), size):
            jobs.append((task, [(c.id, c.params) for c in group[start : start + size]]))
    return jobs


def run_study(
    spec: StudySpec,
    *,
    results: str | Path = DEFAULT_RESULTS,
    executor: str | Executor = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    chunk_size: int | None = None,
    progress: bool = True,
    engine: str = "auto",
) -> RunSummary:
    """Run every case of `spec` that is not stored yet.

    Parameters
    ----------
    spec : StudySpec
        From `load_study`.
    results : path-like
        Results root; the store is ``<results>/<name>/store.sqlite``.
    executor : {"serial", "process", "dask"} or concurrent.futures.Executor
        Where cases run (see `cbopt.study.executors`): a name, or an executor
        of your own (e.g. a Dask ``Client.get_executor()``), left running.
    workers : int, optional
        Worker processes (default: all cores); with an executor of your own,
        the chunks it runs at once.
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    retry_failed : bool
        Also rerun cases stored as failed.
    chunk_size : int, optional
        Cases per worker task (default: the study's ``chunk_size`` or automatic).
    progress : bool
        Show a tqdm progress bar (rate, ETA) on stderr.
    engine : {"auto", "cvodes", "heyoka"}
        Simulation engine of tasks that run a chunk at once (`cbopt.engines`;
        ``simulate``: one batched simulation per graph); not part of a case's id.

    Returns
    -------
    RunSummary

    Examples
    --------
    >>> spec = load_study("studies/basin.toml", tiny=True)  # doctest: +SKIP
    >>> run_study(spec, results=tmp, executor="serial").pending  # doctest: +SKIP
    0
    """
    start = time.perf_counter()
    resolve(engine, 1)  # an unknown engine, or heyoka asked for and missing: refused up front
    plan = plan_study(spec)
    unique = plan.unique()
    folder = study_folder(spec, results)
    with Store(folder / "store.sqlite") as store:
        wanted = _wanted(unique, store.snapshot, retry_failed)
        tally = _Tally()
        with open_executor(executor, workers, scheduler) as ex:
            size = 1 if ex.name == "serial" else chunk_size or spec.chunk_size
            size = size or auto_chunk(len(wanted), ex.workers)
            run = {
                "run": uuid.uuid4().hex[:12],
                "started": manifest.now(),
                "executor": ex.name,
                "scheduler": scheduler,
                "retry_failed": retry_failed,
                "to_run": len(wanted),
                "status": "running",
            }
            with store.exclusive():  # runs of one study at once take turns
                manifest.write(folder / "manifest.json", plan, run)
            bar = _progress_bar(spec, len(wanted), progress)
            try:
                with Heartbeat(store.path, store.owner):
                    work = _Work(plan, unique, wanted, size, engine)
                    _run_all(spec, work, ex, store, bar, tally)
            finally:
                bar.close()
                elapsed = time.perf_counter() - start
                run.update(_outcome(tally, ex, size, elapsed))
                with store.exclusive():
                    manifest.write(folder / "manifest.json", plan, run)
        stored = store.statuses()
    done = sum(stored.get(cid) == "done" for cid in unique)
    failed = sum(stored.get(cid) == "failed" for cid in unique)
    return RunSummary(
        study=spec.name,
        folder=str(folder),
        planned=len(unique),
        done=done,
        failed=failed,
        pending=len(unique) - done - failed,
        ran=tally.ran,
        ran_failed=tally.ran_failed,
        skipped=len(unique) - len(wanted),
        elapsed=elapsed,
        interrupted=tally.interrupted,
        executor=ex.name,
        workers=ex.workers,
        chunk_size=size,
        others=tally.others,
    )


def _outcome(tally: _Tally, ex: Workers, size: int, elapsed: float) -> dict:
    """What the manifest records of a run when it ends."""
    return {
        "finished": manifest.now(),
        "ran": tally.ran,
        "ran_failed": tally.ran_failed,
        "by_other_runs": tally.others,
        "workers": ex.workers,
        "chunk_size": size,
        "elapsed_s": elapsed,
        "status": "interrupted" if tally.interrupted else "finished",
    }


class _NoBar:
    """The progress bar of a run without one (a disabled tqdm bar still starts tqdm's
    monitor thread, which would keep the report from forking: `cbopt._side`)."""

    def update(self, n: int = 1) -> None:
        pass

    def set_postfix(self, *args, **kwargs) -> None:
        pass

    def close(self) -> None:
        pass


def _progress_bar(spec: StudySpec, cases: int, progress: bool):
    """A tqdm bar on stderr over `cases` (rate, ETA); none without cases or progress."""
    if not progress or not cases:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=cases, desc=spec.folder, unit="case", file=sys.stderr, smoothing=0.05)


def cases_to_run(spec: StudySpec, results: str | Path = DEFAULT_RESULTS, retry_failed=False) -> int:
    """How many of `spec`'s cases a `run_study` would run now.

    Reads the store only (a missing store means every case).
    """
    with Store(store_path(spec, results), readonly=True) as store:
        return len(_wanted(plan_study(spec).unique(), store.stored(), retry_failed))


def _wanted(
    unique: dict[str, Case], stored: dict[str, tuple[str, int]], retry_failed: bool
) -> dict[str, int | None]:
    """Case id -> None (not stored) or attempts of the stored failure to retry."""
    out: dict[str, int | None] = {}
    for cid in unique:
        row = stored.get(cid)
        if row is None:
            out[cid] = None
        elif retry_failed and row[0] == "failed":
            out[cid] = row[1]
    return out


@dataclass
class _Tally:
    """What this run did so far (mutable: the runner's own counters)."""

    ran: int = 0
    ran_failed: int = 0
    others: int = 0
    interrupted: bool = False


@dataclass(frozen=True)
class _Work:
    """The cases a run wants done and how they are chunked."""

    plan: Plan
    unique: dict[str, Case]
    wanted: dict[str, int | None]
    size: int
    engine: str = "auto"

    def jobs(self, ids) -> list:
        """Chunks (task, [(id, params)]) of the cases `ids`, part by part."""
        return _jobs(self.plan, [self.unique[cid] for cid in ids], self.size)


@dataclass
class _InFlight:
    """The chunks submitted and not recorded yet (mutable: the runner's own)."""

    futures: set[Future] = field(default_factory=set)

    def finished(self, timeout: float | None = None) -> list[Future]:
        """The futures done within `timeout` (at least one if any), failed ones last."""
        if not self.futures:
            return []
        done, self.futures = wait(self.futures, timeout, FIRST_COMPLETED)
        return sorted(done, key=lambda f: f.exception() is not None)


def _run_all(spec: StudySpec, work: _Work, ex: Workers, store: Store, bar, tally: _Tally) -> None:
    """`_drive`, with Ctrl-C kept as an interruption and a dead worker explained."""
    flight = _InFlight()
    try:
        _drive(work, ex, store, bar, tally, flight)
    except KeyboardInterrupt:
        tally.interrupted = True
        for future in flight.futures:
            future.cancel()
        for future in flight.futures:  # chunks that finished are kept
            if future.done() and not future.cancelled() and future.exception() is None:
                _record(future.result(), work.unique, store, bar, tally)
        ex.stop()
    except ex.lost as exc:
        raise StudyError(
            f"{spec.source}: a worker process died ({exc}); {tally.ran} cases of this run "
            "are saved: rerun to continue, or use --executor serial to find the case that "
            "crashes"
        ) from None


def _drive(work: _Work, ex: Workers, store: Store, bar, tally: _Tally, flight: _InFlight) -> None:
    """Claim, submit and record chunks until no wanted case is left to this run.

    At most two chunks per worker are claimed ahead. Cases another live run
    holds are looked at again once this run is idle: finished ones are counted
    as the other run's, those of a run that died are claimed and run here.
    """
    queue = deque(work.jobs(work.wanted))
    held: list[str] = []
    window = 2 * max(1, ex.workers)
    while True:
        while queue and len(flight.futures) < window:
            task, cases = queue.popleft()
            claimed, waiting = store.claim({cid: work.wanted[cid] for cid, _ in cases})
            held += waiting
            _by_others(len(cases) - len(claimed) - len(waiting), bar, tally)
            mine = set(claimed)
            if mine:
                chunk = [(cid, p) for cid, p in cases if cid in mine]
                flight.futures.add(ex.executor.submit(run_chunk, task, chunk, work.engine))
        if flight.futures:
            for future in flight.finished():
                _record(future.result(), work.unique, store, bar, tally)
            continue
        if not held:
            return
        claimed, waiting = store.claim({cid: work.wanted[cid] for cid in held})
        _by_others(len(held) - len(claimed) - len(waiting), bar, tally)
        held = waiting
        queue.extend(work.jobs(claimed))
        if held and not claimed:
            bar.set_postfix(waiting_for_other_runs=len(held), refresh=False)
            time.sleep(WAIT_POLL)


def _by_others(n: int, bar, tally: _Tally) -> None:
    if n:
        tally.others += n
        bar.update(n)


def _record(chunk, unique: dict[str, Case], store: Store, bar, tally: _Tally) -> None:
    store.record_many((r, unique[r.id].task, dumps(unique[r.id].params)) for r in chunk)
    tally.ran += len(chunk)
    tally.ran_failed += sum(r.status == "failed" for r in chunk)
    bar.update(len(chunk))
    if tally.ran_failed:
        bar.set_postfix(failed=tally.ran_failed, refresh=False)
