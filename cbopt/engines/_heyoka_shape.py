"""heyoka continuations of the CB-manifold shape (private module of `cbopt.engines`).

`similarity_system` is the shape dynamics in similarity coordinates and
rescaled time (the state of `cbopt.classify`'s continuation) written with the
one statement of the law, `cbopt._law.similarity_rates`; `continue_batch`
integrates many runs in heyoka's SIMD batches (each run its own solve).
"""

from __future__ import annotations

import numpy as np

from .. import _law as law
from ..models import GraphStructure
from .heyoka import HeyokaOps, cache, object_array


def similarity_system(hy, structure: GraphStructure):
    """heyoka ODE of the CB-manifold shape in similarity coordinates, rescaled time tau.

    State ``[vec(w); lambda]`` as in `cbopt.classify`'s continuation (``w`` the
    free agents' similarity coordinates, column major; ``lambda = ln rho_ref``
    per component), from `cbopt._law.similarity_rates`. Parameters
    ``par = [cos alpha; sin alpha]``.
    """
    n, free = structure.n, [int(i) for i in structure.free]
    names = [f"{c}{i}" for i in free for c in ("wx", "wy")]
    names += [f"lam{c}" for c in range(structure.n_components)]
    made = hy.make_vars(*names)
    state = object_array(made if isinstance(made, list | tuple) else [made])
    zero, one = hy.expression(0.0), hy.expression(1.0)
    wx, wy = object_array([zero] * n), object_array([zero] * n)
    for r in structure.references:
        wx[structure.targets[r]] = one
    wx[free], wy[free] = state[0 : 2 * len(free) : 2], state[1 : 2 * len(free) : 2]
    ca_, sa = (
        object_array(hy.par[k] for k in range(n)),
        object_array(hy.par[n + k] for k in range(n)),
    )
    wdx, wdy, delta_x, *_ = law.similarity_rates(
        HeyokaOps(hy),
        wx,
        wy,
        ca_,
        sa,
        structure.targets,
        structure.references,
        structure.component,
    )
    rhs = np.empty(len(state), dtype=object)
    rhs[0 : 2 * len(free) : 2], rhs[1 : 2 * len(free) : 2] = wdx[free], wdy[free]
    rhs[2 * len(free) :] = delta_x
    return list(zip(state.tolist(), rhs.tolist(), strict=True))


def continue_batch(
    structure: GraphStructure,
    y0: np.ndarray,
    alpha: np.ndarray,
    tau: np.ndarray,
    *,
    tol: float,
    max_steps: int,
) -> tuple[np.ndarray, np.ndarray]:
    """`similarity_system` of runs ``y0`` (C, ny) with ``alpha`` (C, n) on the grid `tau`.

    Returns the states (C, K, ny) and per run whether heyoka reached the end
    (a SIMD batch in which any run stopped early is not trusted at all).
    """
    ta = cache().continuation(structure, tol)
    time_limit = cache().hy.taylor_outcome.time_limit
    b, cases, k = ta.batch_size, y0.shape[0], len(tau)
    out = np.empty((cases, k, y0.shape[1]))
    ok = np.zeros(cases, bool)
    grid = np.ascontiguousarray(np.repeat(np.asarray(tau, dtype=float), b).reshape(k, b))
    pars = np.concatenate([np.cos(alpha), np.sin(alpha)], axis=1)
    for start in range(0, cases, b):
        idx = np.minimum(np.arange(start, start + b), cases - 1)
        cnt = min(b, cases - start)
        ta.set_time(np.full(b, float(tau[0])))
        ta.state[:] = y0[idx].T
        ta.pars[:] = pars[idx].T
        ys = ta.propagate_grid(grid, max_steps=max_steps)[-1]
        out[start : start + cnt] = np.moveaxis(ys[:, :, :cnt], 2, 0)
        ok[start : start + cnt] = all(r[0] == time_limit for r in ta.propagate_res)
    return out, ok & np.all(np.isfinite(out), axis=(1, 2))
