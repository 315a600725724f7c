"""Engine benchmarks: study throughput, and heyoka beside CVODES.

``study_throughput``: a Monte-Carlo study of generic random starts of Fig 2b
(``t = 50``, 501 samples, classified, stored in the SQLite store) through
`cbopt.study.run_study` (one worker process; chunks simulated as one heyoka
batch when heyoka is installed, each chunk stored in one transaction) against
the per-case path of cbopt 0.6.0: ``simulate`` (CVODES) + ``classify`` + one
committed store row per case, in one process. The per-case path runs on a
subset (it is slow) and its time is scaled to the study's case count.

``simulate_fig2b_engines`` and ``batch_engines``: the same runs through both
engines (heyoka over CVODES), skipped when heyoka is not installed.
"""

from __future__ import annotations

import datetime
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..batch import simulate_batch
from ..engines import heyoka_available
from ..initial import random_state
from ..simulate import simulate
from ..system import cb_system
from .core import BenchmarkError, BenchResult, log_result, summarise, time_alternating
from .simulation import FIG2B_ALPHA, FIG2B_GRAPH

__all__ = [
    "TARGETS",
    "bench_batch_engines",
    "bench_simulate_engines",
    "bench_study_throughput",
    "per_case_path",
    "suite",
]

TARGETS = {"study_throughput": 10.0}
"""Ratios from the performance issue."""


def _case_params(seed: int) -> dict:
    from ..study.registry import get_task

    task = get_task("simulate")
    params = {k: p.default for k, p in task.all_params().items() if k in dict(task.params)}
    graph = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    params |= {"graph": FIG2B_GRAPH, "t_final": 50.0, "samples": 501, "seed": seed}
    for lab, a, m in zip(graph.graph.labels, graph.alpha, graph.mu, strict=True):
        params[f"alpha.{lab}"], params[f"mu.{lab}"] = a, m
    return params


def per_case_path(cases: int) -> tuple[float, dict]:
    """Seconds of `cases` study cases run and stored one at a time; outcome counts."""
    from ..study.records import dumps
    from ..study.store import CaseResult, Store
    from ..study.tasks import simulate_task

    counts: dict = {}
    with (
        tempfile.TemporaryDirectory(prefix="cbopt-bench-") as tmp,
        Store(Path(tmp) / "store.sqlite") as store,
    ):
        start = time.perf_counter()
        for seed in range(cases):
            params = _case_params(seed)
            t0 = time.perf_counter()
            out = simulate_task(params)
            now = datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")
            r = CaseResult(
                f"case{seed}", "done", dumps(out), None, None, time.perf_counter() - t0, "", now
            )
            store.record(r, "simulate", dumps(params))
            counts[out["outcome"]] = counts.get(out["outcome"], 0) + 1
        return time.perf_counter() - start, counts


def bench_study_throughput(
    cases: int, baseline_cases: int, target: float | None = None, progress: bool = False
) -> BenchResult:
    """`run_study` of `cases` random Fig 2b starts against the per-case path (see module)."""
    from ..study.bench import bench_throughput

    engine = "heyoka" if heyoka_available() else "cvodes"
    rate = bench_throughput(cases, 1, engine=engine)
    base_s, counts = per_case_path(baseline_cases)
    cb_s, base_total = cases / rate, base_s * cases / baseline_cases
    note = (
        f"{rate:.4g} cases/s per worker (engine {engine}, 1 worker process, pool start-up "
        f"included) vs {baseline_cases / base_s:.4g} cases/s per case (CVODES, measured on "
        f"{baseline_cases} cases, scaled); outcomes of the per-case subset: {counts}"
    )
    row = summarise(
        "study_throughput",
        "per-case simulate+classify+store (0.6.0)",
        4,
        [cb_s],
        [base_total],
        target,
        note,
    )
    log_result(progress, row)
    return row


def bench_simulate_engines(cases: int, repeats: int, progress: bool = False) -> BenchResult:
    """`simulate` of `cases` random Fig 2b starts (seeds from 10) to t = 50: heyoka vs CVODES.

    Seeds 14, 16 and 18 collide, so even the quick run times collisions too.
    """
    system = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    x0 = [random_state(system.graph, seed=s) for s in range(10, 10 + cases)]
    t = np.linspace(0.0, 50.0, 501)

    def run(engine):
        return [simulate(system, x, t, engine=engine) for x in x0]

    hy, cv = run("heyoka"), run("cvodes")
    if [a.status for a in hy] != [b.status for b in cv]:
        raise BenchmarkError("simulate_fig2b_engines: the engines disagree on an outcome")
    dt = max(abs(a.t_final - b.t_final) for a, b in zip(hy, cv, strict=True))
    t_hy, t_cv = time_alternating([lambda: run("heyoka"), lambda: run("cvodes")], repeats)
    collided = sum(a.status == "collision" for a in hy)
    note = (
        f"{cases} random starts, {collided} collide (same outcome and arc on both engines, end "
        f"times within {dt:.1e}); heyoka tol {hy[0].stats['tol']:g}"
    )
    row = summarise(
        "simulate_fig2b_engines",
        "cbopt simulate, CVODES engine",
        4,
        t_hy,
        t_cv,
        None,
        note,
        per=cases,
    )
    log_result(progress, row)
    return row


def bench_batch_engines(cases: int, repeats: int, progress: bool = False) -> BenchResult:
    """`simulate_batch` of `cases` random Fig 2b starts to t = 50: heyoka against CVODES."""
    system = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    x0 = np.stack([random_state(system.graph, seed=s) for s in range(cases)])
    t = np.linspace(0.0, 50.0, 501)

    def run(engine):
        return simulate_batch(system, x0, t, engine=engine)

    hy, cv = run("heyoka"), run("cvodes")
    same = sum(a == b for a, b in zip(hy.status, cv.status, strict=True))
    t_hy, t_cv = time_alternating([lambda: run("heyoka"), lambda: run("cvodes")], repeats)
    note = (
        f"{cases / np.median(t_hy):.4g} vs {cases / np.median(t_cv):.4g} sims/s; "
        f"{same}/{cases} cases end the same way"
    )
    row = summarise(
        "batch_engines", "cbopt simulate_batch, CVODES engine", 4, t_hy, t_cv, None, note
    )
    log_result(progress, row)
    return row


def suite(quick: bool, targets: Mapping[str, float], progress: bool) -> list[BenchResult]:
    """The engine rows (heyoka rows only when heyoka is installed)."""
    goal = {**TARGETS, **targets}
    rows = [
        bench_study_throughput(
            1_000 if quick else 10_000,
            50 if quick else 200,
            target=goal.get("study_throughput"),
            progress=progress,
        )
    ]
    if heyoka_available():
        rows.append(bench_simulate_engines(10 if quick else 50, 3, progress))
        rows.append(bench_batch_engines(40 if quick else 200, 3, progress))
    return rows
