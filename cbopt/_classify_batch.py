"""`classify` of many runs of one graph at once (private module).

`classify_many` gives each run the outcome `cbopt.classify.classify` gives
it, with the expensive part done for many runs per call: the first
continuation in rescaled time of every run that reaches the CB manifold runs
`classify`'s own CVODES integrator mapped over `STACK` runs (each run is still
its own solve, so its result does not depend on the runs it is evaluated
with), and the shape features and collision tests of the continuation's
samples come from compiled kernels of the one statement of the law instead of
numpy temporaries.

Two passes. The first reads every `COARSE`-th sample of `classify`'s grid
(the same integration, to its tolerance) and settles only runs whose shape is
plainly settled: a drift below `SETTLED_MARGIN` times the settling
tolerance, arcs `THIN_MARGIN` times clear of the collision limits, and
samples that resolve the shape modes (`_resolved`: at most pi/4 of the
fastest mode's turn per sample, from the exact Jacobian at the last state,
so a sampled oscillation shows at least cos(pi/8) of its amplitude and no
drift 1000 times larger can hide between samples). These runs get
`classify`'s kind; their ``shape_drift`` is the thinned one, below the
settling tolerance either way. The other runs are continued again on the
full grid, which gives `classify`'s numbers.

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
from ._tau_run import CHUNKS, RT_FLOOR, Continuation, Run
from ._threads import per_thread_cache
from .classify import (
    CONTINUATION_METHOD,
    Outcome,
    before_continuation,
    classify,
    decide,
    final_shape,
)
from .compiled import compiled
from .models import GraphStructure, mapped
from .trajectory import Trajectory

STACK = 32
"""Runs per stacked continuation."""
BLOCK = 2048
"""Most samples per call of the compiled feature kernels."""
MIN_BLOCK = 256
"""Fewest samples per call: shorter halves are left to numpy."""
COARSE = 20
"""Thinning of the first pass: every COARSE-th sample of `classify`'s grid."""
SETTLED_KINDS = ("rectilinear", "circling", "pure_shape")
"""Outcomes a thinned first pass may give (a settled shape)."""
SETTLED_MARGIN = 1e-3
"""A thinned pass's drift must be below this fraction of ``shape_tol``."""
THIN_MARGIN = 100.0
"""A thinned pass's arcs must stay this many times above `classify`'s collision limits."""


