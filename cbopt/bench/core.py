"""Benchmark machinery shared by every cbopt benchmark.

`BenchResult` is the row every benchmark returns (its `as_dict` keys include the
public JSON contract ``name, baseline, n, cbopt_s, baseline_s, ratio, target,
met``); `time_alternating` runs cbopt and its baseline in ABBA order;
`summarise` turns the timings into a row; `format_table` prints the rows.
"""

from __future__ import annotations

import contextlib
import gc
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field

import numpy as np

__all__ = [
    "BenchResult",
    "BenchmarkError",
    "fmt_s",
    "format_notes",
    "format_table",
    "log",
    "log_result",
    "single_threaded",
    "summarise",
    "time_alternating",
]


class BenchmarkError(RuntimeError):
    """cbopt and the baseline disagree, or the benchmark case is invalid."""


@dataclass(frozen=True)
class BenchResult:
    """Timing of one benchmark: cbopt against a named baseline.

    Attributes
    ----------
    name : str
        Benchmark name (``"model_build_rhs"``, ``"simulate_1000"``, ...).
    baseline : str
        What cbopt is compared against.
    n : int
        Number of agents.
    cbopt_s, baseline_s : float
        Median wall-clock seconds of cbopt and of the baseline.
    ratio : float
        ``baseline_s / cbopt_s``; > 1 means cbopt is faster.
    target : float or None
        Minimum ratio cbopt should reach, if one has been set.
    met : bool or None
        ``ratio >= target`` and, with a time budget, ``cbopt_s <= budget_s``
        (None when neither is set).
    spread : dict
        ``{"cbopt": [min, max], "baseline": [min, max]}`` seconds over the repeats.
    repeats : int
        Timed repeats of each side.
    note : str
        Agreement achieved and other measurements (rates, cold times, ...).
    budget_s : float or None
        Absolute time cbopt must stay within (seconds), for targets stated as a
        time rather than a ratio (e.g. placement of 10,000 agents in < 0.2 s).
    matched_ratio : float or None
        Simulations only: the ratio at matched accuracy, i.e. the baseline's
        median time at the loosest tolerance at which it is no more accurate
        than cbopt, over cbopt's time (None when not measured).
    peak_mb : float or None
        Memory rows only: the command's peak resident memory (MB, 10^6 bytes),
        which `target` bounds (then in MB, ``met``: peak <= target).
    """

    name: str
    baseline: str
    n: int
    cbopt_s: float
    baseline_s: float
    ratio: float
    target: float | None = None
    met: bool | None = None
    spread: dict = field(default_factory=dict)
    repeats: int = 0
    note: str = ""
    budget_s: float | None = None
    matched_ratio: float | None = None
    peak_mb: float | None = None

    def as_dict(self) -> dict:
        """JSON-ready dict of every field."""
        return asdict(self)


def time_alternating(fns: Sequence[Callable[[], object]], repeats: int) -> list[list[float]]:
    """Wall-clock seconds of each of `fns`, run in alternating (ABBA) order."""
    times: list[list[float]] = [[] for _ in fns]
    for r in range(repeats):
        order = range(len(fns)) if r % 2 == 0 else reversed(range(len(fns)))
        for k in order:
            gc.collect()
            t0 = time.perf_counter()
            fns[k]()
            times[k].append(time.perf_counter() - t0)
    return times


def summarise(
    name: str,
    baseline: str,
    n: int,
    t_cb: Sequence[float],
    t_base: Sequence[float],
    target: float | None,
    note: str,
    per: int = 1,
    budget_s: float | None = None,
) -> BenchResult:
    """Summarise timings (each covering `per` operations) as a BenchResult.

    ``met`` combines the ratio `target` and the time budget `budget_s`
    (seconds per operation); it is None when neither is given.
    """
    cb, base = np.asarray(t_cb) / per, np.asarray(t_base) / per
    cb_s, base_s = float(np.median(cb)), float(np.median(base))
    ratio = base_s / cb_s
    checks = []
    if target is not None:
        checks.append(ratio >= target)
    if budget_s is not None:
        checks.append(cb_s <= budget_s)
    return BenchResult(
        name=name,
        baseline=baseline,
        n=n,
        cbopt_s=cb_s,
        baseline_s=base_s,
        ratio=ratio,
        target=target,
        met=bool(all(checks)) if checks else None,
        spread={
            "cbopt": [float(cb.min()), float(cb.max())],
            "baseline": [float(base.min()), float(base.max())],
        },
        repeats=len(t_cb),
        note=note,
        budget_s=budget_s,
    )


def log(progress: bool, text: str) -> None:
    if progress:
        print(text, flush=True)


def log_result(progress: bool, r: BenchResult) -> None:
    log(
        progress,
        f"  {r.name:<18} n={r.n:<7d} cbopt {fmt_s(r.cbopt_s):>9}  {r.baseline}: "
        f"{fmt_s(r.baseline_s):>9}  ratio {r.ratio:.3g}  ({r.note})",
    )


def fmt_s(seconds: float) -> str:
    if not np.isfinite(seconds):  # no baseline measured
        return "-"
    if seconds >= 1.0:
        return f"{seconds:.3g} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds * 1e6:.3g} us"


def format_table(results: Sequence[BenchResult]) -> str:
    """A Markdown table of results, one row per benchmark.

    Columns: name, n, cbopt median, baseline median (and what it is), ratio
    ``baseline / cbopt`` (> 1: cbopt faster), target, met.
    """
    rows = [
        "| benchmark | n | cbopt | baseline | ratio | target | met |",
        "|---|---:|---:|---|---:|---:|---|",
    ]
    for r in results:
        ratio_target = None if r.target == r.budget_s else r.target  # latency rows: seconds
        target = "-" if ratio_target is None else f"{ratio_target:g}x"
        if r.budget_s is not None:
            target = ("" if ratio_target is None else target + ", ") + f"< {fmt_s(r.budget_s)}"
        met = "-" if r.met is None else ("yes" if r.met else "no")
        ratio = f"{r.ratio:.3g}" if np.isfinite(r.ratio) else "-"
        cbopt = fmt_s(r.cbopt_s)
        if r.peak_mb is not None:  # memory rows: the peak against a memory budget
            cbopt, target = f"{r.peak_mb:.0f} MB in {cbopt}", f"< {r.target:g} MB"
        rows.append(
            f"| {r.name} | {r.n} | {cbopt} | {fmt_s(r.baseline_s)} "
            f"({r.baseline}) | {ratio} | {target} | {met} |"
        )
    return "\n".join(rows)


def format_notes(results: Sequence[BenchResult]) -> str:
    """A Markdown list of each benchmark's note (accuracy, rates, matched ratios)."""
    return "\n".join(f"- **{r.name}**, n = {r.n}: {r.note}" for r in results if r.note)


def single_threaded():
    """Limit BLAS/OpenMP pools to one thread (honest scipy baselines), if possible."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl is a dev dependency
        return contextlib.nullcontext()
    return threadpool_limits(1)
