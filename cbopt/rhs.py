"""The fast right-hand side of the full CB pursuit model, used by simulation.

The full model (paper eqs. 1, 6; state layout of `cbopt.models`: agent i at
``x[3i:3i+3]`` = x, y, heading phi, world frame) with the parameters hoisted:
``q = [cos alpha; sin alpha; mu]`` (each of length n, see `hoisted_parameters`)
instead of ``[alpha; mu]``, so an evaluation computes only cos and sin of the
headings and one square root per arc.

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

from .compiled import compiled
from .models import GraphStructure, _take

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


def _expressions(structure: GraphStructure):
    n, tgt = structure.n, list(structure.targets)
    x, q = ca.MX.sym("x", 3 * n), ca.MX.sym("q", 3 * n)
    xm = ca.reshape(x, 3, n)
    px, py, phi = xm[0, :].T, xm[1, :].T, xm[2, :].T
    cos_a, sin_a, mu = q[:n], q[n : 2 * n], q[2 * n :]
    dx, dy = _take(px, tgt) - px, _take(py, tgt) - py
    inv_rho = 1.0 / ca.sqrt(dx * dx + dy * dy)
    hx, hy = ca.cos(phi), ca.sin(phi)
    hxt, hyt = _take(hx, tgt), _take(hy, tgt)
    sk = (hx * dy - hy * dx) * inv_rho  # sin kappa: heading of i to the line of sight
    ck = (hx * dx + hy * dy) * inv_rho
    st = (hyt * dx - hxt * dy) * inv_rho  # sin theta: target's heading to -line of sight
    u = mu * (sk * cos_a - ck * sin_a) + (sk + st) * inv_rho
    return x, q, ca.reshape(ca.horzcat(hx, hy, u).T, 3 * n, 1)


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
    x, q, xdot = _expressions(structure)
    f = ca.Function("cb_fast_dynamics", [x, q], [xdot], ["x", "q"], ["xdot"])
    if structure.n < _compile_min_agents():
        return f.expand(), "sx"
    fast = compiled(f)
    return (fast, "compiled") if fast is not None else (f, "mx")
