"""The heyoka engine: the full CB model integrated by heyoka's Taylor method.

The system is built from the one statement of the law in `cbopt._law`
(`full_dynamics` with `HeyokaOps`: numpy object arrays of heyoka expressions,
so numpy does the elementwise arithmetic and fancy indexing the gather). The
state layout is `cbopt.models`' (agent i at ``x[3i:3i+3]`` = x, y, heading).
Runtime parameters ``par = [cos alpha; sin alpha; mu; d_c^2]`` (batch: then
``alive``), so one compiled integrator serves every bearing, gain and
collision distance of a graph structure. Compact mode, except the batch
integrator of at most `FULL_CODE_AGENTS` agents (the study path): there
heyoka's straight-line code runs a case 1.8x faster (Fig 2b), for a compile
of about a second that heyoka's on-disk cache keeps; without compact mode the
compile time explodes with n (minutes at 50 agents).

Collisions are terminal events ``rho_i^2 - d_c^2`` (one per arc, direction
negative): the exact time an arc's length reaches ``d_c``. A run's outcome is
success when it reached its last time, collision when an event stopped it;
anything else (a non-finite state, the step limit) is a failure keeping only the
samples before it. In batch mode (`run_batch`, SIMD batches of
``heyoka.recommended_simd_size()`` cases) a stopping event would end the whole
batch, so the events there do not stop: their callback sets the element's
``alive`` multiplier of the right-hand side to 0, which freezes it at its
collision state (what `cbopt.batch.BatchResult` promises for later rows),
and the others run on. A batch that fails is re-run case by case.

Tolerance: heyoka has one tolerance, relative to the largest state component;
`heyoka_tol` maps CVODES's ``rtol`` to ``1e-4 rtol`` (1e-12 at the default),
which measured at least as accurate as CVODES on every collision case tried.

Integrators are built once per graph structure, tolerance and kind by a
`HeyokaCache`; `cache` gives each thread its own (a heyoka integrator must never
run in two threads at once). heyoka's own on-disk cache makes a rebuild of a
small system cost ~0.02 s.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from typing import NamedTuple

import numpy as np

from .. import _law as law
from ..models import GraphStructure
from . import import_heyoka

__all__ = [
    "CACHE_SIZE",
    "FULL_CODE_AGENTS",
    "TOL_FACTOR",
    "TOL_MIN",
    "BatchIntegrator",
    "BatchRun",
    "HeyokaCache",
    "HeyokaOps",
    "SingleRun",
    "cache",
    "cb_system",
    "heyoka_tol",
    "object_array",
    "parameters",
    "run_batch",
    "run_single",
    "simulate_group",
    "simulate_heyoka",
]

TOL_FACTOR = 1e-4
"""heyoka's tolerance is this times CVODES's ``rtol`` (see the module docstring)."""
TOL_MIN = 1e-15
CACHE_SIZE = 16
"""Integrators a `HeyokaCache` keeps (least recently used go first)."""
FULL_CODE_AGENTS = 4
"""Batch integrators of at most this many agents are compiled without compact mode."""


def heyoka_tol(rtol: float) -> float:
    """heyoka's tolerance for a run asked at CVODES tolerance `rtol`.

    Examples
    --------
    >>> heyoka_tol(1e-8)
    1e-12
    """
    return max(TOL_FACTOR * float(rtol), TOL_MIN)


class HeyokaOps:
    """The ops of `cbopt._law` on numpy object arrays of heyoka expressions."""

    def __init__(self, hy) -> None:
        self.sin = np.frompyfunc(hy.sin, 1, 1)
        self.cos = np.frompyfunc(hy.cos, 1, 1)
        self.sqrt = np.frompyfunc(hy.sqrt, 1, 1)
        self.atan2 = np.frompyfunc(hy.atan2, 2, 1)

    @staticmethod
    def take(v: np.ndarray, idx) -> np.ndarray:
        """``v[idx]``."""
        return v[np.asarray(idx, dtype=np.intp)]


def object_array(values) -> np.ndarray:
    values = list(values)
    out = np.empty(len(values), dtype=object)
    out[:] = list(values)
    return out


def cb_system(hy, structure: GraphStructure, *, alive: bool = False):
    """heyoka ODE ``[(var, rhs), ...]`` of the full model and its collision expressions.

    Returns
    -------
    list of (expression, expression)
        The system; with `alive`, every right-hand side is multiplied by
        ``par[3n + 1]``.
    list of expression
        ``rho_i^2 - d_c^2`` of every arc i (``d_c^2 = par[3n]``).
    """
    n, targets = structure.n, structure.targets
    names = [f"{c}{i}" for i in range(n) for c in ("x", "y", "p")]
    made = hy.make_vars(*names)
    flat = object_array(made if isinstance(made, list | tuple) else [made])
    px, py, phi = flat[0::3], flat[1::3], flat[2::3]
    q = object_array(hy.par[k] for k in range(3 * n))
    ops = HeyokaOps(hy)
    hx, hy_, u, _ = law.full_dynamics(ops, px, py, phi, q[:n], q[n : 2 * n], q[2 * n :], targets)
    rhs = np.empty(3 * n, dtype=object)
    rhs[0::3], rhs[1::3], rhs[2::3] = hx, hy_, u
    if alive:
        rhs = rhs * hy.par[3 * n + 1]
    dx, dy = law.arc_vectors(ops, px, py, targets)
    events = (dx * dx + dy * dy - hy.par[3 * n]).tolist()
    return list(zip(flat.tolist(), rhs.tolist(), strict=True)), events


def parameters(alpha: np.ndarray, mu: np.ndarray, d_c: float) -> np.ndarray:
    """``[cos alpha; sin alpha; mu; d_c^2]`` per case: (n,) -> (3n + 1,), (C, n) -> (C, 3n + 1)."""
    alpha, mu = np.asarray(alpha, dtype=float), np.asarray(mu, dtype=float)
    d2 = np.full((*alpha.shape[:-1], 1), float(d_c) ** 2)
    return np.concatenate([np.cos(alpha), np.sin(alpha), mu, d2], axis=-1)


class _Freezer:
    """Batch event callback: freeze element ``bidx`` at its collision, log (element, arc, t).

    heyoka deep-copies callbacks into the integrator; `__deepcopy__` returns the
    object itself so that the integrator's copy writes into this log.
    """

    def __init__(self, arc: int, alive_row: int, log: list) -> None:
        self.arc, self.alive_row, self.log = arc, alive_row, log

    def __deepcopy__(self, memo):
        return self

    def __call__(self, ta, d_sgn, bidx: int) -> bool:
        ta.pars[self.alive_row, bidx] = 0.0
        self.log.append((int(bidx), self.arc, float(ta.time[bidx])))
        return True


class BatchIntegrator(NamedTuple):
    """A `taylor_adaptive_batch` and the collision log its callbacks fill."""

    ta: object
    log: list


class HeyokaCache:
    """Built heyoka integrators of one thread, per (structure, tolerance, kind)."""

    def __init__(self) -> None:
        self._hy = None
        self._built: OrderedDict = OrderedDict()

    @property
    def hy(self):
        """The heyoka module (imported on first use)."""
        if self._hy is None:
            self._hy = import_heyoka()
        return self._hy

    def _get(self, key, build):
        if key in self._built:
            self._built.move_to_end(key)
            return self._built[key]
        value = self._built[key] = build()
        while len(self._built) > CACHE_SIZE:
            self._built.popitem(last=False)
        return value

    def scalar(self, structure: GraphStructure, tol: float):
        """A `taylor_adaptive` with stopping collision events."""
        return self._get(("scalar", structure, tol), lambda: self._scalar(structure, tol))

    def batch(self, structure: GraphStructure, tol: float) -> BatchIntegrator:
        """A `taylor_adaptive_batch` (SIMD size) with freezing collision events."""
        return self._get(("batch", structure, tol), lambda: self._batch(structure, tol))

    def continuation(self, structure: GraphStructure, tol: float):
        """A `taylor_adaptive_batch` of `similarity_system` (`cbopt.engines._heyoka_shape`)."""
        return self._get(("similarity", structure, tol), lambda: self._similar(structure, tol))

    def _similar(self, structure: GraphStructure, tol: float):
        from ._heyoka_shape import similarity_system

        hy = self.hy
        size = int(hy.recommended_simd_size())
        sys_ = similarity_system(hy, structure)
        state = np.zeros((len(sys_), size))
        state[: 2 * structure.free.size : 2] = 2.0  # placeholder: free agents off the reference
        return hy.taylor_adaptive_batch(
            sys_, state, pars=np.zeros((2 * structure.n, size)), tol=tol, compact_mode=True
        )

    def _scalar(self, structure: GraphStructure, tol: float):
        hy, n = self.hy, structure.n
        sys_, events = cb_system(hy, structure)
        neg = hy.event_direction.negative
        return hy.taylor_adaptive(
            sys_,
            _placeholder(n, 1)[:, 0],
            pars=np.zeros(3 * n + 1),
            tol=tol,
            compact_mode=True,
            t_events=[hy.t_event(e, direction=neg) for e in events],
        )

    def _batch(self, structure: GraphStructure, tol: float) -> BatchIntegrator:
        hy, n = self.hy, structure.n
        size = int(hy.recommended_simd_size())
        sys_, events = cb_system(hy, structure, alive=True)
        log: list = []
        neg = hy.event_direction.negative
        t_events = [
            hy.t_event_batch(e, callback=_Freezer(i, 3 * n + 1, log), direction=neg)
            for i, e in enumerate(events)
        ]
        ta = hy.taylor_adaptive_batch(
            sys_,
            _placeholder(n, size),
            pars=np.zeros((3 * n + 2, size)),
            tol=tol,
            compact_mode=n > FULL_CODE_AGENTS,
            t_events=t_events,
        )
        return BatchIntegrator(ta, log)


def _placeholder(n: int, size: int) -> np.ndarray:
    """A state (3n, size) with distinct positions (the integrator's first state)."""
    state = np.zeros((3 * n, size))
    state[0::3] = np.arange(n)[:, None]
    return state


_LOCAL = threading.local()


def cache() -> HeyokaCache:
    """This thread's `HeyokaCache` (integrators are never shared between threads)."""
    if not hasattr(_LOCAL, "cache"):
        _LOCAL.cache = HeyokaCache()
    return _LOCAL.cache


class SingleRun(NamedTuple):
    """How one heyoka run ended.

    time (K',), states (K', 3n): the samples reached (ending at the collision
    time when ``arc`` is set); ``failure`` is None or the reason.
    """

    time: np.ndarray
    states: np.ndarray
    arc: int | None
    failure: str | None
    steps: int


def run_single(
    structure: GraphStructure,
    alpha: np.ndarray,
    mu: np.ndarray,
    x0: np.ndarray,
    t: np.ndarray,
    *,
    tol: float,
    d_c: float,
    max_steps: int,
) -> SingleRun:
    """Integrate one case on the grid `t`, stopping at the first collision."""
    c = cache()
    hy, ta = c.hy, c.scalar(structure, tol)
    ta.time = float(t[0])
    ta.state[:] = x0
    ta.pars[:] = parameters(alpha, mu, d_c)
    ta.reset_cooldowns()
    outcome, _, _, steps, _, rows = ta.propagate_grid(
        np.ascontiguousarray(t, dtype=float), max_steps=max_steps
    )
    rows = np.asarray(rows, dtype=float).reshape(-1, x0.size)
    code = int(outcome)
    if outcome == hy.taylor_outcome.time_limit and len(rows) == len(t):
        arc, failure = None, None
    elif -(2**32) < code < 0:  # stopping terminal event i reports -i - 1
        arc, failure = -code - 1, None
    else:
        arc, failure = None, f"heyoka stopped ({outcome}) near t = {float(ta.time):.6g}"
    k = len(rows)
    time, states = np.asarray(t[:k], dtype=float), rows
    if arc is not None and np.all(np.isfinite(ta.state)):
        time = np.append(time, float(ta.time))
        states = np.vstack([rows, np.asarray(ta.state)[None, :]])
    good = np.all(np.isfinite(states), axis=1)
    if not good.all():  # never hand out a non-finite sample
        k = int(np.argmin(good))
        time, states, arc = time[:k], states[:k], None
        failure = failure or f"non-finite state near t = {float(time[-1]):.6g}"
    return SingleRun(time, states, arc, failure, int(steps))


class BatchRun(NamedTuple):
    """The cases of `run_batch`: states (C, K, 3n); per case status, end time, arc."""

    states: np.ndarray
    status: list[str]
    end_time: np.ndarray
    arc: np.ndarray
    failed_batches: int
    messages: dict


def run_batch(
    structure: GraphStructure,
    alpha: np.ndarray,
    mu: np.ndarray,
    x0: np.ndarray,
    t: np.ndarray,
    *,
    tol: float,
    d_c: float,
    max_steps: int,
    out: np.ndarray | None = None,
) -> BatchRun:
    """Integrate cases ``x0`` (C, 3n) with ``alpha``, ``mu`` (C, n) on the grid `t`.

    SIMD batches of the integrator's batch size (the last one padded with
    copies of the last case). A collided case's later rows repeat its
    collision state. A batch in which heyoka stops otherwise is re-run case by
    case through `run_single` (a failed case keeps its last good state).
    """
    bi = cache().batch(structure, tol)
    ta, log = bi.ta, bi.log
    b = ta.batch_size
    cases, m, k = x0.shape[0], x0.shape[1], len(t)
    states = np.empty((cases, k, m)) if out is None else out
    status, end, arc = ["success"] * cases, np.full(cases, float(t[-1])), np.full(cases, -1)
    grid = np.ascontiguousarray(np.repeat(np.asarray(t, dtype=float), b).reshape(k, b))
    pars = parameters(alpha, mu, d_c)
    time_limit = cache().hy.taylor_outcome.time_limit
    failed, messages = 0, {}
    for start in range(0, cases, b):
        idx = np.minimum(np.arange(start, start + b), cases - 1)
        cnt = min(b, cases - start)
        ta.set_time(np.full(b, float(t[0])))
        ta.state[:] = x0[idx].T
        ta.pars[:-1] = pars[idx].T
        ta.pars[-1] = 1.0
        ta.reset_cooldowns()
        log.clear()
        ys = ta.propagate_grid(grid, max_steps=max_steps)[-1]  # (K, 3n, b)
        done = all(r[0] == time_limit for r in ta.propagate_res)
        if done and np.all(np.isfinite(ys[-1])):
            states[start : start + cnt] = np.moveaxis(ys[:, :, :cnt], 2, 0)
            for e, i, tc in log:
                if e < cnt and arc[start + e] < 0:
                    status[start + e], end[start + e], arc[start + e] = "collision", tc, i
            continue
        failed += 1
        for c in range(start, start + cnt):
            messages[c] = _single_into(
                structure,
                alpha[c],
                mu[c],
                x0[c],
                t,
                c,
                states,
                status,
                end,
                arc,
                tol=tol,
                d_c=d_c,
                max_steps=max_steps,
            )
    return BatchRun(states, status, end, arc, failed, messages)


def _single_into(structure, alpha, mu, x0, t, c, states, status, end, arc, **kw) -> str | None:
    """`run_single` of case c, written into the batch's arrays (later rows repeat the end).

    Returns the failure message, if any.
    """
    r = run_single(structure, alpha, mu, x0, t, **kw)
    k = len(r.time) - (r.arc is not None)  # grid rows reached
    states[c, :k] = r.states[:k]
    states[c, k:] = r.states[-1]
    end[c] = r.time[-1]
    if r.arc is not None:
        status[c], arc[c] = "collision", r.arc
    elif r.failure:
        status[c] = "failed"
    return r.failure


def simulate_heyoka(system, x0: np.ndarray, t: np.ndarray, how, d_c: float):
    """`cbopt.simulate.simulate` of checked inputs with this engine: a `Trajectory`."""
    from .._run_result import make_trajectory

    tol = heyoka_tol(how.rtol)
    structure = GraphStructure.of(system.graph)
    r = run_single(
        structure,
        np.asarray(system.alpha, dtype=float),
        np.asarray(system.mu, dtype=float),
        x0,
        t,
        tol=tol,
        d_c=d_c,
        max_steps=int(how.max_num_steps) * (len(t) - 1),
    )
    stats = {
        "collision_distance": d_c,
        "method": how.name,
        "rtol": how.rtol,
        "atol": how.atol,
        "engine": "heyoka",
        "tol": tol,
        "steps": r.steps,
    }
    return make_trajectory(system, r.time, r.states, r.arc, r.failure, d_c, stats)


def simulate_group(system, alpha, mu, x0, t, how, d_c: float, out: np.ndarray):
    """Cases of one `cbopt.batch.simulate_batch` group with this engine.

    Writes the states into `out` (C, K, n, 3) and returns ``(status, end_time,
    runs, failed_batches)``; `runs` holds a `Trajectory` from ``t[0]`` of every
    case that collided or failed (its collision details or failure message).
    """
    from .._run_result import make_trajectory
    from ..system import CBSystem

    cases, k = x0.shape[0], len(t)
    tol = heyoka_tol(how.rtol)
    flat = out.reshape(cases, k, -1)
    r = run_batch(
        GraphStructure.of(system.graph),
        alpha,
        mu,
        x0,
        t,
        tol=tol,
        d_c=d_c,
        max_steps=int(how.max_num_steps) * (k - 1),
        out=flat,
    )
    stats = {"collision_distance": d_c, "method": how.name, "engine": "heyoka", "tol": tol}
    runs = {}
    for c in np.nonzero(np.asarray(r.status) != "success")[0]:
        c = int(c)
        end = float(r.end_time[c])
        if r.status[c] == "collision":
            m = int(np.searchsorted(t, end, side="left"))
            time, states = np.append(t[:m], end), np.vstack([flat[c, :m], flat[c, -1:]])
            arc, failure = int(r.arc[c]), None
        else:
            m = max(1, int(np.searchsorted(t, end, side="right")))
            time, states, arc = t[:m], flat[c, :m], None
            failure = r.messages.get(c) or f"heyoka failed near t = {end:.6g}"
        case = CBSystem(system.graph, tuple(map(float, alpha[c])), tuple(map(float, mu[c])))
        runs[c] = make_trajectory(case, time, states, arc, failure, d_c, stats)
    return r.status, r.end_time, runs, r.failed_batches
