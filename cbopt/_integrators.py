"""CasADi integrators of the CB models, cached per structure (private module).

Re-exported by `cbopt.simulate`: `integrator_for` builds (once per graph
structure, kind, method and normalised output grid) a CasADi integrator over
normalised time, `call_integrator` evaluates one into numpy memory.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ._method import IntegratorMethod
from ._threads import per_thread_cache
from .models import CBModel, GraphStructure, model_for_structure
from .rhs import fast_dynamics


@per_thread_cache(maxsize=128)  # one copy per thread (cbopt._threads)
def integrator_for(
    structure: GraphStructure, kind: str, method: IntegratorMethod, grid: tuple[float, ...]
) -> ca.Function:
    """Cached integrator over normalised time s in [0, 1]: dx/ds = T f(x, p).

    ``kind`` is ``"full"`` (state x[3n], p = [alpha; mu]), ``"fast"`` (the same
    model through `cbopt.rhs.fast_dynamics`, compiled for large n, with p = [cos
    alpha; sin alpha; mu]) or ``"similarity"`` (state ``[vec(w); lambda]`` with w
    column major and ``lambda = ln rho_ref`` per component, p = alpha; rescaled
    time tau). The last entry of the integrator's ``p`` input is the duration
    T, so one object serves every duration with the same normalised output `grid`.
    """
    model: CBModel = model_for_structure(structure)
    n = structure.n
    method = method.for_agents(n)
    if kind == "fast":
        f, how = fast_dynamics(structure)
        sym = ca.SX if how == "sx" else ca.MX
        x, p = sym.sym("x", 3 * n), sym.sym("p", 3 * n + 1)
        return ca.integrator(
            "cb_fast",
            method.name,
            {"x": x, "p": p, "ode": p[3 * n] * f(x, p[: 3 * n])},
            0.0,
            list(grid),
            method.options(len(grid)),
        )
    f = model.dynamics if kind == "full" else model.similarity_dynamics
    sym = ca.SX if f.is_a("SXFunction") else ca.MX
    if kind == "full":
        x, p = sym.sym("x", 3 * n), sym.sym("p", 2 * n + 1)
        rhs = f(x, p[: 2 * n])
    else:
        nf, nc = structure.free.size, structure.n_components
        x, p = sym.sym("w", 2 * nf + nc), sym.sym("p", n + 1)
        w_dot, lam_dot, _ = f(ca.reshape(x[: 2 * nf], 2, nf), p[:n])
        rhs = ca.vertcat(ca.reshape(w_dot, 2 * nf, 1), lam_dot)
    ode = p[p.numel() - 1] * rhs
    return ca.integrator(
        f"cb_{kind}",
        method.name,
        {"x": x, "p": p, "ode": ode},
        0.0,
        list(grid),
        method.options(len(grid)),
    )


def call_integrator(
    f: ca.Function, x0: np.ndarray, p: np.ndarray, k: int, out: np.ndarray | None = None
) -> np.ndarray:
    """Evaluate an integrator into numpy memory: states at its k output times, (k, nx).

    Uses `casadi.Function.buffer` (zero-copy), which is ~25x faster than
    converting a large DM output; raises RuntimeError when the integrator fails.
    `out`, if given, is a C-contiguous (k, nx) array to write into.
    """
    x0 = np.ascontiguousarray(x0, dtype=float)
    p = np.ascontiguousarray(p, dtype=float)
    if out is None:
        out = np.empty((k, x0.size))
    buf, trigger = f.buffer()
    buf.set_arg(0, memoryview(x0))
    buf.set_arg(2, memoryview(p))
    buf.set_res(0, memoryview(out))
    trigger()
    return out
