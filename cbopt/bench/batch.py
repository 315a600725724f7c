"""Batch benchmarks: many four-agent simulations at once, and on two workers."""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np

from ..batch import simulate_batch, stacked_graph
from ..graph import PursuitGraph
from ..initial import manifold_state, on_manifold
from ..pools import process_pool
from ..simulate import simulate
from ..system import CBSystem, cb_system
from .core import (
    BenchmarkError,
    BenchResult,
    fmt_s,
    log_result,
    single_threaded,
    summarise,
    time_alternating,
)
from .rhs import numpy_rhs
from .simulation import FIG2B_ALPHA, FIG2B_GRAPH, solve_ivp_runner

__all__ = [
    "TARGETS",
    "bench_batch",
    "bench_batch_workers",
    "fig2b_cases",
    "suite",
]


def fig2b_cases(cases: int, seed: int = 0, jitter: float = 0.02, spread: float = 0.05):
    """`cases` perturbed copies of the paper's Fig 2b circling formation.

    Bearing angles ``FIG2B_ALPHA`` each moved by a uniform draw in
    ``[-jitter, jitter]`` (radians), the cycle's three moved by zero-sum draws
    so they still add up to pi (a circling cycle, paper Prop 3.2); positions of
    the converged circling formation moved by `spread` times a standard normal draw, headings put on
    the CB manifold. Returns the graph, alphas (C, 4) and states (C, 12).
    """
    system = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    settled = simulate(system, manifold_state(system, seed=seed), np.linspace(0, 200, 3))
    base = settled.final_state.reshape(-1, 3)
    rng = np.random.default_rng(seed)
    shift = rng.uniform(-jitter, jitter, (cases, system.n))
    shift[:, :3] -= shift[:, :3].mean(axis=1, keepdims=True)  # the cycle's sum stays pi
    alpha = np.asarray(FIG2B_ALPHA) + shift
    states = np.empty((cases, 3 * system.n))
    for c in range(cases):
        x = base.copy()
        x[:, :2] += spread * rng.normal(size=(system.n, 2))
        sys_c = CBSystem(system.graph, tuple(alpha[c]), system.mu)
        states[c] = on_manifold(sys_c, x.reshape(-1))
    return system.graph, alpha, states


def _stacked_scipy(graph: PursuitGraph, alpha, x0, t, method: str):
    """One solve_ivp over every case stacked into one system (numpy RHS)."""
    big = CBSystem(stacked_graph(graph, x0.shape[0]), tuple(alpha.reshape(-1)), (1.0,) * alpha.size)
    return solve_ivp_runner(big, x0.reshape(-1), t, method, 1e-8, 1e-10, numpy_rhs)


def _reference(graph: PursuitGraph, alpha, x0, t) -> np.ndarray:
    """Final positions (n, 2) of one case by solve_ivp DOP853 at rtol = atol = 1e-12."""
    system = CBSystem(graph, tuple(alpha), (1.0,) * graph.n)
    sol = solve_ivp_runner(system, x0, t, "DOP853", 1e-12, 1e-12, numpy_rhs)()
    return sol.y[:, -1].reshape(graph.n, 3)[:, :2]


