"""`classify` of many runs of one graph at once (private module).

`classify_many` gives each run the outcome `cbopt.classify.classify` gives
it, with the expensive part done for many runs per call: the first
continuation in rescaled time of every run that reaches the CB manifold runs
`classify`'s own CVODES integrator mapped over `STACK` runs (each run is still
its own solve, so its result does not depend on the runs it is evaluated
with), and the shape features and collision tests of the continuation's
20,000-odd samples come from compiled kernels of the one statement of the law
instead of numpy temporaries.

Whatever this pass cannot settle exactly as `classify` would, it hands to
`classify` itself, case by case: runs that end before the continuation
(collisions, runs off the manifold), runs whose continuation comes near a
collision or fails, runs that need a longer horizon, and all runs of a call
that fails.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import casadi as ca
import numpy as np

from . import _law as law
from ._integrators import call_integrator, integrator_for
from ._law import CASADI
from ._shape_numeric import similarity_features
from ._tau_run import CHUNKS, Continuation, Run
from .classify import (
    CONTINUATION_METHOD,
    Outcome,
    before_continuation,
    classify,
    decide,
    final_shape,
)
from .compiled import compiled
from .models import GraphStructure
from .trajectory import Trajectory

STACK = 32
"""Runs per stacked continuation."""
BLOCK = 2048
"""Samples per call of the compiled feature kernels."""


@functools.lru_cache(maxsize=16)
def feature_kernels(structure: GraphStructure) -> tuple[ca.Function, ca.Function] | None:
    """Compiled per-sample shape features and collision tests, BLOCK samples per call.

    Inputs: ``Y[2 nf + C, BLOCK]`` (one continuation state ``[vec(w); lambda]``
    per column: the free similarity coordinates in the layout of
    `cbopt._shape_numeric.similarity_features`, then the log reference
    lengths), and shared by the block ``alpha[n]`` and ``ln d_c``. The first
    kernel returns per column the tests and ``[cos theta; sin theta;
    rho_tilde]``, the second only the tests (from the arc lengths alone)
    ``[min_i (ln rho_tilde_i + lambda_c(i)) - ln d_c; min_i rho_tilde_i;
    sum of every rho_tilde and lambda]`` (the sum is NaN or infinite where a
    value is: C's ``fmin`` skips NaN). The values are those of
    `cbopt._law.similarity_shape`, the one statement of the law. None without
    a compiler.
    """
    n, nf, nc = structure.n, structure.free.size, structure.n_components
    y = ca.SX.sym("y", 2 * nf + nc)
    w, lam = y[: 2 * nf], y[2 * nf :]
    alpha, log_dc = ca.SX.sym("alpha", n), ca.SX.sym("log_dc")
    wx, wy = ca.SX.zeros(n), ca.SX.zeros(n)
    for r in structure.references:
        wx[structure.targets[r]] = 1.0
    for j, i in enumerate(structure.free):
        wx[int(i)], wy[int(i)] = w[2 * j], w[2 * j + 1]
    sin_t, cos_t, r, _, _ = law.similarity_shape(
        CASADI, wx, wy, ca.cos(alpha), ca.sin(alpha), structure.targets
    )
    lam_arc = CASADI.take(lam, structure.component)
    tests = ca.vertcat(ca.mmin(ca.log(r) + lam_arc) - log_dc, ca.mmin(r), ca.sum1(r) + ca.sum1(lam))
    args, shared = [y, alpha, log_dc], [False, True, True]
    full = ca.Function("cb_sim_features", args, [tests, ca.vertcat(cos_t, sin_t, r)])
    only = ca.Function("cb_sim_tests", args, [tests])
    kernels = (
        compiled(full.map(BLOCK, shared, [False, False]), derivatives=False),
        compiled(only.map(BLOCK, shared, [False]), derivatives=False),
    )
    return None if None in kernels else kernels


def _run_kernel(f: ca.Function, y, alpha, log_dc: float, *outs) -> None:
    """`f` of every run's samples ``y`` (cases, K', 2 nf + C) into ``outs`` (cases, K', ...).

    Blocks of `BLOCK` samples; a run's last block overlaps the one before.
    """
    cases, k, _ = y.shape
    buf, trigger = f.buffer()
    ld = np.array([log_dc])
    buf.set_arg(2, memoryview(ld))
    starts = [*range(0, k - BLOCK, BLOCK), k - BLOCK]
    for c in range(cases):
        buf.set_arg(1, memoryview(alpha[c]))
        for s in starts:
            buf.set_arg(0, memoryview(y[c, s : s + BLOCK]))
            for i, out in enumerate(outs):
                buf.set_res(i, memoryview(out[c, s : s + BLOCK]))
            trigger()


def _features(y, alpha, structure: GraphStructure, log_dc: float):
    """Shape features and collision tests of continuations ``y`` (cases, K, 2 nf + C).

    Returns ``[cos theta, sin theta, rho_tilde]`` (cases, K, 3n), the features
    `cbopt.classify` decides on (the decision reads the last half only; earlier
    samples are NaN: a decision that read them would find no verdict and
    leave the run to `classify`), whether each run passed the collision tests
    of `classify` (`_clear`), and the unit velocities at the last sample
    (cases, n, complex). Compiled `feature_kernels`, numpy without a compiler.
    """
    cases, k, _ = y.shape
    n, nf, h = structure.n, structure.free.size, k // 2
    alpha = np.ascontiguousarray(alpha, dtype=float)
    w, lam = y[:, :, : 2 * nf], y[:, :, 2 * nf :]
    last = similarity_features(w[:, -1], structure, alpha)[3]
    kernels = feature_kernels(structure) if k - h >= BLOCK else None
    if kernels is None:
        cos_t, sin_t, rt, _ = similarity_features(
            w.reshape(cases * k, 2 * nf), structure, np.repeat(alpha, k, axis=0)
        )
        feats = np.concatenate([cos_t, sin_t, rt], axis=1).reshape(cases, k, 3 * n)
        return feats, _clear(feats[:, :, 2 * n :], lam, structure, log_dc), last
    full, only = kernels
    feats = np.empty((cases, k, 3 * n))
    feats[:, :h] = np.nan
    tests = np.empty((cases, k, 3))
    y = np.ascontiguousarray(y, dtype=float)
    _run_kernel(only, y[:, :h], alpha, log_dc, tests[:, :h])
    _run_kernel(full, y[:, h:], alpha, log_dc, tests[:, h:], feats[:, h:])
    ok = np.isfinite(tests[:, :, 2]).all(axis=1) & (tests[:, :, 0].min(axis=1) > 0)
    ok &= tests[:, :, 1].min(axis=1) >= 1e-5
    return feats, ok, last


def classify_many(
    trajs: Sequence[Trajectory],
    *,
    tau_horizon: float = 200.0,
    tau_cap: float = 20_000.0,
    manifold_tol: float = 1e-4,
    shape_tol: float = 1e-6,
    rate_tol: float = 1e-6,
    periodic_tol: float = 2e-3,
    engine: str = "cvodes",
) -> list[Outcome]:
    """`cbopt.classify.classify` of every run (its defaults), runs of one graph stacked.

    ``engine="heyoka"`` (installed) integrates the continuations with heyoka's
    SIMD batches at ``1e-4`` times the continuation's tolerance
    (`cbopt.engines._heyoka_shape.continue_batch`) instead of CVODES: the numbers
    then differ from `classify`'s at that tolerance, and again no run's result
    depends on the runs it shares a batch with.

    Returns
    -------
    list of Outcome
        One per run, in order: its kind and numbers are `classify`'s up to the
        continuation's integration tolerance.
    """
    tols = {"shape_tol": shape_tol, "rate_tol": rate_tol, "periodic_tol": periodic_tol}
    out: list[Outcome | None] = [None] * len(trajs)
    groups: dict[tuple, list[tuple[int, dict, Continuation]]] = {}
    for i, traj in enumerate(trajs):
        end = final_shape(traj)
        numbers, early = before_continuation(traj, end, manifold_tol)
        if early is not None:
            out[i] = early
        else:
            key = (traj.graph, traj.stats.get("collision_distance", 1e-3))
            cont = Continuation(traj, CONTINUATION_METHOD, end)
            groups.setdefault(key, []).append((i, numbers, cont))
    horizon = min(tau_horizon, tau_cap)
    for members in groups.values():
        for start in range(0, len(members), STACK):
            part = members[start : start + STACK]
            runs = _stacked_first_horizon([cont for _, _, cont in part], horizon, engine)
            for (i, numbers, _), run in zip(part, runs, strict=True):
                if run is not None:
                    numbers.update(tau_horizon_cap_hit=False, tau_horizon=horizon)
                    out[i] = decide(run, numbers, **tols)
    return [
        o
        if o is not None
        else classify(
            trajs[i], tau_horizon=tau_horizon, tau_cap=tau_cap, manifold_tol=manifold_tol, **tols
        )
        for i, o in enumerate(out)
    ]


def _stacked_first_horizon(conts, horizon: float, engine: str) -> list[Run | None]:
    """Each run's first continuation `Run`, None where `classify` must decide."""
    first = conts[0]
    structure, cases = first.structure, len(conts)
    k = max(1, first.samples // CHUNKS)
    tau = np.linspace(0.0, horizon, k * CHUNKS + 1)
    alpha = np.stack([c.alpha for c in conts])
    if engine == "heyoka":
        from .engines._heyoka_shape import continue_batch
        from .engines.heyoka import heyoka_tol

        y_all, done = continue_batch(
            structure,
            np.stack([c.start for c in conts]),
            alpha,
            tau,
            tol=heyoka_tol(CONTINUATION_METHOD.rtol),
            max_steps=CONTINUATION_METHOD.max_num_steps * CHUNKS,
        )
    else:
        y_all, done = _mapped_cvodes(conts, tau, k)
        if y_all is None:
            return [None] * cases
    features, live, heading = _features(y_all, alpha, structure, first.log_dc)
    runs = _summaries(conts, tau, y_all, features, heading)
    return [r if ok else None for r, ok in zip(runs, live & done, strict=True)]


def _mapped_cvodes(conts, tau: np.ndarray, k: int):
    """Continuations (cases, K, ny) chunk by chunk as `classify` integrates them.

    (None, None) if a call fails (then `classify` decides every run of the call).
    """
    first, cases = conts[0], len(conts)
    structure, horizon = first.structure, float(tau[-1])
    grid = tuple(np.linspace(0.0, 1.0, k + 1)[1:].tolist())
    # classify's own integrator, mapped: every run is its own CVODES solve, so a
    # run's continuation does not depend on the runs it is evaluated with
    f = integrator_for(structure, "similarity", CONTINUATION_METHOD, grid).map(STACK)
    pad = np.minimum(np.arange(STACK), cases - 1)  # slots past the runs copy the last one
    y = np.ascontiguousarray(np.stack([c.start for c in conts])[pad])
    p = np.stack([np.append(c.alpha, horizon / CHUNKS) for c in conts])[pad]
    y_all = np.empty((cases, len(tau), y.shape[1]))
    y_all[:, 0] = y[:cases]
    for j in range(CHUNKS):
        try:
            seg = call_integrator(f, y, p, k, out=np.empty((STACK, k, y.shape[1])))
        except RuntimeError:
            return None, None
        y_all[:, 1 + j * k : 1 + (j + 1) * k] = seg[:cases]
        y = np.ascontiguousarray(seg[:, -1])
    return y_all, np.ones(cases, bool)


def _clear(rt: np.ndarray, lam: np.ndarray, structure: GraphStructure, log_dc: float):
    """Per run, whether its continuation passed `classify`'s collision tests.

    ``rt`` (cases, K, n) the scale-free arc lengths, ``lam`` (cases, K, C) the
    log reference lengths: no real arc at the collision distance, none below
    1e-5 of its reference, nothing non-finite (classify stops at the chunk
    where one of these first happens and decides otherwise).
    """
    comp = np.asarray(structure.component)
    # ln(rho_tilde) + lambda <= ln d_c, without a logarithm per arc
    limit = np.exp(np.minimum(log_dc - lam, 700.0))[:, :, comp]
    finite = np.isfinite(rt).all(axis=(1, 2)) & np.isfinite(lam).all(axis=(1, 2))
    low = (rt <= limit).any(axis=(1, 2)) | (rt.min(axis=(1, 2)) < 1e-5)
    return finite & ~low


def _summaries(conts, tau, y, features, last_heading) -> list[Run]:
    """`Continuation.run`'s summary of every run, from its shape features (cases, K, 3n).

    The same windows as `cbopt._tau_run.Continuation.run`: column-wise extremes
    of the last quarter and the last half of the K samples; the periodicity
    test reads the last half in one piece.
    """
    first = conts[0]
    structure, nf = first.structure, first.nf
    refs = list(structure.references)
    comp = np.asarray(structure.component)
    total = len(tau)
    q, h = int(0.75 * total), total // 2
    runs = []
    for c, cont in enumerate(conts):
        end = y[c, -1, : 2 * nf].reshape(2, nf, order="F")
        _, lam_dot, om = cont.model.similarity_dynamics(end, cont.alpha)
        lam_arr, om_arr = np.asarray(lam_dot).ravel(), np.asarray(om).ravel()
        v = last_heading[c]
        f = features[c]
        runs.append(
            Run(
                y[c, -1:],  # the decision reads no more
                cont.features(y[c, :1])[0],  # the kernels leave the first half NaN
                f[-1],
                (f[q:].min(axis=0), f[q:].max(axis=0)),
                (f[h:].min(axis=0), f[h:].max(axis=0)),
                _one_piece(tau[h:], f[h:]),
                float(np.max(np.abs(lam_arr)) * np.sign(lam_arr[0])),
                float(om_arr[0]),
                float(np.max(np.abs(v - v[refs][comp]))),
            )
        )
    return runs


def _one_piece(tau: np.ndarray, f: np.ndarray):
    """`Run.half_chunks` of a last half held in memory: one (tau, features) piece."""
    return lambda: iter([(tau, f)])