@functools.lru_cache(maxsize=16)
def feature_kernels(
    structure: GraphStructure, block: int = BLOCK
) -> tuple[ca.Function, ca.Function] | None:
    """Compiled per-sample shape features and collision tests, `block` samples per call.

    Inputs: ``Y[2 nf + C, block]`` (one continuation state ``[vec(w); lambda]``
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
        compiled(full.map(block, shared, [False, False]), derivatives=False),
        compiled(only.map(block, shared, [False]), derivatives=False),
    )
    return None if None in kernels else kernels


def _run_kernel(f: ca.Function, y, alpha, log_dc: float, *outs) -> None:
    """`f` of every run's samples ``y`` (cases, K', 2 nf + C) into ``outs`` (cases, K', ...).

    Blocks of the kernel's samples; a run's last block overlaps the one before.
    """
    cases, k, _ = y.shape
    block = f.size2_in(0)
    buf, trigger = f.buffer()
    ld = np.array([log_dc])
    buf.set_arg(2, memoryview(ld))
    starts = [*range(0, k - block, block), k - block]
    for c in range(cases):
        buf.set_arg(1, memoryview(alpha[c]))
        for s in starts:
            buf.set_arg(0, memoryview(y[c, s : s + block]))
            for i, out in enumerate(outs):
                buf.set_res(i, memoryview(out[c, s : s + block]))
            trigger()


def _features(y, alpha, structure: GraphStructure, log_dc: float, margin: float = 1.0):
    """Shape features and collision tests of continuations ``y`` (cases, K, 2 nf + C).

    Returns ``[cos theta, sin theta, rho_tilde]`` (cases, K, 3n), the features
    `cbopt.classify` decides on (the decision reads the last half only; earlier
    samples are NaN: a decision that read them would find no verdict and
    leave the run to `classify`), whether each run passed the collision tests
    of `classify` (`_clear`; with both of its distances times `margin`), the
    unit velocities at the last sample (cases, n, complex) and the features of
    the first sample (cases, 3n). Compiled `feature_kernels`, numpy without a
    compiler.
    """
    log_dc += np.log(margin)
    cases, k, _ = y.shape
    n, nf, h = structure.n, structure.free.size, k // 2
    alpha = np.ascontiguousarray(alpha, dtype=float)
    w, lam = y[:, :, : 2 * nf], y[:, :, 2 * nf :]
    last = similarity_features(w[:, -1], structure, alpha)[3]
    first = np.concatenate(similarity_features(w[:, 0], structure, alpha)[:3], axis=1)
    block = min(BLOCK, h)
    kernels = feature_kernels(structure, block) if block >= MIN_BLOCK else None
    if kernels is None:
        cos_t, sin_t, rt, _ = similarity_features(
            w.reshape(cases * k, 2 * nf), structure, np.repeat(alpha, k, axis=0)
        )
        feats = np.concatenate([cos_t, sin_t, rt], axis=1).reshape(cases, k, 3 * n)
        ok = _clear(feats[:, :, 2 * n :], lam, structure, log_dc, RT_FLOOR * margin)
        return feats, ok, last, first
    full, only = kernels
    feats = np.empty((cases, k, 3 * n))
    feats[:, :h] = np.nan
    tests = np.empty((cases, k, 3))
    y = np.ascontiguousarray(y, dtype=float)
    _run_kernel(only, y[:, :h], alpha, log_dc, tests[:, :h])
    _run_kernel(full, y[:, h:], alpha, log_dc, tests[:, h:], feats[:, h:])
    ok = np.isfinite(tests[:, :, 2]).all(axis=1) & (tests[:, :, 0].min(axis=1) > 0)
    ok &= tests[:, :, 1].min(axis=1) >= RT_FLOOR * margin
    return feats, ok, last, first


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
            for thin in (COARSE, 1):
                runs = _stacked_first_horizon([c for _, _, c in part], horizon, engine, thin)
                left = []
                for (i, numbers, cont), run in zip(part, runs, strict=True):
                    verdict = _verdict(run, dict(numbers), horizon, thin, tols)
                    if verdict is None and thin > 1:
                        left.append((i, numbers, cont))
                    else:
                        out[i] = verdict
                if not left:
                    break
                part = left
    return [
        o
        if o is not None
        else classify(
            trajs[i], tau_horizon=tau_horizon, tau_cap=tau_cap, manifold_tol=manifold_tol, **tols
        )
        for i, o in enumerate(out)
    ]


def _verdict(run: Run | None, numbers: dict, horizon: float, thin: int, tols: dict):
    """`decide` of a first horizon; of a thinned one only a settled shape with margin.

    A thinned continuation (every `thin`-th sample of `classify`'s grid, the
    same integration to its tolerance) is trusted only when it gives a settled
    kind with a drift below `SETTLED_MARGIN` times the settling tolerance
    (its samples resolve the shape modes: `_resolved`), so the samples
    between cannot hide a drift above the tolerance.
    """
    if run is None:
        return None
    numbers.update(tau_horizon_cap_hit=False, tau_horizon=horizon)
    verdict = decide(run, numbers, **tols)
    if thin == 1:
        return verdict
    settled = verdict is not None and verdict.kind in SETTLED_KINDS
    if settled and numbers["shape_drift"] < SETTLED_MARGIN * tols["shape_tol"]:
        return verdict
    return None


def _stacked_first_horizon(conts, horizon: float, engine: str, thin: int = 1) -> list:
    """Each run's first continuation `Run` (every `thin`-th sample); None: `classify` decides."""
    first = conts[0]
    structure, cases = first.structure, len(conts)
    k = max(1, first.samples // CHUNKS // thin)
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
    margin = THIN_MARGIN if thin > 1 else 1.0
    features, live, heading, start = _features(y_all, alpha, structure, first.log_dc, margin)
    if thin > 1:
        live &= _resolved(conts, y_all[:, -1], float(tau[1] - tau[0]))
    runs = _summaries(conts, tau, y_all, features, heading, start)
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
    f = _mapped_integrator(structure, grid, cases)
    y = np.ascontiguousarray(np.stack([c.start for c in conts]))
    p = np.stack([np.append(c.alpha, horizon / CHUNKS) for c in conts])
    y_all = np.empty((cases, len(tau), y.shape[1]))
    y_all[:, 0] = y
    for j in range(CHUNKS):
        try:
            seg = call_integrator(f, y, p, k, out=np.empty((cases, k, y.shape[1])))
        except RuntimeError:
            return None, None
        y_all[:, 1 + j * k : 1 + (j + 1) * k] = seg
        y = np.ascontiguousarray(seg[:, -1])
    return y_all, np.ones(cases, bool)


@per_thread_cache(maxsize=64)  # solvers: one copy per thread (cbopt._threads)
def _mapped_integrator(structure: GraphStructure, grid: tuple, runs: int) -> ca.Function:
    """`classify`'s continuation integrator mapped over `runs` runs (one solve each)."""
    return integrator_for(structure, "similarity", CONTINUATION_METHOD, grid).map(runs)


def _resolved(conts, y_end: np.ndarray, step: float) -> np.ndarray:
    """Per run, whether samples `step` apart resolve its shape modes at its last state.

    The fastest turn of the linearised shape dynamics (largest ``|Im|`` of the
    exact Jacobian's eigenvalues, radians per unit tau) must be at most
    ``pi / 4`` per sample: a sampled oscillation then shows at least
    ``cos(pi / 8)`` of its amplitude.
    """
    nf = conts[0].nf
    if nf == 0:
        return np.ones(len(conts), bool)
    jac = _each_run(conts, "similarity_jacobian", y_end)[0]
    jac = jac.reshape(2 * nf, len(conts), 2 * nf).transpose(1, 0, 2)
    with np.errstate(invalid="ignore"):
        finite = np.isfinite(jac).all(axis=(1, 2))
        jac[~finite] = 0.0
        fastest = np.abs(np.linalg.eigvals(jac).imag).max(axis=1)
    return finite & (fastest * step <= np.pi / 4)


def _each_run(conts, name: str, y_end: np.ndarray) -> list[np.ndarray]:
    """The model's ``(w, alpha)`` Function `name` of every run's last state, in one call.

    Outputs side by side, one column block per run, as `casadi.Function.map`
    gives them.
    """
    nf, cases = conts[0].nf, len(conts)
    w = y_end[:, : 2 * nf].reshape(cases, nf, 2).transpose(2, 0, 1).reshape(2, cases * nf)
    alpha = np.stack([c.alpha for c in conts], axis=1)
    out = mapped(getattr(conts[0].model, name), cases)(w, alpha)
    return [np.asarray(o) for o in (out if isinstance(out, tuple) else [out])]


def _clear(rt: np.ndarray, lam: np.ndarray, structure: GraphStructure, log_dc: float, floor: float):
    """Per run, whether its continuation passed `classify`'s collision tests.

    ``rt`` (cases, K, n) the scale-free arc lengths, ``lam`` (cases, K, C) the
    log reference lengths: no real arc at the collision distance, none below
    `floor` (classify's: `RT_FLOOR`) of its reference, nothing non-finite
    (classify stops at the chunk where one of these first happens and decides
    otherwise).
    """
    comp = np.asarray(structure.component)
    # ln(rho_tilde) + lambda <= ln d_c, without a logarithm per arc
    limit = np.exp(np.minimum(log_dc - lam, 700.0))[:, :, comp]
    finite = np.isfinite(rt).all(axis=(1, 2)) & np.isfinite(lam).all(axis=(1, 2))
    low = (rt <= limit).any(axis=(1, 2)) | (rt.min(axis=(1, 2)) < floor)
    return finite & ~low


def _summaries(conts, tau, y, features, last_heading, first_features) -> list[Run]:
    """`Continuation.run`'s summary of every run, from its shape features (cases, K, 3n).

    The same windows as `cbopt._tau_run.Continuation.run`: column-wise extremes
    of the last quarter and the last half of the K samples; the periodicity
    test reads the last half in one piece.
    """
    structure = conts[0].structure
    refs = list(structure.references)
    comp = np.asarray(structure.component)
    total = len(tau)
    q, h = int(0.75 * total), total // 2
    quarter = features[:, q:].min(axis=1), features[:, q:].max(axis=1)
    half = features[:, h:].min(axis=1), features[:, h:].max(axis=1)
    _, lam_dots, omegas = _each_run(conts, "similarity_dynamics", y[:, -1])
    runs = []
    for c in range(len(conts)):
        lam_arr, om_arr = lam_dots[:, c], omegas[:, c]
        v = last_heading[c]
        f = features[c]
        runs.append(
            Run(
                y[c, -1:],  # the decision reads no more
                first_features[c],  # the kernels leave the first half NaN
                f[-1],
                (quarter[0][c], quarter[1][c]),
                (half[0][c], half[1][c]),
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
