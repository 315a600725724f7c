"""Station-placement benchmarks as `BenchResult` rows."""

from __future__ import annotations

from collections.abc import Sequence

from .core import BenchResult, log_result


def bench_placement_rows(sizes: Sequence[int], progress: bool = True) -> list[BenchResult]:
    """Station placement time against agent count (one NLP vs a loop of 1-D NLPs).

    Wraps `cbopt.placement.bench_placement` (cold build included, parent search,
    min_margin 0.1, separation) as `BenchResult` rows; one run per size.
    """
    import contextlib
    import io

    from ..placement import bench_placement

    with contextlib.redirect_stdout(io.StringIO()):
        rows = bench_placement(tuple(sizes))
    out = []
    for r in rows:
        res = BenchResult(
            "placement",
            "loop of per-agent 1-D NLPs (no separation)",
            int(r["k"]),
            float(r["total_s"]),
            float(r["loop_s"]),
            float(r["ratio"]),
            note=f"build {r['build_s']:.3f} s, solve {r['solve_s']:.3f} s, "
            f"{r['iterations']} IPOPT iterations, {r['status']}",
        )
        log_result(progress, res)
        out.append(res)
    return out


def suite(quick: bool, targets, progress: bool) -> list[BenchResult]:
    """The placement rows of `cbopt.bench.run_benchmarks`."""
    return bench_placement_rows((10, 100) if quick else (10, 100, 1000), progress)
