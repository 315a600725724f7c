"""Throughput of the study runner: cases per second of a four-agent simulation study.

`bench_throughput` times a whole `run_study` (planning, pool start-up, every
case, every SQLite commit) of ``n_cases`` Fig 2b simulations (graph
``1>2,2>3,3>1,4>1``, ``t_final = 50``, 501 samples, classified) from seeds
``0..n-1`` into a fresh temporary store. Comparing 1 and 2 workers shows how
close to linear the chunked process executor scales.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

__all__ = [
    "BENCH_STUDY",
    "bench_throughput",
]

BENCH_STUDY = """
name = "bench"
task = "simulate"
metrics = ["outcome"]

[fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = ["pi/3", "pi/4", "5*pi/12", "pi/6"]
t_final = {t_final}
samples = {samples}

[sweep.grid]
seed = "range(0, {n})"
"""


def bench_throughput(
    n_cases: int,
    workers: int,
    executor: str = "process",
    t_final: float = 50.0,
    samples: int = 501,
    progress: bool = False,
    engine: str = "auto",
) -> float:
    """Run an `n_cases` four-agent simulation study; return cases per second.

    Parameters
    ----------
    n_cases : int
        Cases (seeds ``0..n_cases-1``).
    workers : int
        Worker processes.
    executor : {"process", "dask", "serial"}
    t_final : float
        Simulated time per case.
    samples : int
        Output samples per case.
    progress : bool
        Show the progress bar.
    engine : {"auto", "cvodes", "heyoka"}
        Simulation engine (`cbopt.engines`).

    Examples
    --------
    >>> rate_1 = bench_throughput(10_000, 1)  # doctest: +SKIP
    >>> rate_2 = bench_throughput(10_000, 2)  # doctest: +SKIP
    >>> print(f"speed-up {rate_2 / rate_1:.2f} (ideal 2)")  # doctest: +SKIP
    """
    from .runner import run_study
    from .spec import load_study

    with tempfile.TemporaryDirectory(prefix="cbopt-bench-") as tmp:
        path = Path(tmp) / "bench.toml"
        path.write_text(BENCH_STUDY.format(n=int(n_cases), t_final=t_final, samples=samples))
        spec = load_study(path)
        start = time.perf_counter()
        summary = run_study(
            spec,
            results=Path(tmp) / "results",
            executor=executor,
            workers=workers,
            progress=progress,
            engine=engine,
        )
        elapsed = time.perf_counter() - start
    if summary.ran != n_cases:
        raise RuntimeError(f"benchmark ran {summary.ran} of {n_cases} cases")
    return n_cases / elapsed
