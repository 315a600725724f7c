"""The multiple-shooting NLP of `cbopt.steering.steer_to_station` (private module).

Built once per graph structure, agent, grid and solver options (cached), from
the model's integrator over one segment (`cbopt.simulate.integrator_for`) and
its shape and steering Functions (`cbopt.models.CBModel`).
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from .._law import CASADI
from ..angles import wrap_smooth
from ..models import GraphStructure, model_for_structure
from ..simulate import IntegratorMethod, integrator_for

__all__ = ["IPOPT_DEFAULTS", "steering_nlp"]

IPOPT_DEFAULTS = (
    ("ipopt.hessian_approximation", "limited-memory"),
    ("ipopt.max_iter", 400),
    ("ipopt.print_level", 0),
    ("ipopt.sb", "yes"),
    ("ipopt.tol", 1e-8),
    ("print_time", False),
)


@functools.lru_cache(maxsize=16)
def steering_nlp(
    structure: GraphStructure,
    b: int,
    segments: int,
    points: int,
    method: IntegratorMethod,
    options: tuple,
) -> tuple[ca.Function, ca.Function]:
    """IPOPT solver and grid evaluator of the multiple-shooting NLP (built once).

    Decision vector ``w = [vec(X) (3n x (N+1) shooting nodes); A (N alphas of b)]``;
    parameters ``pp = [alpha; mu; T; theta*; rho_tilde*; alpha_before; tol]``.
    Constraints ``g = [shooting gaps; path(grid); path(node starts); terminal]``
    with ``path = [u_b; rho (n arcs); |r_b - r_j| (n - 1 others)]`` and
    ``terminal = [e_theta^2 + e_rho_tilde^2; wrap(kappa_b - alpha*)]`` in units of
    ``tol^2`` and ``tol`` (so IPOPT's bound relaxation stays relative to `tol`).
    """
    model = model_for_structure(structure)
    n, nx, big_n, m = structure.n, 3 * structure.n, segments, points
    ref = structure.references[0]
    grid = tuple((np.arange(1, m + 1) / m).tolist())
    seg = integrator_for(structure, "full", method, grid).map(big_n)
    xs = ca.MX.sym("X", nx, big_n + 1)
    a = ca.MX.sym("A", big_n)
    pp = ca.MX.sym("pp", 2 * n + 5)
    rows = [ca.repmat(pp[i], 1, big_n) for i in range(2 * n)]
    rows[b] = a.T
    p_seg = ca.vertcat(*rows, ca.repmat(pp[2 * n] / big_n, 1, big_n))
    xf = seg(x0=xs[:, :big_n], p=p_seg)["xf"]  # nx x (N m), segment by segment
    gaps = ca.vec(xf[:, list(range(m - 1, big_n * m, m))] - xs[:, 1:])
    # path quantities of one state, mapped over the grid and the node starts
    x1, p1 = ca.MX.sym("x", nx), ca.MX.sym("p", 2 * n)
    _, _, rho1 = model.shape(x1)
    xm = ca.reshape(x1, 3, n)
    others = [j for j in range(n) if j != b]
    sep = ca.sqrt(ca.sum1((xm[:2, others] - ca.repmat(xm[:2, b], 1, n - 1)) ** 2)).T
    path = ca.Function(
        "steer_path",
        [x1, p1],
        [ca.vertcat(model.controls(x1, p1)[b], rho1, sep)],
        ["x", "p"],
        ["path"],
    )
    p_grid = p_seg[: 2 * n, [k for k in range(big_n) for _ in range(m)]]
    path_grid = path.map(big_n * m)(xf, p_grid)
    path_start = path.map(big_n)(xs[:, :big_n], p_seg[: 2 * n, :])
    kappa, theta, rho = model.shape(xs[:, big_n])
    d_th = theta[b] - pp[2 * n + 1]
    d_k = kappa[b] - a[big_n - 1]
    tol = pp[2 * n + 4]
    terminal = ca.vertcat(
        (wrap_smooth(d_th, CASADI) ** 2 + (rho[b] / rho[ref] - pp[2 * n + 2]) ** 2) / tol**2,
        wrap_smooth(d_k, CASADI) / tol,
    )
    w = ca.vertcat(ca.vec(xs), a)
    g = ca.vertcat(gaps, ca.vec(path_grid), ca.vec(path_start), terminal)
    objective = ca.sumsqr(ca.diff(ca.vertcat(pp[2 * n + 3], a)))
    solver = ca.nlpsol(
        "steer_nlp", "ipopt", {"x": w, "p": pp, "f": objective, "g": g}, dict(options)
    )
    evaluate = ca.Function(
        "steer_grid",
        [w, pp],
        [xf, path_grid, path_start, gaps, terminal],
        ["w", "pp"],
        ["x_grid", "path_grid", "path_start", "gaps", "terminal"],
    )
    return solver, evaluate
