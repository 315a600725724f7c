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
import functools
import math
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np

from .errors import SimulationError
from .graph import PursuitGraph
from .models import GraphStructure
from .pools import end_with_parent, process_pool
from .sampling import OUTPUT_BUDGET, arc_lengths_squared, refine_grid, subdivision, vouched
from .shared import attached, create_block, owned_view
from .simulate import (
    MULTISTEP,
    IntegratorMethod,
    Trajectory,
    call_integrator,
    integrator_for,
    multistep_for,
    simulate,
)
from .system import CBSystem

MAX_SUB = 16
"""Most sub-samples per output interval in a stacked run (closer cases leave the stack)."""
GUARD_FACTOR = 20.0
"""A case leaves the stack once an arc is within this many collision distances."""


@dataclass(frozen=True)
class BatchResult:
    """The runs of `simulate_batch` (arrays are read-only).

    Attributes
    ----------
    graph : PursuitGraph
        The graph every case shares.
    time : ndarray, shape (K,)
        Output times (real time).
    states : ndarray, shape (C, K, n, 3)
        Position x, position y and heading (radians, unwrapped) of every agent
        of every case; after a case's collision its rows repeat the state at the
        collision (see `end_time`).
    status : tuple of str
        Per case: ``"success"``, ``"collision"`` or ``"failed"``.
    end_time : ndarray, shape (C,)
        Time each case ended (``time[-1]`` unless it collided or failed).
    runs : dict
        Case index -> `Trajectory` for the cases finished on their own (they came
        close to a collision), from the time they left the stack, with the
        collision details.
    stats : dict
        Stacked runs, cases re-run, integrator settings, workers.
    """

    graph: PursuitGraph
    time: np.ndarray
    states: np.ndarray
    status: tuple[str, ...]
    end_time: np.ndarray
    runs: dict = field(default_factory=dict)
    stats: dict = field(default_factory=dict)

    @property
    def final_states(self) -> np.ndarray:
        """States at each case's end, shape (C, n, 3)."""
        return self.states[:, -1]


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


