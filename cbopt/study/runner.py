"""Run a study: plan, skip what is stored, run the rest in chunks, record each case.

The parent process is the only writer of the store: workers send back chunks
of finished cases and each case is committed in its own transaction. Ctrl-C
(KeyboardInterrupt) cancels what is pending, keeps everything finished and
returns a summary marked ``interrupted``; a rerun continues where it stopped.
"""

from __future__ import annotations

import math
import sys
import time
import uuid
from dataclasses import asdict, dataclass
from pathlib import Path

from . import manifest
from .errors import StudyError
from .executors import make_executor
from .plan import Case, Plan, plan_study
from .records import dumps
from .spec import StudySpec
from .store import Store

DEFAULT_RESULTS = "results"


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
        Cases already stored that this run did not repeat.
    elapsed : float
        Wall time of the run (seconds).
    interrupted : bool
        Stopped by Ctrl-C.
    executor : str
    workers : int
    chunk_size : int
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

    @property
    def rate(self) -> float:
        """Cases per second of this run."""
        return self.ran / self.elapsed if self.elapsed > 0 else 0.0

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
    executor: str = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    retry_failed: bool = False,
    chunk_size: int | None = None,
    progress: bool = True,
) -> RunSummary:
    """Run every case of `spec` that is not stored yet.

    Parameters
    ----------
    spec : StudySpec
        From `load_study`.
    results : path-like
        Results root; the store is ``<results>/<name>/store.sqlite``.
    executor : {"serial", "process", "dask"}
        Where cases run (see `cbopt.study.executors`).
    workers : int, optional
        Worker processes (default: all cores).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``).
    retry_failed : bool
        Also rerun cases stored as failed.
    chunk_size : int, optional
        Cases per worker task (default: the study's ``chunk_size`` or automatic).
    progress : bool
        Show a tqdm progress bar (rate, ETA) on stderr.

    Returns
    -------
    RunSummary

    Examples
    --------
    >>> spec = load_study("studies/basin.toml", tiny=True)  # doctest: +SKIP
    >>> run_study(spec, results=tmp, executor="serial").pending  # doctest: +SKIP
    0
    """
    from tqdm import tqdm

    start = time.perf_counter()
    plan = plan_study(spec)
    unique = plan.unique()
    folder = study_folder(spec, results)
    with Store(folder / "store.sqlite") as store:
        stored = store.statuses()
        todo = [
            c
            for cid, c in unique.items()
            if cid not in stored or (retry_failed and stored[cid] == "failed")
        ]
        ex = make_executor(executor, workers, scheduler)
        size = 1 if ex.name == "serial" else chunk_size or spec.chunk_size
        run = {
            "run": uuid.uuid4().hex[:12],
            "started": manifest.now(),
            "executor": ex.name,
            "scheduler": scheduler,
            "retry_failed": retry_failed,
            "to_run": len(todo),
            "status": "running",
        }
        manifest.write(folder / "manifest.json", plan, run)
        ran = ran_failed = 0
        interrupted = False
        bar = tqdm(
            total=len(todo),
            desc=spec.folder,
            unit="case",
            disable=not progress or not todo,
            file=sys.stderr,
            smoothing=0.05,
        )
        try:
            with ex:
                size = size or auto_chunk(len(todo), ex.workers)
                try:
                    for chunk in ex.run(_jobs(plan, todo, size)):
                        for r in chunk:
                            case = unique[r.id]
                            store.record(r, case.task, dumps(case.params))
                            ran += 1
                            ran_failed += r.status == "failed"
                        bar.update(len(chunk))
                        if ran_failed:
                            bar.set_postfix(failed=ran_failed, refresh=False)
                except KeyboardInterrupt:
                    interrupted = True
                    ex.stop()
                except Exception as exc:
                    if type(exc).__name__ == "BrokenProcessPool":
                        raise StudyError(
                            f"{spec.source}: a worker process died ({exc}); {ran} cases of this "
                            "run are saved: rerun to continue, or use --executor serial to find "
                            "the case that crashes"
                        ) from None
                    raise
        finally:
            bar.close()
            stored = store.statuses()
            done = sum(stored.get(cid) == "done" for cid in unique)
            failed = sum(stored.get(cid) == "failed" for cid in unique)
            elapsed = time.perf_counter() - start
            run.update(
                {
                    "finished": manifest.now(),
                    "ran": ran,
                    "ran_failed": ran_failed,
                    "workers": ex.workers,
                    "chunk_size": size,
                    "elapsed_s": elapsed,
                    "status": "interrupted" if interrupted else "finished",
                }
            )
            manifest.write(folder / "manifest.json", plan, run)
    return RunSummary(
        study=spec.name,
        folder=str(folder),
        planned=len(unique),
        done=done,
        failed=failed,
        pending=len(unique) - done - failed,
        ran=ran,
        ran_failed=ran_failed,
        skipped=len(unique) - len(todo),
        elapsed=elapsed,
        interrupted=interrupted,
        executor=ex.name,
        workers=ex.workers,
        chunk_size=size or 0,
    )
