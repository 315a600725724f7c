"""Benchmarks: cbopt against what a user would write with numpy and scipy.

Every benchmark names its baseline, checks that cbopt and the baseline agree
numerically *before* timing anything (a `BenchmarkError` otherwise), then times
the two alternately (ABBA order) over several repeats and reports medians, the
min/max spread and the ratio ``baseline_s / cbopt_s`` (> 1: cbopt is faster).

Benchmarks
----------
``model_build_rhs``
    Build the full model fresh (``CBModel(GraphStructure.of(graph)).dynamics``,
    bypassing the `cbopt.models.model_for` cache) plus one RHS evaluation,
    against one evaluation of `numpy_rhs` (whose "build" is nothing), on a
    cycle of n agents with random alphas.
``rhs_eval``
    Steady-state cost of one RHS evaluation of the built model (numpy in,
    numpy out, as a user calls it) against `numpy_rhs`; the note gives the rate
    in agent-evaluations per second.
``simulate_<n>``
    `cbopt.simulate.simulate` (CVODES) against `scipy.integrate.solve_ivp`
    with `numpy_rhs`, same tolerances and output times, on a nearly regular
    circling polygon of n agents (alpha_i = pi/n, so the cycle's alphas sum to
    pi like the paper's Fig 2b cycle). cbopt is timed warm (its integrator is
    cached after the first call); the first (cold) call is in the note.
``simulate_fig2b``
    The paper's Fig 2b system (graph ``1>2,2>3,3>1,4>1``) against solve_ivp
    RK45 and DOP853; the faster scipy method is the baseline.

Everything runs single-threaded: numpy's elementwise ufuncs do not use BLAS, so
``OPENBLAS_NUM_THREADS=1`` changes nothing here, and CasADi's virtual machine and
CVODES (serial N_Vector) use one core. Run ``python -m cbopt.bench [--quick]``.
"""

from __future__ import annotations

import gc
import os
import platform
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field

import casadi as ca
import numpy as np

from .graph import PursuitGraph, cycle
from .initial import manifold_state, on_manifold, random_state
from .models import CBModel, GraphStructure, model_for
from .simulate import simulate
from .system import CBSystem, cb_system

RHS = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]
FIG2B_GRAPH = "1>2,2>3,3>1,4>1"
FIG2B_ALPHA = (np.pi / 3, np.pi / 4, 5 * np.pi / 12, np.pi / 6)  # paper Fig 2b, circling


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
        ``ratio >= target`` (None without a target).
    spread : dict
        ``{"cbopt": [min, max], "baseline": [min, max]}`` seconds over the repeats.
    repeats : int
        Timed repeats of each side.
    note : str
        Agreement achieved and other measurements (rates, cold times, ...).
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

    def as_dict(self) -> dict:
        """JSON-ready dict of every field."""
        return asdict(self)


