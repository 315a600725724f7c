"""RHS benchmarks: cbopt's symbolic model against a numpy RHS.

Every benchmark names its baseline, checks that cbopt and the baseline agree
numerically *before* timing anything (a `BenchmarkError` otherwise), then times
the two alternately (ABBA order) over several repeats and reports medians, the
min/max spread and the ratio ``baseline_s / cbopt_s`` (> 1: cbopt is faster).
This module also holds the baseline, `numpy_rhs`, which the simulation and
batch benchmarks (`cbopt.bench.simulation`, `cbopt.bench.batch`) hand to
``scipy.integrate.solve_ivp``.

Benchmarks
----------
``model_build_rhs``
    Build the full model fresh (``CBModel(GraphStructure.of(graph)).dynamics``,
    bypassing the `cbopt.models.model_for` cache) plus one RHS evaluation,
    against one evaluation of `numpy_rhs` (whose "build" is nothing), on a
    cycle of n agents with random alphas.
``rhs_eval``
    Steady-state cost of one RHS evaluation of `cbopt.rhs.fast_dynamics`,
    called the way its integrator calls it (zero-copy buffers into numpy
    memory), against `numpy_rhs`; the note gives the rate
    in agent-evaluations per second.

Everything runs single-threaded: numpy's elementwise ufuncs do not use BLAS, so
``OPENBLAS_NUM_THREADS=1`` changes nothing here, and CasADi's virtual machine
uses one core. Both run as part of `cbopt.bench.simulation.suite`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

import casadi as ca
import numpy as np

from ..graph import PursuitGraph, cycle
from ..initial import random_state
from ..models import CBModel, GraphStructure, model_for
from ..rhs import fast_dynamics, hoisted_parameters
from ..system import CBSystem, cb_system
from .core import BenchmarkError, BenchResult, fmt_s, log_result, summarise, time_alternating

__all__ = [
    "RHS",
    "bench_model_build",
    "bench_rhs_eval",
    "numpy_rhs",
]

RHS = Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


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
        Agreement required between the two RHS values (relative to max ``|xdot|``).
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
        t_cb, t_base = time_alternating([run_cbopt, run_base], repeats)
        build, first = np.median(np.asarray(split), axis=0)
        note = (
            f"cbopt = build {fmt_s(build)} + first eval {fmt_s(first)}; RHS agree to {err:.1e} rel"
        )
        res = summarise("model_build_rhs", "numpy RHS, 1 eval", n, t_cb, t_base, target, note)
        log_result(progress, res)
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
    times are per evaluation. cbopt is `cbopt.rhs.fast_dynamics` called the way
    its integrator calls it (zero-copy buffers); the note also gives the rate
    of the plain model in CasADi's virtual machine with DM in and out.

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
        f, how = fast_dynamics(GraphStructure.of(graph))
        q = hoisted_parameters(alpha, mu)
        k = calls if calls is not None else max(5, 200_000 // n)
        out = np.empty(3 * n)
        buf, trigger = f.buffer()  # how CVODES calls it: no conversion
        buf.set_arg(0, memoryview(x))
        buf.set_arg(1, memoryview(q))
        buf.set_res(0, memoryview(out))
        trigger()
        err = _check_rhs(f"rhs_eval n={n}", out, baseline_rhs(x, alpha, mu, targets), rtol)

        def run_cbopt(trigger=trigger, k=k) -> None:
            for _ in range(k):
                trigger()

        def run_base(x=x, alpha=alpha, mu=mu, targets=targets, k=k) -> None:
            for _ in range(k):
                baseline_rhs(x, alpha, mu, targets)

        vm = model_for(graph).dynamics
        x_dm, p_dm = ca.DM(x), ca.DM(system.p)

        def run_vm(vm=vm, x_dm=x_dm, p_dm=p_dm, k=k) -> None:
            for _ in range(k):
                vm(x_dm, p_dm)

        t_cb, t_base, t_vm = time_alternating([run_cbopt, run_base, run_vm], repeats)
        res = summarise("rhs_eval", "numpy RHS", n, t_cb, t_base, target, "", per=k)
        rate_vm = n * k / float(np.median(t_vm))
        note = (
            f"agent-evals/s: cbopt {n / res.cbopt_s:.3g} ({how}), "
            f"CasADi VM with DM in/out {rate_vm:.3g}, numpy {n / res.baseline_s:.3g}; "
            f"{k} evals per repeat; RHS agree to {err:.1e} rel"
        )
        res = BenchResult(**{**res.as_dict(), "note": note})
        log_result(progress, res)
        results.append(res)
    return results
