"""Many simulations of one pursuit graph at once: stacked into one system.

A study that simulates thousands of small formations (say 10,000 runs of the
paper's four-agent Fig 2b graph with different bearing angles and starts) pays
CVODES's per-step overhead and a CasADi call per run. `simulate_batch` instead
stacks every case into one block-diagonal system (case c's agent i is agent
``c n + i``; each case is its own connected component), integrates it once with
the compiled right-hand side of `cbopt.rhs`, and splits the result. Cases share
the step sizes of the hardest one, which is cheap next to the per-run overhead
saved.

Collisions stay rigorous. The stacked system is integrated a chunk of output
intervals at a time, oversampled as in `cbopt.simulate.simulate`; after each
chunk every case is checked with the same one-sided bound (an arc shrinks no
faster than 2). A case whose bound does not vouch for every interval, or whose
arcs came within `GUARD_FACTOR` collision distances (where 1/rho terms would
make the whole stack stiff), leaves the stack and is finished on its own with
`simulate`, which refines and reports the collision. If a stacked call fails
outright, its cases are all finished on their own.

Work can be spread over processes (``workers``): each process stacks its own
share of the cases and owns its integrators (CasADi objects are never shared
between threads). A process pool's workers write their states straight into
one shared memory block named ``cbopt-batch-<pid>-<random>`` (pid of the
calling process; see `cbopt.shared`), unlinked as soon as the workers are
done, on errors too, and by `multiprocessing`'s resource tracker should the
calling process be killed.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ._limits import check_memory, run_bytes
from .engines import resolve
from .errors import SimulationError
from .graph import PursuitGraph
from .models import GraphStructure
from .pools import end_with_parent, process_pool
from .sampling import OUTPUT_BUDGET, arc_lengths_squared, refine_grid, subdivision, vouched
from .shared import attached, create_block, owned_view
from .simulate import (
    IntegratorMethod,
    Trajectory,
    call_integrator,
    integrator_for,
    method_from,
    simulate,
)
from .system import CBSystem
from .trajectory import BatchResult as BatchResult

__all__ = [
    "GUARD_FACTOR",
    "MAX_SUB",
    "STACK_MAX_STEPS",
    "BatchResult",
    "batch_bytes",
    "simulate_batch",
    "stacked_graph",
]

MAX_SUB = 16
"""Most sub-samples per output interval in a stacked run (closer cases leave the stack)."""
GUARD_FACTOR = 20.0
"""A case leaves the stack once an arc is within this many collision distances."""
STACK_MAX_STEPS = 5_000
"""CVODES step limit per output interval of a stacked run (at most the method's own):
a stack that needs more is split, and its cases end up finished alone."""


@dataclass(frozen=True)
class _Settings:
    """What every group and stack of one `simulate_batch` call shares."""

    method: IntegratorMethod  # per case, multistep resolved for one case's size
    collision_distance: float
    chunk: int
    max_stack: int
    engine: str = "cvodes"  # resolved: "cvodes" or "heyoka"


@dataclass(frozen=True)
class _Job:
    """One group of cases for one process."""

    system: CBSystem
    alpha: np.ndarray
    mu: np.ndarray
    x0: np.ndarray
    t: np.ndarray
    settings: _Settings


class _GroupResult(NamedTuple):
    states: np.ndarray | None  # None: written into the shared block
    status: list[str]
    end_time: np.ndarray
    runs: dict
    stacked_calls: int


def stacked_graph(graph: PursuitGraph, cases: int) -> PursuitGraph:
    """`cases` disjoint copies of `graph`; copy c's agent i has index and label ``c n + i``."""
    n = graph.n
    offsets = (np.arange(cases)[:, None] * n).reshape(-1, 1)
    targets = (np.asarray(graph.targets)[None, :] + offsets).reshape(-1)
    return PursuitGraph(tuple(range(cases * n)), tuple(int(j) for j in targets))


@functools.lru_cache(maxsize=32)
def _stacked_structure(graph: PursuitGraph, cases: int) -> GraphStructure:
    """`GraphStructure` of `stacked_graph` (built once per graph and stack size)."""
    return GraphStructure.of(stacked_graph(graph, cases))


def _as_cases(values, default, cases: int, n: int, what: str) -> np.ndarray:
    arr = np.asarray(default if values is None else values, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1 and arr.shape == (n,):
        arr = np.broadcast_to(arr, (cases, n))
    if arr.shape != (cases, n):
        raise SimulationError(f"{what} must have shape ({n},) or ({cases}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SimulationError(f"{what} contains non-finite values")
    return np.ascontiguousarray(arr)


def _initial_states(initial_states, n: int) -> np.ndarray:
    x0 = np.asarray(initial_states, dtype=float)
    if x0.ndim == 3 and x0.shape[1:] == (n, 3):
        x0 = x0.reshape(x0.shape[0], 3 * n)
    if x0.ndim != 2 or x0.shape[1] != 3 * n or x0.shape[0] < 1:
        raise SimulationError(
            f"initial_states must have shape (cases, {3 * n}) or (cases, {n}, 3), "
            f"got {np.shape(initial_states)}"
        )
    return x0


def batch_bytes(cases: int, samples: int, agents: int, max_stack: int) -> float:
    """Estimated peak memory (bytes) of `simulate_batch`: every case's states, one stack's run.

    Examples
    --------
    >>> from cbopt._limits import format_bytes
    >>> format_bytes(batch_bytes(10_000, 101, 4, 250))
    '139.4 MiB'
    """
    states = float(cases) * samples * 24 * agents
    return states + run_bytes(samples, agents * min(cases, max_stack))


def _check_batch_memory(cases: int, samples: int, agents: int, max_stack: int) -> None:
    """`TooLargeError` before any work when `batch_bytes` exceed the memory budget."""
    what = f"{cases} cases of {samples} samples of {agents} agents"
    check_memory(batch_bytes(cases, samples, agents, max_stack), what, "ask for fewer cases")


def simulate_batch(
    system: CBSystem,
    initial_states: np.ndarray,
    timepts: Sequence[float] | np.ndarray,
    *,
    alpha: Sequence | np.ndarray | None = None,
    mu: Sequence | np.ndarray | float | None = None,
    method: str | IntegratorMethod = "cvodes",
    collision_distance: float = 1e-3,
    rtol: float | None = None,
    atol: float | None = None,
    multistep: str | None = None,
    workers: int = 1,
    executor=None,
    max_stack: int = 250,
    chunk: int = 100,
    engine: str = "cvodes",
) -> BatchResult:
    """Simulate many cases of one system (paper eqs. 1, 6) as stacked systems.

    Parameters
    ----------
    system : CBSystem
        The graph (n agents) and, unless overridden per case, the bearing
        angles and gains of every case.
    initial_states : array_like, shape (C, 3n) or (C, n, 3)
        Full state of each case at ``timepts[0]`` (layout of `cbopt.models`).
    timepts : array_like, shape (K,)
        Increasing output times, real time.
    alpha, mu : array_like, shape (n,) or (C, n), optional
        Per-case bearing angles (radians) and gains instead of the system's
        (`mu` may also be one number for every agent).
    method : IntegratorMethod or "cvodes"
        As in `cbopt.simulate.simulate`, with `rtol`, `atol` and `multistep`
        as keywords for a method name (only CVODES stacks). The tolerances are
        per case: CVODES controls a weighted RMS norm over the whole stacked
        state, so a stack of C cases is integrated at ``rtol / sqrt(C)`` and
        ``atol / sqrt(C)``; then no case's error can exceed what its own run
        would allow. ``multistep="auto"`` decides for one case's size (stacking
        adds no stiffness).
    collision_distance : float
        A case ends with status ``"collision"`` when one of its arcs reaches this.
    workers : int
        Share of the cases per process: the cases are split into `workers`
        groups. With ``executor=None`` and ``workers > 1`` a process pool is
        started for the call (spawned processes: each loads CasADi, ~1 s;
        they end with this process).
    executor : object, optional
        Anything with ``submit(fn, *args)`` returning futures with ``result()``:
        a `concurrent.futures.ProcessPoolExecutor` or a Dask
        ``distributed.Client`` kept warm across calls (each worker process keeps
        its integrators cached). Never a thread pool: CasADi integrators must
        not be shared between threads. A process pool's workers write the
        states into one shared memory block (no pickling back, no copy);
        other executors return them by value.
    max_stack : int
        Most cases in one stacked system (also kept small enough that the
        oversampled output fits `cbopt.sampling.OUTPUT_BUDGET`). 250 four-agent
        cases already amortise CVODES's per-step work; larger stacks only
        move more memory (measured: 10,000 Fig 2b cases in 4.1 s with stacks
        of 250, 5.7 s with stacks of 1250, on one core).
    chunk : int
        Output intervals per stacked integrator call; after each, cases that
        came close to a collision leave the stack (see `_run_stack`).
    engine : {"cvodes", "heyoka", "auto"}
        As in `cbopt.simulate.simulate`. heyoka does not stack: it runs SIMD
        batches of cases (`cbopt.engines.heyoka.run_batch`) with exact
        collision events, and `runs` then holds a `Trajectory` from the first
        time of every case that collided or failed (`max_stack` and `chunk`
        are CVODES's).

    Returns
    -------
    BatchResult

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    >>> x0 = np.array([[0, 0, 0, 1, 0, 1.0], [0, 0, 0, 2, 0, 1.0]])
    >>> res = simulate_batch(s, x0, np.linspace(0, 5, 11))
    >>> res.status, res.states.shape
    (('collision', 'success'), (2, 11, 2, 3))
    >>> res.end_time.round(3).tolist()  # the closer start collides at t = 3.599
    [3.599, 5.0]
    """
    n = system.n
    x0 = _initial_states(initial_states, n)
    cases = x0.shape[0]
    alpha_c = _as_cases(alpha, system.alpha, cases, n, "alpha")
    mu_c = _as_cases(mu, system.mu, cases, n, "mu")
    t = np.asarray(timepts, dtype=float).reshape(-1)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise SimulationError("timepts must be at least 2 finite, strictly increasing times")
    if not all(isinstance(v, int) and v >= 1 for v in (workers, max_stack, chunk)):
        raise SimulationError("workers, max_stack and chunk must be positive integers")
    how = method_from(method, rtol=rtol, atol=atol, multistep=multistep)
    if how.name != "cvodes":
        raise SimulationError(f"simulate_batch stacks cases for CVODES only, got {how.name!r}")
    _check_cases(system.graph, x0, mu_c, collision_distance)
    how.check(mu_c.reshape(-1), t)
    _check_batch_memory(cases, t.size, n, max_stack)
    used = resolve(engine, n, how.name)
    settings = _Settings(how.for_agents(n), float(collision_distance), chunk, max_stack, used)
    groups = np.array_split(np.arange(cases), min(cases, workers))
    jobs = [_Job(system, alpha_c[g], mu_c[g], x0[g], t, settings) for g in groups]
    if executor is None and len(jobs) == 1:
        parts = [_run_group(jobs[0])]
        states = parts[0].states
    else:
        shape = (cases, len(t), n, 3)
        own = executor is None
        pool = executor or process_pool(workers)
        try:
            states, parts = _run_groups(pool, jobs, groups, shape)
        finally:
            if own:
                pool.shutdown()
    runs = {
        int(g[k]): traj for g, p in zip(groups, parts, strict=True) for k, traj in p.runs.items()
    }
    stats = {
        "cases": cases,
        "stacked_runs": sum(p.stacked_calls for p in parts),
        "rerun_cases": len(runs),
        "workers": workers,
        "method": how.name,
        "rtol": how.rtol,
        "atol": how.atol,
        "multistep": settings.method.multistep,
        "collision_distance": collision_distance,
        "engine": used,
    }
    status = tuple(s for p in parts for s in p.status)
    end_time = np.concatenate([p.end_time for p in parts])
    return BatchResult(
        system=system,
        alpha=alpha_c,
        mu=mu_c,
        time=t,
        states=states,
        status=status,
        end_time=end_time,
        runs=runs,
        stats=stats,
    )


def _check_cases(graph, x0, mu, d_c) -> None:
    """Vectorised input checks of every case (what `simulate` checks per run)."""
    if not np.all(np.isfinite(x0)):
        case = int(np.nonzero(~np.all(np.isfinite(x0), axis=1))[0][0])
        raise SimulationError(f"initial state of case {case} contains non-finite values")
    if not np.all(mu > 0):
        case, agent = (int(v[0]) for v in np.nonzero(mu <= 0))
        raise SimulationError(
            f"gain mu of agent {graph.label(agent)} in case {case} must be > 0, "
            f"got {mu[case, agent]}"
        )
    if not (math.isfinite(d_c) and d_c > 0):
        raise SimulationError("collision_distance must be finite and > 0")
    close = arc_lengths_squared(x0, graph.targets) <= d_c**2
    if close.any():
        case, arc = (int(v[0]) for v in np.nonzero(close))
        raise SimulationError(
            f"case {case}: agents {graph.label(arc)} and {graph.label(graph.targets[arc])} "
            f"start within the collision distance {d_c:g}"
        )


def _run_groups(pool, jobs, groups, shape):
    """Run the groups on `pool`; states (cases, K, n, 3) and each group's other results.

    With a local process pool the workers write their states straight into one
    shared memory block (unlinked when the run ends; the result array maps it
    until it is garbage), so 10,000 cases' 100 MB of states are neither
    pickled back nor concatenated; other executors (Dask) return them.
    """
    size = int(np.prod(shape)) * 8
    shm = create_block(size, "cbopt-batch") if isinstance(pool, ProcessPoolExecutor) else None
    if shm is None:
        parts = [f.result() for f in [pool.submit(_run_group, job) for job in jobs]]
        return np.concatenate([p.states for p in parts]), parts
    try:
        starts = [int(g[0]) for g in groups]
        out = [(shm.name, shape, start) for start in starts]
        futures = [pool.submit(_run_group, job, out=o) for job, o in zip(jobs, out, strict=True)]
        parts = [f.result() for f in futures]
    except BaseException:
        shm.close()
        raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            shm.unlink()  # the name goes now; the memory goes with the last view of it
    return owned_view(shm, shape), parts


def _run_group(job: _Job, out=None) -> _GroupResult:
    """Simulate one group of cases (in this process), stack by stack.

    `out` = (block name, shape, first case): write the states into rows
    ``first..`` of the shared block instead of returning them (the result's
    states are then None); the worker then also ends with its parent process.
    """
    if out is None:
        acc = _simulate_group(job, None)
        return _GroupResult(acc.states, acc.status, acc.end_time, acc.runs, acc.stacked_calls)
    end_with_parent()
    name, shape, first = out
    with attached(name) as shm:
        rows = np.ndarray(shape, dtype=float, buffer=shm.buf)[first : first + job.x0.shape[0]]
        acc = _simulate_group(job, rows)
        acc.states = rows = None  # drop the views before the block is closed
    return _GroupResult(None, acc.status, acc.end_time, acc.runs, acc.stacked_calls)


def _simulate_group(job: _Job, rows) -> _Accumulator:
    cases, n, s = job.x0.shape[0], job.system.n, job.settings
    acc = _Accumulator(cases, len(job.t), n, job.t, rows)
    if s.engine == "heyoka":
        from .engines.heyoka import simulate_group

        acc.status, acc.end_time, acc.runs, _ = simulate_group(
            job.system, job.alpha, job.mu, job.x0, job.t, s.method, s.collision_distance, acc.states
        )
        return acc
    cap = max(1, min(s.max_stack, OUTPUT_BUDGET // ((MAX_SUB * s.chunk + 1) * 3 * n)))
    for idx in np.array_split(np.arange(cases), math.ceil(cases / cap)):
        stack = _Job(job.system, job.alpha[idx], job.mu[idx], job.x0[idx], job.t, s)
        _run_stack(stack, idx, 0, acc)
    return acc


class _Accumulator:
    """Results of a group of cases as they arrive."""

    def __init__(self, cases: int, k: int, n: int, t: np.ndarray, states=None) -> None:
        self.states = np.empty((cases, k, n, 3)) if states is None else states
        self.status = ["success"] * cases
        self.end_time = np.full(cases, t[-1])
        self.runs: dict[int, Trajectory] = {}
        self.stacked_calls = 0

    def finish_alone(self, case: int, system: CBSystem, x: np.ndarray, k: int, job: _Job) -> None:
        """Integrate `case` alone from sample k (state x) to the end, rigorously."""
        s = job.settings
        traj = simulate(
            system, x, job.t[k:], method=s.method, collision_distance=s.collision_distance
        )
        self.runs[case] = traj
        m = len(traj.time)
        self.states[case, k : k + m] = traj.states
        self.states[case, k + m :] = traj.states[-1]
        self.status[case] = traj.status
        self.end_time[case] = traj.time[-1]


def _run_stack(job: _Job, idx: np.ndarray, k0: int, acc: _Accumulator) -> None:
    """One stacked system from sample `k0` (states ``job.x0``), `chunk` intervals at a time.

    After each chunk, a case leaves the stack and is finished alone from the
    chunk's start when its arcs came within `GUARD_FACTOR` collision
    distances, are heading there within the next chunk (linear extrapolation),
    or the one-sided bound does not vouch for every interval; its slot is
    filled with a copy of a live case (same structure, nothing is rebuilt) so
    it cannot make the stacked system stiff. A chunk whose stacked call fails
    is redone as two half stacks.
    """
    graph, t, s = job.system.graph, job.t, job.settings
    cases, n, d_c = job.x0.shape[0], graph.n, s.collision_distance
    structure = _stacked_structure(graph, cases)
    how = _stacked_method(s.method, cases)
    x, a, m = job.x0.copy(), job.alpha.copy(), job.mu.copy()
    acc.states[idx, k0] = job.x0.reshape(cases, n, 3)
    live = np.ones(cases, bool)
    k, guard = k0, GUARD_FACTOR * d_c
    while k < len(t) - 1 and live.any():
        donor = int(np.argmax(live))
        x[~live], a[~live], m[~live] = x[donor], a[donor], m[donor]
        tc = t[k : min(k + s.chunk, len(t) - 1) + 1]
        rho0 = float(np.sqrt(arc_lengths_squared(x[live], graph.targets).min()))
        sub = subdivision(tc, rho0, MAX_SUB)
        fine = refine_grid(tc, sub)
        out = _stacked_run(structure, how, a, m, x, fine)
        acc.stacked_calls += 1
        if out is None and live.sum() > 1:
            for half in np.array_split(np.nonzero(live)[0], 2):
                _run_stack(_Job(job.system, a[half], m[half], x[half], t, s), idx[half], k, acc)
            return
        ok = np.zeros(cases, bool)
        if out is not None:
            ok = _safe(out, structure, cases, fine, d_c, guard, tc[-1] - tc[0])
            good = live & ok
            out4 = out.reshape(len(fine), cases, n, 3)  # a view: no copy of the samples
            acc.states[idx[good], k + 1 : k + len(tc)] = out4[sub::sub, good].swapaxes(0, 1)
            x[good] = out4[-1, good].reshape(-1, 3 * n)
        for j in np.nonzero(live & ~ok)[0]:
            case = CBSystem(graph, tuple(map(float, a[j])), tuple(map(float, m[j])))
            acc.finish_alone(int(idx[j]), case, x[j], k, job)
            live[j] = False
        k += len(tc) - 1


def _stacked_method(method: IntegratorMethod, cases: int) -> IntegratorMethod:
    """The method of a stack of `cases`: tolerances / sqrt(cases), `STACK_MAX_STEPS`.

    CVODES bounds a weighted RMS norm over all cases: tightening by sqrt(cases)
    keeps every case at the local accuracy of its own run.
    """
    scale = math.sqrt(cases)
    return dataclasses.replace(
        method,
        rtol=method.rtol / scale,
        atol=method.atol / scale,
        max_num_steps=min(method.max_num_steps, STACK_MAX_STEPS),
    )


def _stacked_run(structure, how, alpha, mu, x0, t) -> np.ndarray | None:
    """Stacked states (K, cases 3n) on `t` (case-major rows), or None if CVODES fails."""
    grid = tuple(((t[1:] - t[0]) / (t[-1] - t[0])).tolist())
    f = integrator_for(structure, "fast", how, grid)
    a, m = alpha.reshape(-1), mu.reshape(-1)
    p = np.concatenate([np.cos(a), np.sin(a), m, [t[-1] - t[0]]])
    out = np.empty((len(t), x0.size))
    out[0] = x0.reshape(-1)
    try:
        call_integrator(f, out[0], p, len(t) - 1, out[1:])
    except RuntimeError:
        return None
    return out


def _safe(out, structure, cases: int, t: np.ndarray, d_c: float, guard: float, ahead: float):
    """Per case (stacked states `out` (K, cases 3n)) whether it may stay in the stack.

    No arc below `guard`, none heading below it within `ahead` time units at
    its final rate (linear extrapolation of the last sub-interval), every
    interval's start vouches for it (``min rho_k - 2 dt_k > d_c``) and its
    states are finite (a NaN anywhere reaches a later row's arcs, so the arcs of
    every row and the whole last row suffice).
    """
    k = out.shape[0]
    rho = np.sqrt(arc_lengths_squared(out, structure.targets)).reshape(k, cases, -1)
    rate = (rho[-1] - rho[-2]) / (t[-1] - t[-2])
    heading = np.any(rho[-1] + np.minimum(rate, 0.0) * ahead < guard, axis=1)
    low = rho.min(axis=2)  # (K, cases); NaN propagates and fails every test below
    ok = np.all(vouched(low[:-1].T ** 2, t, d_c), axis=1)
    finite = np.all(np.isfinite(out[-1].reshape(cases, -1)), axis=1)
    return ok & np.all(low > guard, axis=0) & ~heading & finite