def _as_cases(values, cases: int, n: int, what: str) -> np.ndarray:
    arr = np.asarray(values, dtype=float)
    if arr.ndim == 1 and arr.shape == (n,):
        arr = np.broadcast_to(arr, (cases, n))
    if arr.shape != (cases, n):
        raise SimulationError(f"{what} must have shape ({n},) or ({cases}, {n}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise SimulationError(f"{what} contains non-finite values")
    return np.ascontiguousarray(arr)


def simulate_batch(
    graph: PursuitGraph,
    alpha: Sequence | np.ndarray,
    initial_states: np.ndarray,
    timepts: Sequence[float] | np.ndarray,
    *,
    mu: Sequence | np.ndarray | float = 1.0,
    rtol: float = 1e-8,
    atol: float = 1e-10,
    collision_distance: float = 1e-3,
    multistep: str = "auto",
    workers: int = 1,
    executor=None,
    max_stack: int = 250,
    chunk: int = 100,
) -> BatchResult:
    """Simulate many cases of one graph (paper eqs. 1, 6) as stacked systems.

    Parameters
    ----------
    graph : PursuitGraph
        The graph of every case (n agents).
    alpha : array_like, shape (n,) or (C, n)
        Bearing angles (radians) per agent, shared or per case.
    initial_states : array_like, shape (C, 3n) or (C, n, 3)
        Full state of each case at ``timepts[0]`` (layout of `cbopt.models`).
    timepts : array_like, shape (K,)
        Increasing output times, real time.
    mu : float or array_like, shape (n,) or (C, n)
        Gains.
    rtol, atol : float
        Tolerances per case, as in `simulate`. CVODES controls a weighted RMS
        norm over the whole stacked state, so a stack of C cases is integrated
        at ``rtol / sqrt(C)`` and ``atol / sqrt(C)``: then no case's error can
        exceed what its own run would allow.
    collision_distance : float
        A case ends with status ``"collision"`` when one of its arcs reaches this.
    multistep : {"auto", "adams", "bdf"}
        CVODES method family (``"auto"``: as `simulate` decides for one case's
        size, since stacking adds no stiffness).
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

    Returns
    -------
    BatchResult

    Examples
    --------
    >>> from cbopt.graph import PursuitGraph
    >>> g = PursuitGraph((1, 2), (1, 0))
    >>> x0 = np.array([[0, 0, 0, 1, 0, 1.0], [0, 0, 0, 2, 0, 1.0]])
    >>> res = simulate_batch(g, [1.0, 2.0], x0, np.linspace(0, 5, 11))
    >>> res.status, res.states.shape
    (('collision', 'success'), (2, 11, 2, 3))
    >>> res.end_time.round(3).tolist()  # the closer start collides at t = 3.599
    [3.599, 5.0]
    """
    n = graph.n
    x0 = np.asarray(initial_states, dtype=float)
    if x0.ndim == 3 and x0.shape[1:] == (n, 3):
        x0 = x0.reshape(x0.shape[0], 3 * n)
    if x0.ndim != 2 or x0.shape[1] != 3 * n or x0.shape[0] < 1:
        raise SimulationError(
            f"initial_states must have shape (cases, {3 * n}) or (cases, {n}, 3), "
            f"got {np.shape(initial_states)}"
        )
    cases = x0.shape[0]
    alpha_c = _as_cases(alpha, cases, n, "alpha")
    mu_c = _as_cases(np.full(n, float(mu)) if np.ndim(mu) == 0 else mu, cases, n, "mu")
    t = np.asarray(timepts, dtype=float).reshape(-1)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise SimulationError("timepts must be at least 2 finite, strictly increasing times")
    if multistep not in MULTISTEP:
        raise SimulationError(
            f"unknown multistep {multistep!r}; choose one of {', '.join(MULTISTEP)}"
        )
    if not all(isinstance(v, int) and v >= 1 for v in (workers, max_stack, chunk)):
        raise SimulationError("workers, max_stack and chunk must be positive integers")
    _check_cases(graph, x0, mu_c, rtol, atol, collision_distance)
    settings = (
        float(rtol),
        float(atol),
        float(collision_distance),
        multistep,
        int(chunk),
        int(max_stack),
    )
    groups = np.array_split(np.arange(cases), min(cases, workers))
    jobs = [(graph, alpha_c[g], mu_c[g], x0[g], t, settings) for g in groups]
    if executor is None and len(jobs) == 1:
        parts = [_run_group(*jobs[0])]
        states = parts[0][0]
    else:
        shape = (cases, len(t), n, 3)
        own = executor is None
        pool = executor or process_pool(workers)
        try:
            states, parts = _run_groups(pool, jobs, groups, shape)
        finally:
            if own:
                pool.shutdown()
    status = tuple(s for p in parts for s in p[1])
    end_time = np.concatenate([p[2] for p in parts])
    runs, stacked = {}, 0
    for g, p in zip(groups, parts, strict=True):
        runs.update({int(g[k]): traj for k, traj in p[3].items()})
        stacked += p[4]
    for a in (states, end_time):
        a.setflags(write=False)
    stats = {
        "cases": cases,
        "stacked_runs": stacked,
        "rerun_cases": len(runs),
        "workers": workers,
        "rtol": rtol,
        "atol": atol,
        "collision_distance": collision_distance,
    }
    t.setflags(write=False)
    return BatchResult(graph, t, states, status, end_time, runs, stats)


def _check_cases(graph, x0, mu, rtol, atol, d_c) -> None:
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
    if not (rtol > 0 and atol > 0 and math.isfinite(d_c) and d_c > 0):
        raise SimulationError("rtol, atol and collision_distance must be finite and > 0")
    close = arc_lengths_squared(x0, graph.targets) <= d_c**2
    if close.any():
        case, arc = (int(v[0]) for v in np.nonzero(close))
        raise SimulationError(
            f"case {case}: agents {graph.label(arc)} and {graph.label(graph.targets[arc])} "
            f"start within the collision distance {d_c:g}"
        )


def _system(graph: PursuitGraph, alpha: np.ndarray, mu: np.ndarray) -> CBSystem:
    return CBSystem(graph, tuple(float(a) for a in alpha), tuple(float(m) for m in mu))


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
        parts = [f.result() for f in [pool.submit(_run_group, *job) for job in jobs]]
        return np.concatenate([p[0] for p in parts]), parts
    try:
        starts = [int(g[0]) for g in groups]
        out = [(shm.name, shape, start) for start in starts]
        futures = [pool.submit(_run_group, *job, out=o) for job, o in zip(jobs, out, strict=True)]
        parts = [f.result() for f in futures]
    except BaseException:
        shm.close()
        raise
    finally:
        with contextlib.suppress(FileNotFoundError):
            shm.unlink()  # the name goes now; the memory goes with the last view of it
    return owned_view(shm, shape), parts


def _run_group(graph, alpha, mu, x0, t, settings, out=None):
    """Simulate one group of cases (in this process), stack by stack.

    `out` = (block name, shape, first case): write the states into rows
    ``first..`` of the shared block instead of returning them (the first result
    is then None); the worker then also ends with its parent process.
    """
    if out is None:
        acc = _simulate_group(graph, alpha, mu, x0, t, settings, None)
        return acc.states, acc.status, acc.end_time, acc.runs, acc.stacked_calls
    end_with_parent()
    name, shape, first = out
    with attached(name) as shm:
        rows = np.ndarray(shape, dtype=float, buffer=shm.buf)[first : first + x0.shape[0]]
        acc = _simulate_group(graph, alpha, mu, x0, t, settings, rows)
        acc.states = rows = None  # drop the views before the block is closed
    return None, acc.status, acc.end_time, acc.runs, acc.stacked_calls


def _simulate_group(graph, alpha, mu, x0, t, settings, rows) -> _Accumulator:
    chunk, max_stack = settings[-2:]
    cases, n = x0.shape[0], graph.n
    acc = _Accumulator(cases, len(t), n, t, rows)
    cap = max(1, min(max_stack, OUTPUT_BUDGET // ((MAX_SUB * chunk + 1) * 3 * n)))
    for idx in np.array_split(np.arange(cases), math.ceil(cases / cap)):
        _run_stack(graph, alpha[idx], mu[idx], x0[idx], t, idx, 0, acc, settings)
    return acc


class _Accumulator:
    """Results of a group of cases as they arrive."""

    def __init__(self, cases: int, k: int, n: int, t: np.ndarray, states=None) -> None:
        self.states = np.empty((cases, k, n, 3)) if states is None else states
        self.status = ["success"] * cases
        self.end_time = np.full(cases, t[-1])
        self.runs: dict[int, Trajectory] = {}
        self.stacked_calls = 0

    def finish_alone(self, case: int, system: CBSystem, x: np.ndarray, t, k: int, opts) -> None:
        """Integrate `case` alone from sample k (state x) to the end, rigorously."""
        traj = simulate(system, x, t[k:], **opts)
        self.runs[case] = traj
        m = len(traj.time)
        self.states[case, k : k + m] = traj.states
        self.states[case, k + m :] = traj.states[-1]
        self.status[case] = traj.status
        self.end_time[case] = traj.time[-1]


def _run_stack(graph, alpha, mu, x0, t, idx, k0, acc: _Accumulator, settings) -> None:
    """One stacked system from sample `k0` (states `x0`), `chunk` intervals at a time.

    After each chunk, a case leaves the stack and is finished alone from the
    chunk's start when its arcs came within `GUARD_FACTOR` collision
    distances, are heading there within the next chunk (linear extrapolation),
    or the one-sided bound does not vouch for every interval; its slot is
    filled with a copy of a live case (same structure, nothing is rebuilt) so
    it cannot make the stacked system stiff. A chunk whose stacked call fails
    is redone as two half stacks.
    """
    rtol, atol, d_c, multistep, chunk, _ = settings
    cases, n = x0.shape[0], graph.n
    structure = _stacked_structure(graph, cases)
    family = multistep_for(n, multistep)
    # CVODES bounds a weighted RMS norm over all cases: tighten by sqrt(cases) so
    # that every case keeps the local accuracy of its own run at (rtol, atol)
    scale = math.sqrt(cases)
    how = IntegratorMethod("cvodes", rtol / scale, atol / scale, 5_000, 20, family)
    opts = {"rtol": rtol, "atol": atol, "collision_distance": d_c, "multistep": multistep}
    x, a, m = x0.copy(), alpha.copy(), mu.copy()
    acc.states[idx, k0] = x0.reshape(cases, n, 3)
    live = np.ones(cases, bool)
    k, guard = k0, GUARD_FACTOR * d_c
    while k < len(t) - 1 and live.any():
        donor = int(np.argmax(live))
        x[~live], a[~live], m[~live] = x[donor], a[donor], m[donor]
        tc = t[k : min(k + chunk, len(t) - 1) + 1]
        rho0 = float(np.sqrt(arc_lengths_squared(x[live], graph.targets).min()))
        sub = subdivision(tc, rho0, MAX_SUB)
        fine = refine_grid(tc, sub)
        out = _stacked_run(structure, how, a, m, x, fine)
        acc.stacked_calls += 1
        if out is None and live.sum() > 1:
            alive = np.nonzero(live)[0]
            for half in np.array_split(alive, 2):
                _run_stack(graph, a[half], m[half], x[half], t, idx[half], k, acc, settings)
            return
        ok = np.zeros(cases, bool)
        if out is not None:
            ok = _safe(out, structure, cases, fine, d_c, guard, tc[-1] - tc[0])
            good = live & ok
            out4 = out.reshape(len(fine), cases, n, 3)  # a view: no copy of the samples
            acc.states[idx[good], k + 1 : k + len(tc)] = out4[sub::sub, good].swapaxes(0, 1)
            x[good] = out4[-1, good].reshape(-1, 3 * n)
        for j in np.nonzero(live & ~ok)[0]:
            acc.finish_alone(int(idx[j]), _system(graph, a[j], m[j]), x[j], t, k, opts)
            live[j] = False
        k += len(tc) - 1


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
