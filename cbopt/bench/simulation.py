"""Simulation benchmarks: cbopt's `simulate` against scipy's solve_ivp.

Every benchmark names its baseline, checks that cbopt and the baseline agree
numerically *before* timing anything (a `BenchmarkError` otherwise), then times
the two alternately (ABBA order) over several repeats and reports medians, the
min/max spread and the ratio ``baseline_s / cbopt_s`` (> 1: cbopt is faster).
The baseline RHS `numpy_rhs` and the RHS benchmarks (``model_build_rhs``,
``rhs_eval``) live in `cbopt.bench.rhs`; `suite`
runs both sections.

Benchmarks
----------
``simulate_<n>``
    `cbopt.simulate.simulate` (CVODES) against `scipy.integrate.solve_ivp`
    with `numpy_rhs`, same tolerances and output times, on a nearly regular
    circling polygon of n agents (alpha_i = pi/n, so the cycle's alphas sum to
    pi like the paper's Fig 2b cycle). cbopt is timed warm (its integrator is
    cached after the first call); the first (cold) call is in the note.
``simulate_fig2b``
    The paper's Fig 2b system (graph ``1>2,2>3,3>1,4>1``) against solve_ivp
    RK45 and DOP853; the faster scipy method is the baseline.
``simulate_scaling``
    Cost of `simulate` against n (`bench_scaling`): linear extrapolation from
    the smallest size is the baseline.

Everything runs single-threaded: numpy's elementwise ufuncs do not use BLAS, so
``OPENBLAS_NUM_THREADS=1`` changes nothing here, and CasADi's virtual machine and
CVODES (serial N_Vector) use one core. Run ``python -m cbopt.bench [--quick]``.
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import replace

import numpy as np

from ..graph import cycle
from ..initial import manifold_state, on_manifold
from ..models import CBModel, GraphStructure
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
from .rhs import RHS, bench_model_build, bench_rhs_eval, numpy_rhs

__all__ = [
    "FIG2B_ALPHA",
    "FIG2B_GRAPH",
    "bench_scaling",
    "bench_simulate",
    "bench_simulate_cycle",
    "bench_simulate_fig2b",
    "circling_state",
    "solve_ivp_runner",
    "suite",
]

FIG2B_GRAPH = "1>2,2>3,3>1,4>1"
FIG2B_ALPHA = (np.pi / 3, np.pi / 4, 5 * np.pi / 12, np.pi / 6)  # paper Fig 2b, circling


# ----------------------------------------------------- simulation benchmarks
def circling_state(system: CBSystem, perturbation: float = 0.05, seed: int = 0) -> np.ndarray:
    """A perturbed regular polygon with unit arcs, on the CB manifold.

    Agents of a cycle sit counter-clockwise on a circle of radius
    ``1 / (2 sin(pi/n))``, each position moved by ``perturbation`` times a
    standard normal draw; headings put every agent on the CB manifold. With
    ``alpha_i = pi/n`` the unperturbed polygon is a circling equilibrium.
    """
    n = system.n
    radius = 1.0 / (2.0 * np.sin(np.pi / n))
    ang = 2.0 * np.pi * np.arange(n) / n
    pos = radius * np.column_stack([np.cos(ang), np.sin(ang)])
    pos += perturbation * np.random.default_rng(seed).normal(size=pos.shape)
    return on_manifold(system, np.column_stack([pos, np.zeros(n)]).reshape(-1))


def solve_ivp_runner(system: CBSystem, x0, timepts, method, rtol, atol, rhs: RHS):
    """A closure running solve_ivp with `rhs` on `system`; it returns the solution."""
    from scipy.integrate import solve_ivp  # dev dependency, only needed here

    alpha, mu = np.asarray(system.alpha), np.asarray(system.mu)
    targets = np.asarray(system.graph.targets)
    t = np.asarray(timepts, dtype=float)

    def run():
        sol = solve_ivp(
            lambda _t, y: rhs(y, alpha, mu, targets),
            (t[0], t[-1]),
            x0,
            method=method,
            t_eval=t,
            rtol=rtol,
            atol=atol,
        )
        if not sol.success:
            raise BenchmarkError(f"solve_ivp {method} failed: {sol.message}")
        return sol

    return run


def _check_final(what: str, traj, sol, tol: float) -> float:
    """Max final-position difference of cbopt and solve_ivp; raise if above tol."""
    if traj.status != "success":
        raise BenchmarkError(f"{what}: the cbopt run did not succeed ({traj.message})")
    n = traj.system.n
    diff = float(np.max(np.abs(sol.y[:, -1].reshape(n, 3)[:, :2] - traj.states[-1, :, :2])))
    if not np.isfinite(diff) or diff > tol:
        raise BenchmarkError(
            f"{what}: final positions of cbopt and the baseline differ by {diff:.3g} > {tol:g}"
        )
    return diff


def _final_error(final_positions: np.ndarray, reference: np.ndarray | None) -> float:
    if reference is None:
        return float("nan")
    return float(np.max(np.abs(final_positions - reference)))


def bench_simulate(
    system: CBSystem,
    initial_state: np.ndarray,
    timepts: np.ndarray,
    repeats: int = 5,
    *,
    name: str = "simulate",
    methods: Sequence[str] = ("RK45", "DOP853", "LSODA"),
    rtol: float = 1e-8,
    atol: float = 1e-10,
    agree_tol: float = 1e-4,
    reference: bool = True,
    baseline_rhs: RHS = numpy_rhs,
    target: float | None = None,
    progress: bool = False,
) -> BenchResult:
    """`simulate` (CVODES) against `scipy.integrate.solve_ivp` with a numpy RHS.

    Both use the same `rtol`, `atol` and output times. Each scipy method must
    agree with cbopt on the final positions to `agree_tol`; the fastest over
    that checked run and one more is the baseline, and only it is timed
    against cbopt (the others' best times are in the note). With
    `reference`, a DOP853 run at rtol = atol = 1e-12 (untimed) gives every
    side's actual error in the note, so equal accuracy can be read off, and
    `_matched_accuracy` times the baseline loosened to cbopt's accuracy. cbopt
    is timed warm (its integrator and compiled RHS are cached after the first
    call); the first call is in the note as the cold time. BLAS thread pools
    are limited to one thread for both sides.

    Parameters
    ----------
    system : CBSystem
        What to simulate.
    initial_state : ndarray, shape (3n,)
        Full state at ``timepts[0]``; the run must not collide.
    timepts : ndarray
        Output times for both sides.
    repeats : int
        Timed repeats of each side.
    name : str
        Benchmark name.
    methods : sequence of str
        solve_ivp methods to try as baselines.
    rtol, atol : float
        Tolerances of both integrators.
    agree_tol : float
        Allowed max difference of the final positions (absolute; positions are
        O(100) after T = 100, and the note gives each side's actual error).
    reference : bool
        Compute the tight reference solution for the accuracy note.
    baseline_rhs : callable
        ``(x, alpha, mu, targets) -> xdot`` used by solve_ivp.
    target : float, optional
        Minimum ratio to meet.
    progress : bool
        Print the result when measured.

    Returns
    -------
    BenchResult
    """
    x0 = np.asarray(initial_state, dtype=float)
    n = system.n

    def run_cbopt():
        return simulate(system, x0, timepts, rtol=rtol, atol=atol)

    with single_threaded():
        t0 = time.perf_counter()
        traj = run_cbopt()
        cold = time.perf_counter() - t0
        ref = None
        if reference:
            ref_run = solve_ivp_runner(system, x0, timepts, "DOP853", 1e-12, 1e-12, baseline_rhs)
            ref = ref_run().y[:, -1].reshape(n, 3)[:, :2]
        runners, first, nfev, errors = [], [], {}, {}
        for m in methods:
            run = solve_ivp_runner(system, x0, timepts, m, rtol, atol, baseline_rhs)
            t1 = time.perf_counter()
            sol = run()
            t2 = time.perf_counter()
            run()  # a second run, so one slow first run cannot pick the baseline
            first.append(min(t2 - t1, time.perf_counter() - t2))
            _check_final(f"{name} vs solve_ivp {m}", traj, sol, agree_tol)
            nfev[m] = sol.nfev
            errors[m] = _final_error(sol.y[:, -1].reshape(n, 3)[:, :2], ref)
            runners.append(run)
        # the method fastest over its checked run and one more is the baseline;
        # only it is timed against cbopt, so the others (LSODA's N x N work array
        # at 1e4 agents) cannot disturb the timed runs
        best = int(np.argmin(first))
        t_cb, t_base = time_alternating([run_cbopt, runners[best]], repeats)
    m = methods[best]
    pairs = zip(methods, first, strict=True)
    others = "; ".join(f"{o} {fmt_s(t)}" for k, (o, t) in enumerate(pairs) if k != best)
    others = f"{others} (best of two runs each)" if others else ""
    err_cb = _final_error(traj.states[-1, :, :2], ref)
    accuracy = (
        f"final-position error vs DOP853 at 1e-12: cbopt {err_cb:.1e} "
        + ", ".join(f"{k} {v:.1e}" for k, v in errors.items())
        + "; "
        if reference
        else ""
    )
    note = (
        f"{accuracy}cbopt {traj.stats['rhs']} RHS, {traj.stats['multistep']}, cold first call "
        f"{fmt_s(cold)}, {traj.stats['refined_intervals']} refined intervals; "
        f"{m} nfev {nfev[m]}" + (f"; also tried {others}" if others else "")
    )
    baseline = f"solve_ivp {m} + numpy RHS"
    res = summarise(name, baseline, n, t_cb, t_base, target, note)
    if reference:
        matched, text = _matched_accuracy(
            system, x0, timepts, m, (rtol, atol), (errors[m], err_cb), ref, repeats, baseline_rhs
        )
        ratio = None if matched is None else matched / res.cbopt_s
        text += "" if ratio is None else f": ratio {ratio:.3g}"
        res = replace(res, note=f"{res.note}; {text}", matched_ratio=ratio)
    log_result(progress, res)
    return res


def _matched_accuracy(system, x0, timepts, method, tols, errors, ref, repeats, rhs):
    """Time of `method` at the loosest tolerance at which it is no more accurate than cbopt.

    When the baseline at the common tolerance is already no more accurate than
    cbopt (``errors = (baseline, cbopt)``), that is the matched comparison; else its
    ``rtol`` and ``atol`` are loosened tenfold at a time (up to 1000x) until its
    final-position error reaches cbopt's. Returns (median seconds or None, note).
    """
    (rtol, atol), (err_base, err_cb) = tols, errors
    if err_base >= err_cb:
        return None, f"cbopt is at least as accurate as {method} at rtol {rtol:g}: matched already"
    n = system.n
    for k in (1, 2, 3):
        loose = (rtol * 10.0**k, atol * 10.0**k)
        run = solve_ivp_runner(system, x0, timepts, method, *loose, rhs)
        err = _final_error(run().y[:, -1].reshape(n, 3)[:, :2], ref)
        if err >= err_cb:
            (t,) = time_alternating([run], repeats)
            med = float(np.median(t))
            return med, (
                f"at matched accuracy {method} needs rtol {loose[0]:g} "
                f"(error {err:.1e} >= cbopt's {err_cb:.1e}) and takes {fmt_s(med)}"
            )
    return None, f"{method} stays more accurate than cbopt up to rtol {rtol * 1e3:g}"


def bench_simulate_cycle(
    n: int = 1000,
    repeats: int = 5,
    *,
    t_final: float = 100.0,
    dt: float = 1.0,
    perturbation: float = 0.05,
    seed: int = 0,
    name: str | None = None,
    **kwargs,
) -> BenchResult:
    """`bench_simulate` on a perturbed circling polygon of n agents.

    ``alpha_i = pi / n`` (sum pi), unit arcs, positions perturbed by
    `perturbation` (see `circling_state`), output every `dt` up to `t_final`.
    Further keywords go to `bench_simulate`.
    """
    system = cb_system(cycle(n), np.pi / n)
    x0 = circling_state(system, perturbation, seed)
    timepts = np.linspace(0.0, t_final, round(t_final / dt) + 1)
    return bench_simulate(system, x0, timepts, repeats, name=name or f"simulate_{n}", **kwargs)


def bench_simulate_fig2b(
    repeats: int = 5, *, t_final: float = 100.0, seed: int = 0, **kwargs
) -> BenchResult:
    """`bench_simulate` on the paper's Fig 2b system against RK45, DOP853 and LSODA.

    Initial state: `cbopt.initial.manifold_state` with `seed`; output every
    unit of time up to `t_final`. Further keywords go to `bench_simulate`.
    """
    system = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    timepts = np.linspace(0.0, t_final, round(t_final) + 1)
    return bench_simulate(
        system, manifold_state(system, seed=seed), timepts, repeats, name="simulate_fig2b", **kwargs
    )


def bench_scaling(
    sizes: Sequence[int],
    repeats: int = 3,
    *,
    measured: Mapping[int, float] | None = None,
    target: float | None = 0.67,
    progress: bool = False,
) -> list[BenchResult]:
    """Cost of `simulate` against n: is it linear?

    The perturbed circling polygon of `bench_simulate_cycle` (T = 100, output
    every unit, rtol 1e-8) for each n in `sizes`. The "baseline" of each row is
    linear extrapolation from the smallest size, ``t(n0) n / n0``, so ``ratio >=
    1`` means no worse than linear (target 0.67: at most 1.5x the linear cost;
    CVODES's steps do not depend on n, but caches do). `measured` supplies
    already-timed sizes (median seconds) so they are not run again.

    Returns
    -------
    list of BenchResult
        Named ``"simulate_scaling"``, one per size.
    """
    times = dict(measured or {})
    runs: dict[int, list[float]] = {}
    for n in sizes:
        if n in times:
            runs[n] = [times[n]]
            continue
        system = cb_system(cycle(n), np.pi / n)
        x0 = circling_state(system)
        timepts = np.linspace(0.0, 100.0, 101)
        simulate(system, x0, timepts)  # cold: compile / load, build the integrator
        (runs[n],) = time_alternating(
            [lambda s=system, x=x0, t=timepts: simulate(s, x, t)], repeats
        )
    n0 = min(sizes)
    t0 = float(np.median(runs[n0]))
    rows = []
    for n in sizes:
        linear = t0 * n / n0
        note = f"{float(np.median(runs[n])) / n * 1e9 / 100:.3g} ns per agent per unit time"
        res = summarise(
            "simulate_scaling", f"linear from n={n0}", n, runs[n], [linear], target, note
        )
        log_result(progress, res)
        rows.append(res)
    return rows


def suite(quick: bool, targets: Mapping[str, float], progress: bool) -> list[BenchResult]:
    """The RHS and simulation benchmarks of `cbopt.bench.run_benchmarks`.

    Quick: RHS at 1e3 (and build at 1e3, 1e4), a 200-agent simulation, Fig 2b.
    Full: RHS and build at 1e3..1e5, simulations of 1e3 and 1e4 agents against
    scipy, Fig 2b, and the scaling table up to 1e5 agents.
    """
    repeats = 3 if quick else 5
    kw = {"repeats": repeats, "progress": progress}
    _ = CBModel(GraphStructure.of(cycle(3))).dynamics  # warm CasADi up, untimed
    sizes = (1_000, 10_000, 100_000)
    results = [
        *bench_model_build(
            sizes[:2] if quick else sizes, target=targets.get("model_build_rhs"), **kw
        ),
        *bench_rhs_eval(sizes[:1] if quick else sizes, target=targets.get("rhs_eval"), **kw),
    ]
    sims = (200,) if quick else (1_000, 10_000)
    for n in sims:
        name = f"simulate_{n}"
        results.append(bench_simulate_cycle(n, target=targets.get(name), **kw))
    results.append(bench_simulate_fig2b(target=targets.get("simulate_fig2b"), **kw))
    if not quick:
        measured = {
            r.n: r.cbopt_s for r in results if r.name.startswith("simulate_") and r.n in sims
        }
        results.extend(bench_scaling((*sims, 100_000), measured=measured, progress=progress))
    return results
