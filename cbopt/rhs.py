"""The fast right-hand side of the full CB pursuit model, used by simulation.

The full model (paper eqs. 1, 6; state layout of `cbopt.models`: agent i at
``x[3i:3i+3]`` = x, y, heading phi, world frame) with the parameters hoisted:
``q = [cos alpha; sin alpha; mu]`` (each of length n, see `hoisted_parameters`)
instead of ``[alpha; mu]``, so an evaluation computes only cos and sin of the
headings and one square root per arc. It is the model's own
`cbopt.models.CBModel.hoisted_dynamics` (the same statement of the law as
`CBModel.dynamics`), evaluated here as fast as the machine allows.

Beyond `COMPILE_MIN_AGENTS` agents the Function is compiled by `cbopt.compiled`
(CasADi-generated C with its AD Jacobian and directional derivatives, gcc with
vectorised libm, cached on disk per graph structure): one evaluation of 1000
agents takes ~13 us instead of ~30 us in CasADi's virtual machine. Smaller
systems are expanded to SX, whose virtual machine is already fast at that
size; without a compiler the MX virtual machine is used (same results).
"""

from __future__ import annotations

import functools
import os

import casadi as ca
import numpy as np

from . import _law as law
from ._law import CASADI
from .compiled import compiled
from .models import GraphStructure, model_for_structure
from .sampling import arc_lengths_squared

__all__ = [
    "ARC_BLOCK",
    "ARC_MIN_AGENTS",
    "COMPILE_MIN_AGENTS",
    "arc_minima",
    "fast_dynamics",
    "hoisted_parameters",
    "min_arc_squared",
]

COMPILE_MIN_AGENTS = 1
"""Systems with at least this many agents get a compiled right-hand side
(``CBOPT_COMPILE_MIN_AGENTS`` overrides it)."""


def _compile_min_agents() -> int:
    try:
        return int(os.environ.get("CBOPT_COMPILE_MIN_AGENTS", COMPILE_MIN_AGENTS))
    except ValueError:
        return COMPILE_MIN_AGENTS


def hoisted_parameters(alpha: np.ndarray, mu: np.ndarray) -> np.ndarray:
    """``q = [cos alpha; sin alpha; mu]``, shape (3n,), for `fast_dynamics`.

    Parameters
    ----------
    alpha : array_like, shape (n,)
        Bearing angles (radians).
    mu : array_like, shape (n,)
        Gains (1 / time).
    """
    alpha = np.asarray(alpha, dtype=float)
    return np.concatenate([np.cos(alpha), np.sin(alpha), np.asarray(mu, dtype=float)])


@functools.lru_cache(maxsize=64)
def fast_dynamics(structure: GraphStructure) -> tuple[ca.Function, str]:
    """Full model ``(x[3n], q[3n]) -> xdot[3n]`` and how it is evaluated.

    Returns
    -------
    casadi.Function
        Differentiable (AD derivatives, compiled with it when compiled).
    str
        ``"compiled"``, ``"sx"`` (small systems) or ``"mx"`` (no compiler).
    """
    f = model_for_structure(structure).hoisted_dynamics
    if structure.n < _compile_min_agents():
        return f.expand(), "sx"
    fast = compiled(f)
    return (fast, "compiled") if fast is not None else (f, "mx")


ARC_BLOCK = 16
"""Rows per call of `arc_minima`'s compiled kernel."""
ARC_MIN_AGENTS = 5000
"""From this many agents on, `min_arc_squared` uses the compiled kernel."""


@functools.lru_cache(maxsize=16)
def arc_minima(structure: GraphStructure) -> ca.Function | None:
    """Compiled ``X[3n, ARC_BLOCK] -> [min_i rho_i^2; sum_i rho_i^2]`` per column.

    A column is one flat state (layout of `cbopt.models`). The sum is there
    for NaN: C's ``fmin`` (CasADi's ``mmin``) skips NaN, a sum keeps it. None
    without a compiler.
    """
    n = structure.n
    x = ca.MX.sym("x", 3 * n)
    xm = ca.reshape(x, 3, n)
    dx, dy = law.arc_vectors(CASADI, xm[0, :].T, xm[1, :].T, structure.targets)
    r2 = dx * dx + dy * dy
    row = ca.Function("cb_arc_min", [x], [ca.vertcat(ca.mmin(r2), ca.sum1(r2))])
    return compiled(row.map(ARC_BLOCK, "serial"), derivatives=False)


def min_arc_squared(xs: np.ndarray, structure: GraphStructure) -> np.ndarray:
    """Squared length of the shortest arc of each flat state, (K, 3n) -> (K,).

    Large formations (`ARC_MIN_AGENTS`) use the compiled `arc_minima` kernel on
    blocks of rows (about 3x faster than numpy's gathers there); smaller ones,
    the remainder rows and machines without a compiler use numpy
    (`cbopt.sampling.arc_lengths_squared`). A row with a NaN position gives
    NaN (compiled: also a row with an infinite one).
    """
    xs = np.ascontiguousarray(xs, dtype=float)
    f = arc_minima(structure) if structure.n >= ARC_MIN_AGENTS else None
    full = xs.shape[0] - xs.shape[0] % ARC_BLOCK if f is not None else 0
    out = np.empty(xs.shape[0])
    if full:
        both = np.empty((full, 2))  # rows: (min, sum) = the kernel's 2 x ARC_BLOCK blocks
        buf, trigger = f.buffer()
        for start in range(0, full, ARC_BLOCK):
            buf.set_arg(0, memoryview(xs[start : start + ARC_BLOCK]))
            buf.set_res(0, memoryview(both[start : start + ARC_BLOCK]))
            trigger()
        out[:full] = np.where(np.isfinite(both[:, 1]), both[:, 0], np.nan)
    if full < xs.shape[0]:
        rest = arc_lengths_squared(xs[full:], np.asarray(structure.targets))
        out[full:] = rest.min(axis=1)
    return out
