"""Memory benchmarks: peak resident memory of whole runs, against budgets.

Each row runs one request in a fresh subprocess and reads that process's peak
resident set size from the operating system when it ends (through a small
process in between, `WRAPPER`, so nothing else counts); ``target`` is the
budget in MB (10^6 bytes), ``met`` that the peak stays within it, ``cbopt_s``
the wall time of the run:

- ``memory_long_run``: ``cbopt simulate`` of Fig 2b to t = 1e6 with the default
  output (the run is screened for collisions on a much finer grid than it keeps),
  500 MB;
- ``memory_large_classified``: a perturbed circling polygon of 100,000 agents
  simulated to t = 10 with 1001 samples, then classified (`cbopt.classify`), 4000 MB.

``--quick`` runs them at t = 1e5 and 10,000 agents, against the same budgets.
There is no baseline (``baseline_s`` and ``ratio`` are NaN, null in JSON).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from collections.abc import Mapping
from dataclasses import dataclass

from .core import BenchmarkError, BenchResult, log_result
from .latency import FIG2B

__all__ = [
    "LARGE_RUN",
    "TIMEOUT_S",
    "WRAPPER",
    "MemoryCase",
    "bench_memory",
    "cases",
    "peak_of",
    "suite",
]

TIMEOUT_S = 3600.0
LARGE_RUN = """
import sys
import numpy as np
from cbopt import cb_system, classify, simulate
from cbopt.bench.simulation import circling_state
from cbopt.graph import cycle
n = int(sys.argv[1])
system = cb_system(cycle(n), np.pi / n)
traj = simulate(system, circling_state(system, 0.05, 0), np.linspace(0.0, 10.0, 1001))
print(traj.status, traj.time.size, classify(traj).kind)
"""


@dataclass(frozen=True)
class MemoryCase:
    """One request of the memory rows: ``argv`` after the interpreter, budget in MB."""

    name: str
    argv: tuple[str, ...]
    budget_mb: float
    n: int
    what: str


def cases(quick: bool) -> tuple[MemoryCase, ...]:
    """The memory rows' requests (smaller with `quick`, same budgets)."""
    t_final, agents = ("1e5", 10_000) if quick else ("1e6", 100_000)
    alpha = ("--alpha", "pi/3,pi/4,5*pi/12,pi/6")
    long_run = ("-m", "cbopt.cli", "simulate", *FIG2B, *alpha, "--t-final", t_final)
    return (
        MemoryCase(
            "memory_long_run", long_run, 500.0, 4, f"Fig 2b to t = {t_final}, default output"
        ),
        MemoryCase(
            "memory_large_classified",
            ("-c", LARGE_RUN, str(agents)),
            4000.0,
            agents,
            f"{agents} agents to t = 10, 1001 samples, classified",
        ),
    )


WRAPPER = (
    "import resource, subprocess, sys; "
    "code = subprocess.call(sys.argv[1:], stdout=subprocess.DEVNULL); "
    "print(code, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
)
"""Runs the request as its only child and prints its exit code and peak RSS (KiB).

A small process in between: a child forked from the bench itself would count
the bench's own size towards its peak."""


def peak_of(argv: tuple[str, ...]) -> tuple[float, float]:
    """(wall seconds, peak resident MB) of ``python argv`` in a subprocess.

    Raises `BenchmarkError` when it fails or outlives `TIMEOUT_S`.
    """
    env = {**os.environ, "MPLBACKEND": "Agg"}
    cmd = [sys.executable, "-S", "-c", WRAPPER, sys.executable, *argv]
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise BenchmarkError(f"no result within {TIMEOUT_S:g} s") from None
    seconds = time.perf_counter() - t0
    code, kib = [*proc.stdout.split(), "1", "0"][:2]
    if proc.returncode != 0 or code != "0":
        tail = " ".join(proc.stderr.strip().splitlines()[-2:])
        raise BenchmarkError(f"{' '.join(argv[:3])} ... failed: {tail}")
    return seconds, int(kib) * 1024 / 1e6  # Linux reports KiB


def bench_memory(case: MemoryCase) -> BenchResult:
    """Peak memory of `case` against its budget."""
    seconds, peak = peak_of(case.argv)
    return BenchResult(
        name=case.name,
        baseline="none",
        n=case.n,
        cbopt_s=seconds,
        baseline_s=math.nan,
        ratio=math.nan,
        target=case.budget_mb,
        met=bool(peak <= case.budget_mb),
        repeats=1,
        note=f"{case.what}: peak resident memory {peak:.0f} MB of the process "
        f"(budget {case.budget_mb:g} MB), {seconds:.3g} s",
        peak_mb=peak,
    )


def suite(quick: bool, targets: Mapping[str, float], progress: bool) -> list[BenchResult]:
    """The memory rows of `cbopt.bench.run_benchmarks` (see the module doc)."""
    rows = []
    for case in cases(quick):
        budget = targets.get(case.name, case.budget_mb)
        rows.append(bench_memory(MemoryCase(case.name, case.argv, budget, case.n, case.what)))
        log_result(progress, rows[-1])
    return rows