# ------------------------------------------------------------------ baseline
def numpy_rhs(x: np.ndarray, alpha: np.ndarray, mu: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """CB pursuit RHS in plain vectorised numpy, as a user would write it.

    Paper eqs. 1 and 6: ``r_i' = (cos phi_i, sin phi_i)``, ``phi_i' = mu_i
    sin(kappa_i - alpha_i) + (sin kappa_i + sin theta_i) / rho_i``, with the
    state layout of `cbopt.models` (agent i at ``x[3i:3i+3]`` = x, y, phi).

    Parameters
    ----------
    x : ndarray, shape (3n,)
        Full state.
    alpha, mu : ndarray, shape (n,)
        Bearing angles (radians) and gains.
    targets : ndarray of int, shape (n,)
        ``targets[i]`` is the index of agent i's target.

    Returns
    -------
    ndarray, shape (3n,)

    Examples
    --------
    >>> xdot = numpy_rhs(np.array([0.0, 0, 0, 1, 0, 0]), np.zeros(2), np.ones(2), np.array([1, 0]))
    >>> xdot.round(12).tolist()
    [1.0, 0.0, 0.0, 1.0, 0.0, 0.0]
    """
    px, py, phi = x.reshape(-1, 3).T
    dx, dy = px[targets] - px, py[targets] - py
    rho = np.hypot(dx, dy)
    los = np.arctan2(dy, dx)  # direction of the line of sight i -> j
    kappa = los - phi
    theta = los + np.pi - phi[targets]
    u = mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho
    return np.column_stack([np.cos(phi), np.sin(phi), u]).reshape(-1)


# ------------------------------------------------------------------- helpers
def _time_alternating(fns: Sequence[Callable[[], object]], repeats: int) -> list[list[float]]:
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


def _result(
    name: str,
    baseline: str,
    n: int,
    t_cb: Sequence[float],
    t_base: Sequence[float],
    target: float | None,
    note: str,
    per: int = 1,
) -> BenchResult:
    """Summarise timings (each covering `per` operations) as a BenchResult."""
    cb, base = np.asarray(t_cb) / per, np.asarray(t_base) / per
    cb_s, base_s = float(np.median(cb)), float(np.median(base))
    ratio = base_s / cb_s
    return BenchResult(
        name=name,
        baseline=baseline,
        n=n,
        cbopt_s=cb_s,
        baseline_s=base_s,
        ratio=ratio,
        target=target,
        met=None if target is None else bool(ratio >= target),
        spread={
            "cbopt": [float(cb.min()), float(cb.max())],
            "baseline": [float(base.min()), float(base.max())],
        },
        repeats=len(t_cb),
        note=note,
    )


def _check_rhs(what: str, y_cb: np.ndarray, y_base: np.ndarray, rtol: float) -> float:
    """Relative max difference of two RHS values; raise if above `rtol`."""
    err = float(np.max(np.abs(y_cb - y_base)) / max(1.0, float(np.max(np.abs(y_cb)))))
    if not np.isfinite(err) or err > rtol:
        raise BenchmarkError(
            f"{what}: cbopt and the numpy RHS differ by {err:.3g} (relative) > {rtol:g}; "
            "the baseline does not compute the same model"
        )
    return err


def _rhs_case(n: int, seed: int) -> tuple[PursuitGraph, CBSystem, np.ndarray]:
    """A cycle of n agents, random alphas in (-pi, pi] and a random state."""
    graph = cycle(n)
    alpha = np.random.default_rng(seed).uniform(-np.pi, np.pi, n)
    system = cb_system(graph, alpha)
    _ = graph.components  # decompose the graph once, outside any timing
    return graph, system, random_state(graph, seed=seed)


def _log(progress: bool, text: str) -> None:
    if progress:
        print(text, flush=True)


def _log_result(progress: bool, r: BenchResult) -> None:
    _log(
        progress,
        f"  {r.name:<18} n={r.n:<7d} cbopt {_fmt_s(r.cbopt_s):>9}  {r.baseline}: "
        f"{_fmt_s(r.baseline_s):>9}  ratio {r.ratio:.3g}  ({r.note})",
    )


# ------------------------------------------------------------ RHS benchmarks
def bench_model_build(
    sizes: Sequence[int] = (1_000, 10_000, 100_000),
    repeats: int = 5,
    *,
    seed: int = 0,
    baseline_rhs: RHS = numpy_rhs,
    target: float | None = None,
    rtol: float = 1e-9,
    progress: bool = False,
) -> list[BenchResult]:
    """Fresh model build plus one RHS evaluation against one numpy evaluation.

    cbopt: ``GraphStructure.of(graph)``, ``CBModel(...).dynamics`` (no cache)
    and one call with numpy input converted back to numpy. Baseline: the
    targets as an int array plus one `baseline_rhs` call.

    Parameters
    ----------
    sizes : sequence of int
        Numbers of agents (a cycle of each size).
    repeats : int
        Timed repeats per size and side.
    seed : int
        Seed of the alphas and the random state.
    baseline_rhs : callable
        ``(x, alpha, mu, targets) -> xdot``, default `numpy_rhs`.
    target : float, optional
        Minimum ratio to meet.
    rtol : float
        Agreement required between the two RHS values (relative to max |xdot|).
    progress : bool
        Print each result as it is measured.

    Returns
    -------
    list of BenchResult
        One per size, named ``"model_build_rhs"``.

    Examples
    --------
    >>> [r.n for r in bench_model_build(sizes=(50,), repeats=1)]
    [50]
    """
    results = []
    for n in sizes:
        graph, system, x = _rhs_case(n, seed)
        alpha, mu = np.asarray(system.alpha), np.asarray(system.mu)
        split: list[tuple[float, float]] = []

        def run_cbopt(graph=graph, alpha=alpha, mu=mu, x=x, split=split) -> np.ndarray:
            t0 = time.perf_counter()
            f = CBModel(GraphStructure.of(graph)).dynamics
            t1 = time.perf_counter()
            y = np.asarray(f(x, np.concatenate([alpha, mu]))).reshape(-1)
            split.append((t1 - t0, time.perf_counter() - t1))
            return y

        def run_base(graph=graph, alpha=alpha, mu=mu, x=x) -> np.ndarray:
            return baseline_rhs(x, alpha, mu, np.asarray(graph.targets))

        err = _check_rhs(f"model_build_rhs n={n}", run_cbopt(), run_base(), rtol)
        split.clear()
        t_cb, t_base = _time_alternating([run_cbopt, run_base], repeats)
        build, first = np.median(np.asarray(split), axis=0)
        note = (
            f"cbopt = build {_fmt_s(build)} + first eval {_fmt_s(first)}; "
            f"RHS agree to {err:.1e} rel"
        )
        res = _result("model_build_rhs", "numpy RHS, 1 eval", n, t_cb, t_base, target, note)
        _log_result(progress, res)
        results.append(res)
    return results


def bench_rhs_eval(
    sizes: Sequence[int] = (1_000, 10_000, 100_000),
    repeats: int = 5,
    *,
    seed: int = 0,
    baseline_rhs: RHS = numpy_rhs,
    calls: int | None = None,
    target: float | None = None,
    rtol: float = 1e-9,
    progress: bool = False,
) -> list[BenchResult]:
    """Steady-state RHS evaluation: built cbopt Function against numpy.

    Each timed repeat makes `calls` evaluations (default ``max(5, 2e5 // n)``);
    times are per evaluation. cbopt is called with numpy arrays and its output
    converted to numpy; the note also gives the rate with CasADi DM in and out.

    Returns
    -------
    list of BenchResult
        One per size, named ``"rhs_eval"``.
    """
    results = []
    for n in sizes:
        graph, system, x = _rhs_case(n, seed)
        alpha, mu, targets = (
            np.asarray(system.alpha),
            np.asarray(system.mu),
            np.asarray(graph.targets),
        )
        f = model_for(graph).dynamics
        p = system.p
        k = calls if calls is not None else max(5, 200_000 // n)
        err = _check_rhs(
            f"rhs_eval n={n}",
            np.asarray(f(x, p)).reshape(-1),
            baseline_rhs(x, alpha, mu, targets),
            rtol,
        )

        def run_cbopt(f=f, x=x, p=p, k=k) -> None:
            for _ in range(k):
                np.asarray(f(x, p))

        def run_base(x=x, alpha=alpha, mu=mu, targets=targets, k=k) -> None:
            for _ in range(k):
                baseline_rhs(x, alpha, mu, targets)

        x_dm, p_dm = ca.DM(x), ca.DM(p)

        def run_dm(f=f, x_dm=x_dm, p_dm=p_dm, k=k) -> None:
            for _ in range(k):
                f(x_dm, p_dm)

        t_cb, t_base, t_dm = _time_alternating([run_cbopt, run_base, run_dm], repeats)
        res = _result("rhs_eval", "numpy RHS", n, t_cb, t_base, target, "", per=k)
        rate_dm = n * k / float(np.median(t_dm))
        note = (
            f"agent-evals/s: cbopt {n / res.cbopt_s:.3g} ({f.class_name()}; "
            f"{rate_dm:.3g} with DM in/out), numpy {n / res.baseline_s:.3g}; "
            f"{k} evals per repeat; RHS agree to {err:.1e} rel"
        )
        res = BenchResult(**{**res.as_dict(), "note": note})
        _log_result(progress, res)
        results.append(res)
    return results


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


def _solve_ivp_runner(system: CBSystem, x0, timepts, method, rtol, atol, rhs: RHS):
    """A closure running solve_ivp with `rhs`; returns (run, last solution holder)."""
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


def bench_simulate(
    system: CBSystem,
    initial_state: np.ndarray,
    timepts: np.ndarray,
    repeats: int = 5,
    *,
    name: str = "simulate",
    methods: Sequence[str] = ("DOP853",),
    rtol: float = 1e-8,
    atol: float = 1e-10,
    agree_tol: float = 1e-5,
    baseline_rhs: RHS = numpy_rhs,
    target: float | None = None,
    progress: bool = False,
) -> BenchResult:
    """`simulate` (CVODES) against `scipy.integrate.solve_ivp` with a numpy RHS.

    Both use the same `rtol`, `atol` and output times. Each scipy method must
    agree with cbopt on the final positions to `agree_tol`; the fastest (by
    median) is the baseline. cbopt is timed warm; the first call, which builds
    and caches its integrator, is reported in the note as the cold time.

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
        Allowed max difference of the final positions.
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

    def run_cbopt():
        return simulate(system, x0, timepts, rtol=rtol, atol=atol)

    t0 = time.perf_counter()
    traj = run_cbopt()
    cold = time.perf_counter() - t0
    runners, diffs, nfev = [], {}, {}
    for m in methods:
        run = _solve_ivp_runner(system, x0, timepts, m, rtol, atol, baseline_rhs)
        sol = run()
        diffs[m] = _check_final(f"{name} vs solve_ivp {m}", traj, sol, agree_tol)
        nfev[m] = sol.nfev
        runners.append(run)
    t_cb, *t_scipy = _time_alternating([run_cbopt, *runners], repeats)
    medians = [float(np.median(t)) for t in t_scipy]
    best = int(np.argmin(medians))
    m = methods[best]
    others = "; ".join(
        f"{o} {_fmt_s(t)}"
        for k, (o, t) in enumerate(zip(methods, medians, strict=True))
        if k != best
    )
    note = (
        f"final positions agree to {diffs[m]:.1e}; cbopt cold first call {_fmt_s(cold)}, "
        f"{traj.stats['refined_intervals']} refined intervals of {len(timepts) - 1}; "
        f"{m} nfev {nfev[m]}" + (f"; also tried {others}" if others else "")
    )
    baseline = f"solve_ivp {m} + numpy RHS"
    res = _result(name, baseline, system.n, t_cb, t_scipy[best], target, note)
    _log_result(progress, res)
    return res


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
    """`bench_simulate` on the paper's Fig 2b system against RK45 and DOP853.

    Initial state: `cbopt.initial.manifold_state` with `seed`; output every
    unit of time up to `t_final`. Further keywords go to `bench_simulate`.
    """
    system = cb_system(FIG2B_GRAPH, FIG2B_ALPHA)
    timepts = np.linspace(0.0, t_final, round(t_final) + 1)
    kwargs.setdefault("methods", ("RK45", "DOP853"))
    return bench_simulate(
        system, manifold_state(system, seed=seed), timepts, repeats, name="simulate_fig2b", **kwargs
    )


# --------------------------------------------------------------------- suite
def environment() -> dict:
    """Versions and machine facts that the timings depend on."""
    import scipy

    return {
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scipy": scipy.__version__,
        "casadi": ca.__version__,
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }


TARGETS = {"simulate_1000": 5.0, "simulate_fig2b": 10.0}
"""Minimum ratios (baseline / cbopt) from the performance issue; others are reported only."""


def run_benchmarks(
    quick: bool = False,
    progress: bool = True,
    targets: Mapping[str, float] | None = None,
) -> list[BenchResult]:
    """Run every benchmark and return the results.

    Full mode takes well under three minutes on two cores; quick mode (fewer
    repeats, smaller sizes) a few seconds.

    Parameters
    ----------
    quick : bool
        Sizes 1e3 and 1e4 for the RHS, a 200-agent simulation, 3 repeats.
    progress : bool
        Print each result as it is measured.
    targets : mapping of str to float, optional
        Minimum ratio per benchmark name (e.g. ``{"simulate_1000": 1.0}``).

    Returns
    -------
    list of BenchResult

    Examples
    --------
    >>> results = run_benchmarks(quick=True, progress=False)  # doctest: +SKIP
    >>> print(format_table(results))  # doctest: +SKIP
    """
    targets = dict(targets or {})
    repeats = 3 if quick else 7
    sizes = (1_000, 10_000) if quick else (1_000, 10_000, 100_000)
    n_sim = 200 if quick else 1000
    _log(progress, "cbopt benchmarks (ratio = baseline / cbopt, > 1: cbopt faster)")
    _log(progress, "  " + ", ".join(f"{k} {v}" for k, v in environment().items()))
    _ = CBModel(GraphStructure.of(cycle(3))).dynamics  # warm CasADi up, untimed
    kw = {"repeats": repeats, "progress": progress}
    results = [
        *bench_model_build(sizes, target=targets.get("model_build_rhs"), **kw),
        *bench_rhs_eval(sizes, target=targets.get("rhs_eval"), **kw),
    ]
    name = f"simulate_{n_sim}"
    results.append(bench_simulate_cycle(n_sim, target=targets.get(name), **kw))
    if not quick:
        name = f"simulate_{n_sim}_dt0.5"
        results.append(
            bench_simulate_cycle(n_sim, dt=0.5, name=name, target=targets.get(name), **kw)
        )
    results.append(bench_simulate_fig2b(target=targets.get("simulate_fig2b"), **kw))
    results.extend(bench_placement_rows((10, 100) if quick else (10, 100, 1000), progress))
    return results


def bench_placement_rows(sizes: Sequence[int], progress: bool = True) -> list[BenchResult]:
    """Station placement time against agent count (one NLP vs a loop of 1-D NLPs).

    Wraps `cbopt.placement.bench_placement` (cold build included, parent search,
    min_margin 0.1, separation) as `BenchResult` rows; one run per size.
    """
    import contextlib
    import io

    from .placement import bench_placement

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
        _log_result(progress, res)
        out.append(res)
    return out


def _fmt_s(seconds: float) -> str:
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
        target = "-" if r.target is None else f"{r.target:g}"
        met = "-" if r.met is None else ("yes" if r.met else "no")
        rows.append(
            f"| {r.name} | {r.n} | {_fmt_s(r.cbopt_s)} | {_fmt_s(r.baseline_s)} "
            f"({r.baseline}) | {r.ratio:.3g} | {target} | {met} |"
        )
    return "\n".join(rows)
