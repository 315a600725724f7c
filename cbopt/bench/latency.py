"""Latency benchmarks: what a user waits for at the command line.

Each row times one whole ``cbopt`` command in a fresh subprocess (interpreter
start, imports, work, files written to a temporary folder), wall clock, after
one untimed warm-up run of the same command so the compile cache and the file
cache are warm; the row reports the median over the repeats. The target is a
time budget in seconds (``met``: median <= target):

- ``latency_demo``: ``cbopt demo`` (four Fig 2 runs, five figures, the GIF), 5 s;
- ``latency_simulate_animate``: ``cbopt simulate`` of Fig 2b to t = 200 with
  ``--plot`` and ``--animate`` (a 120-frame GIF), 4 s;
- ``latency_stability_report_fig2b``: ``cbopt stability --report`` of Fig 2b, 2 s;
- ``latency_stability_report_9agents``: the same for a 9-agent two-tier graph
  (a 3-cycle, three agents pursuing it, three pursuing those), 4 s;
- ``latency_study_cold``: ``cbopt study run studies/paper.toml`` into a new
  results folder each run (every case and the whole report), 8 s;
- ``latency_study_rerun``: ``cbopt study run studies/paper.toml`` when every
  case is stored and the report is up to date (the untimed warm-up runs it
  cold), 2 s.

Baseline: the two rows that write a GIF also run the same command with cbopt
0.6.0's GIF writer (`cbopt.plotting._gif060`), alternating with cbopt, in the full
run; ``--quick`` runs one repeat and no baseline. The stability rows have no
baseline (``baseline_s`` and ``ratio`` are NaN, null in JSON). Every note states
the commands' median CPU time (user + system, which a busy machine inflates less
than wall time) and the 1-minute load average before and after the row: on a
shared machine wall times are only comparable at equal load.
"""

from __future__ import annotations

import math
import os
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._progress import progress_reporter
from .core import BenchmarkError, BenchResult, log_result

__all__ = [
    "CASES",
    "FIG2B",
    "PAPER_STUDY",
    "TARGETS",
    "TIMEOUT_S",
    "TWO_TIER",
    "TWO_TIER_ALPHA",
    "LatencyCase",
    "bench_latency",
    "run_command",
    "suite",
]

FIG2B = ("--graph", "1>2,2>3,3>1,4>1")
TWO_TIER = "1>2,2>3,3>1,4>1,5>2,6>3,7>4,8>5,9>6"
TWO_TIER_ALPHA = "pi/3,pi/4,5*pi/12,pi/6,pi/5,pi/7,pi/8,pi/9,pi/10"
TIMEOUT_S = 600.0
PAPER_STUDY = str(Path(__file__).resolve().parents[2] / "studies" / "paper.toml")


@dataclass(frozen=True)
class LatencyCase:
    """One command of the latency rows.

    Attributes
    ----------
    name : str
        Row name.
    argv : tuple of str
        ``cbopt`` arguments; ``{out}`` stands for the temporary output folder.
    target_s : float
        Time budget (seconds) of the median.
    n : int
        Agents.
    gif : bool
        The command writes a GIF (so the 0.6.0 writer is its baseline).
    fresh : bool
        Every run gets a new output folder (else all runs share one).
    """

    name: str
    argv: tuple[str, ...]
    target_s: float
    n: int
    gif: bool
    fresh: bool = False