def bench_batch(
    cases: int = 10_000,
    repeats: int = 3,
    *,
    methods=("RK45", "DOP853"),
    target: float | None = None,
    agree_tol: float = 1e-3,
    sample: int = 20,
    progress: bool = False,
) -> BenchResult:
    """`simulate_batch` of `fig2b_cases` against one stacked `solve_ivp`.

    T = 100, output every unit, rtol 1e-8, atol 1e-10 on both sides; the
    fastest scipy method is the baseline (the best scipy approach: a loop of
    solve_ivp calls is ~50x slower; LSODA cannot run a stacked system this size,
    it allocates an N x N work array: 107 GiB at 10,000 cases). Both must
    agree on every final position to `agree_tol` and every cbopt case must
    succeed. Stacked error control
    uses a norm over all cases on both sides, so the note also gives each
    side's actual error on `sample` cases against single-case DOP853 runs at
    rtol = atol = 1e-12. Times are per batch; the note gives simulations per second.
    """
    graph, alpha, x0 = fig2b_cases(cases)
    t = np.linspace(0.0, 100.0, 101)
    system = cb_system(graph, FIG2B_ALPHA)

    def run_cbopt():
        return simulate_batch(system, x0, t, alpha=alpha)

    with single_threaded():
        t0 = time.perf_counter()
        res = run_cbopt()
        cold = time.perf_counter() - t0
        if any(s != "success" for s in res.status):
            raise BenchmarkError("bench_batch: a benchmark case did not succeed")
        runners, diffs, finals = [], {}, {}
        for m in methods:
            run = _stacked_scipy(graph, alpha, x0, t, m)
            sol = run()
            final = sol.y[:, -1].reshape(cases, graph.n, 3)[..., :2]
            diffs[m] = float(np.max(np.abs(final - res.final_states[..., :2])))
            if not diffs[m] <= agree_tol:
                raise BenchmarkError(
                    f"bench_batch: cbopt and stacked solve_ivp {m} differ by {diffs[m]:.3g}"
                )
            runners.append(run)
            finals[m] = final
        picks = np.linspace(0, cases - 1, min(sample, cases)).astype(int)
        ref = np.stack([_reference(graph, alpha[c], x0[c], t) for c in picks])
        errors = {m: float(np.max(np.abs(f[picks] - ref))) for m, f in finals.items()}
        err_cb = float(np.max(np.abs(res.final_states[picks, :, :2] - ref)))
        t_cb, *t_sp = time_alternating([run_cbopt, *runners], repeats)
    medians = [float(np.median(x)) for x in t_sp]
    best = int(np.argmin(medians))
    others = "; ".join(f"{m} {fmt_s(v)}" for m, v in zip(methods, medians, strict=True))
    cb = float(np.median(t_cb))
    note = (
        f"{cases / cb:.4g} sims/s vs {cases / medians[best]:.4g}; final positions agree to "
        f"{diffs[methods[best]]:.1e}; {res.stats['stacked_runs']} stacked calls, "
        f"{res.stats['rerun_cases']} cases finished alone; cold {fmt_s(cold)}; scipy: {others}; "
        f"max final-position error on {len(picks)} cases vs DOP853 at 1e-12: cbopt {err_cb:.1e}, "
        + ", ".join(f"{m} {e:.1e}" for m, e in errors.items())
    )
    row = summarise(
        "batch", f"one stacked solve_ivp {methods[best]}", cases, t_cb, t_sp[best], target, note
    )
    log_result(progress, row)
    return row


def bench_batch_workers(
    cases: int = 10_000,
    repeats: int = 3,
    *,
    workers: int = 2,
    target: float | None = None,
    progress: bool = False,
) -> BenchResult:
    """`simulate_batch` on `workers` warm processes against the same in one process.

    The pool (spawned processes that end with this one, `cbopt.pools`) is
    started and warmed up (one untimed call, which compiles or loads the
    right-hand side and builds each worker's integrators) before timing, as a
    study runner keeps its workers.
    """
    graph, alpha, x0 = fig2b_cases(cases)
    t = np.linspace(0.0, 100.0, 101)
    system = cb_system(graph, FIG2B_ALPHA)
    with process_pool(workers) as pool:

        def run_pool():
            return simulate_batch(system, x0, t, alpha=alpha, workers=workers, executor=pool)

        def run_one():
            return simulate_batch(system, x0, t, alpha=alpha)

        for _ in range(2 * workers):  # warm every worker (a task may land on any)
            a = run_pool()
        b = run_one()  # the same stacks of `max_stack` cases, in this process
        diff = float(np.max(np.abs(a.final_states - b.final_states)))
        if not diff <= 1e-12:
            raise BenchmarkError(f"bench_batch_workers: pool and serial differ by {diff:.3g}")
        t_pool, t_one = time_alternating([run_pool, run_one], repeats)
    note = (
        f"{cases / float(np.median(t_pool)):.4g} sims/s on {workers} workers, "
        f"{cases / float(np.median(t_one)):.4g} in one process; results identical"
    )
    row = summarise(
        f"batch_{workers}_workers",
        "simulate_batch in one process",
        cases,
        t_pool,
        t_one,
        target,
        note,
    )
    log_result(progress, row)
    return row


TARGETS = {"batch": 1.5, "batch_2_workers": 1.8}
"""Ratios from the performance issue."""


def suite(quick: bool, targets: Mapping[str, float], progress: bool) -> list[BenchResult]:
    """The batch rows of `cbopt.bench.run_benchmarks` (1000 cases quick, 10,000 full)."""
    cases = 1_000 if quick else 10_000
    goal = {**TARGETS, **targets}
    return [
        bench_batch(cases, target=goal.get("batch"), progress=progress),
        bench_batch_workers(
            cases, 3 if quick else 7, target=goal.get("batch_2_workers"), progress=progress
        ),
    ]