CASES = (
    LatencyCase("latency_demo", ("demo", "--out", "{out}/demo"), 5.0, 4, True),
    LatencyCase(
        "latency_simulate_animate",
        (
            "simulate",
            *FIG2B,
            "--alpha",
            "1=pi/3,2=pi/4,3=5*pi/12,4=30deg",
            "--t-final",
            "200",
            "--seed",
            "0",
            "--plot",
            "{out}/run.png",
            "--animate",
            "{out}/run.gif",
        ),
        4.0,
        4,
        True,
    ),
    LatencyCase(
        "latency_stability_report_fig2b",
        ("stability", *FIG2B, "--alpha", "pi/3,pi/4,5*pi/12,pi/6", "--report", "{out}/fig2b.md"),
        2.0,
        4,
        False,
    ),
    LatencyCase(
        "latency_stability_report_9agents",
        ("stability", "--graph", TWO_TIER, "--alpha", TWO_TIER_ALPHA, "--report", "{out}/r9.md"),
        4.0,
        9,
        False,
    ),
    LatencyCase(
        "latency_study_cold",
        ("study", "run", PAPER_STUDY, "--results", "{out}/results"),
        8.0,
        4,
        False,
        fresh=True,
    ),
    LatencyCase(
        "latency_study_rerun",
        ("study", "run", PAPER_STUDY, "--results", "{out}/results"),
        2.0,
        4,
        False,
    ),
)
TARGETS = {case.name: case.target_s for case in CASES}
"""Time budgets (seconds) of the latency rows."""


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_command(argv: tuple[str, ...], out: Path, *, gif060: bool = False) -> tuple[float, float]:
    """Wall-clock and CPU seconds of ``cbopt argv`` in a subprocess (0.6.0 GIF writer if asked).

    Raises `BenchmarkError` when the command fails.
    """
    args = [a.format(out=out) for a in argv]
    if gif060:
        code = "import sys; from cbopt.plotting._gif060 import main; sys.exit(main(sys.argv[1:]))"
        cmd = [sys.executable, "-c", code, *args]
    else:
        cmd = [sys.executable, "-m", "cbopt.cli", *args]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    t0, cpu0 = time.perf_counter(), _children_cpu()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=TIMEOUT_S)
    seconds, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
    if proc.returncode != 0:
        tail = " ".join(proc.stderr.strip().splitlines()[-2:])
        raise BenchmarkError(f"cbopt {' '.join(args)} exited {proc.returncode}: {tail}")
    return seconds, cpu


def bench_latency(case: LatencyCase, repeats: int, baseline: bool, progress: bool) -> BenchResult:
    """Time `case` (`repeats` runs after a warm-up; with `baseline`, alternating with 0.6.0)."""
    sides = [False, True] if baseline and case.gif else [False]
    runs = 1 + repeats * len(sides)
    report = progress_reporter(f"  {case.name}", "run", lines=False) if progress else None
    times: dict[bool, list[float]] = {side: [] for side in sides}
    cpu: dict[bool, list[float]] = {side: [] for side in sides}
    load = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory(prefix="cbopt-latency-") as tmp:

        def folder(k: int) -> Path:
            return Path(tmp) / f"run{k}" if case.fresh else Path(tmp)

        run_command(case.argv, folder(0))  # warm-up, untimed
        for k in range(runs - 1):
            if report:
                report(k + 1, runs)
            side = sides[k % len(sides)]  # A B A B ...
            wall, used = run_command(case.argv, folder(k + 1), gif060=side)
            times[side].append(wall)
            cpu[side].append(used)
        if report:
            report(runs, runs)
    load.append(os.getloadavg()[0])
    cb = np.asarray(times[False])
    base = np.asarray(times.get(True, [math.nan]))
    cb_s, base_s = float(np.median(cb)), float(np.median(base))
    note = (
        f"whole command in a subprocess, median of {cb.size} after a warm-up run; "
        f"CPU {np.median(cpu[False]):.3g} s"
        + (f" (baseline {np.median(cpu[True]):.3g} s)" if True in cpu else "")
        + f"; load average {load[0]:.2f} before, {load[1]:.2f} after"
    )
    return BenchResult(
        name=case.name,
        baseline="same command, cbopt 0.6.0 GIF writer" if len(sides) == 2 else "none",
        n=case.n,
        cbopt_s=cb_s,
        baseline_s=base_s,
        ratio=base_s / cb_s,
        target=case.target_s,
        met=bool(cb_s <= case.target_s),
        spread={
            "cbopt": [float(cb.min()), float(cb.max())],
            "baseline": [float(np.min(base)), float(np.max(base))],
        },
        repeats=int(cb.size),
        note=note,
        budget_s=case.target_s,
    )


def suite(quick: bool, targets: Mapping[str, float], progress: bool) -> list[BenchResult]:
    """The latency rows of `cbopt.bench.run_benchmarks` (see the module doc).

    Quick: one timed run of each command, no baseline. Full: three, and three
    of the 0.6.0 GIF writer for the commands that write a GIF.
    """
    rows = []
    for case in CASES:
        budget = targets.get(case.name, case.target_s)
        case = LatencyCase(case.name, case.argv, budget, case.n, case.gif, case.fresh)
        rows.append(bench_latency(case, 1 if quick else 3, not quick, progress))
        log_result(progress, rows[-1])
    return rows
