"""Small-signal robustness of a station: sensitivities and the stable alpha interval.

For an isolated equilibrium (circling or pure shape) of `cbopt.stability`,
with the spectrum of its blocks (cycle block in similarity coordinates ``w``,
each branch agent's block in ``(theta_b, rho_tilde_b)``, rescaled time tau):

- **eigenvalue sensitivities** ``d lambda / d alpha_k``, first order and exact:
  the equilibrium moves, ``dw*/d alpha = -J_w^{-1} d w_dot / d alpha``, and each
  block ``A`` changes by ``dA = dA/d alpha_k + (dA/dx) dx*/d alpha_k`` (second
  derivatives from CasADi AD, `casadi.jtimes`); then ``d lambda = v^H dA r /
  v^H r`` with the left and right eigenvectors v, r;
- **lag sensitivities**: agent i's heading lag behind its target, ``phi_j -
  phi_i = alpha_i - theta_i - pi`` (times the sense of rotation, in [0, 2 pi);
  on the circling station it is ``2 |alpha_i|``), so ``d lag_i / d alpha_k =
  sense (delta_ik - d theta_i* / d alpha_k)``;
- **gains**: the reduced dynamics do not contain mu, so every reduced
  eigenvalue and lag has zero sensitivity to mu errors; mu sets the transverse
  modes, ``kappa_i' = -mu_i sin(kappa_i - alpha_i)``, eigenvalues ``-mu_i``
  (real time), whose derivative in ``mu_i (1 + e)`` is ``-mu_i`` (read off the
  Jacobian of `cbopt.models.CBModel.shape_dynamics`);
- **the stable alpha interval** of each agent: the equilibrium is continued
  along ``alpha_i + delta`` (circling becomes the pure-shape spiral nearest in
  tau) until its largest non-neutral real part crosses zero or it ceases to
  exist, then the crossing is bisected.

Rectilinear equilibria are continua (neutral modes): their sensitivities are
refused.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..equilibria import Equilibrium, pure_shape
from ..errors import CBoptError
from ..models import GraphStructure, model_for_structure
from ..stability import stability
from ..system import CBSystem

__all__ = ["REACH", "STEP", "Sensitivity", "sensitivity", "stable_alpha_interval"]

STEP = 0.02
"""Continuation step in alpha (rad)."""
REACH = 1.5
"""Largest alpha error the continuation explores (rad)."""


@dataclass(frozen=True)
class Sensitivity:
    """First-order sensitivities of one equilibrium to alpha and mu errors.

    Attributes
    ----------
    eigenvalues_tau : ndarray of complex, shape (m,)
        Cycle block, then branch blocks in tier order (rescaled time).
    d_eigenvalues_d_alpha : ndarray of complex, shape (m, n)
        ``d lambda_j / d alpha_k`` (1/tau per rad).
    lag : ndarray, shape (n,)
        Heading lag of each agent behind its target, [0, 2 pi) rad.
    d_lag_d_alpha : ndarray, shape (n, n)
        ``d lag_i / d alpha_k`` (rad per rad).
    transverse_t : ndarray, shape (n,)
        Eigenvalues of the kappa modes (real time, ``-mu_i``).
    d_transverse_d_mu_error : ndarray, shape (n,)
        Their derivative in the relative gain error (``-mu_i``).
    """

    eigenvalues_tau: np.ndarray
    d_eigenvalues_d_alpha: np.ndarray
    lag: np.ndarray
    d_lag_d_alpha: np.ndarray
    transverse_t: np.ndarray
    d_transverse_d_mu_error: np.ndarray


@functools.lru_cache(maxsize=16)
def _second_order(structure: GraphStructure) -> tuple[ca.Function, ca.Function]:
    """Directional derivatives of the stability Jacobians (CasADi AD)."""
    model = model_for_structure(structure)
    n, nf = structure.n, structure.free.size
    w, dw = ca.MX.sym("w", 2, nf), ca.MX.sym("dw", 2, nf)
    al, da = ca.MX.sym("alpha", n), ca.MX.sym("dalpha", n)
    jw = model.similarity_jacobian(w, al)[0]
    theta, rt, _ = model.similarity_shape(w, al)
    z, dz = ca.vertcat(ca.vec(w), al), ca.vertcat(ca.vec(dw), da)
    sim = ca.Function(
        "cb_sim_dir",
        [w, al, dw, da],
        [ca.jtimes(jw, z, dz), ca.jtimes(theta, z, dz), ca.jtimes(rt, z, dz)],
        ["w", "alpha", "dw", "dalpha"],
        ["d_jac_w", "d_theta", "d_rho_tilde"],
    )
    th, r, dth, dr = (ca.MX.sym(s, n) for s in ("theta", "rt", "dtheta", "drt"))
    js = model.pure_shape_jacobian(th, r, al)[0]
    zs, dzs = ca.vertcat(th, r, al), ca.vertcat(dth, dr, da)
    shape = ca.Function(
        "cb_shape_dir",
        [th, r, al, dth, dr, da],
        [ca.jtimes(js, zs, dzs)],
        ["theta", "rho_tilde", "alpha", "dtheta", "drho_tilde", "dalpha"],
        ["d_jac_state"],
    )
    return sim, shape


def _eig_derivative(a: np.ndarray, da: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of `a` and their derivatives along `da` (simple eigenvalues)."""
    lam, vr = np.linalg.eig(a)
    # the rows of vr^-1 are the left eigenvectors, scaled so that v^H r = 1
    return lam, np.einsum("ij,jk,ki->i", np.linalg.inv(vr), da, vr)


def _blocks(eq: Equilibrium):
    """Index sets of the stability blocks: cycle rows of w, then branch (theta, rt)."""
    g = eq.system.graph
    free = list(GraphStructure.of(g).free)
    cyc = [k for k, i in enumerate(free) if g.tier[i] == 0]
    return [2 * k + d for k in cyc for d in (0, 1)], g.components[0].branch_order


def sensitivity(eq: Equilibrium) -> Sensitivity:
    """Exact first-order sensitivities of an existing isolated equilibrium.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])
    >>> sens = sensitivity(circling(s))
    >>> sens.d_lag_d_alpha[3].round(4).tolist()  # lag 2 (alpha_4 - tau), tau = offset / 3
    [-0.6667, -0.6667, -0.6667, 2.0]
    """
    if not eq.exists or eq.kind == "rectilinear":
        raise CBoptError(
            f"sensitivities need an existing circling or pure-shape equilibrium, not a "
            f"{'missing' if not eq.exists else 'rectilinear (a continuum)'} {eq.kind} one"
        )
    system, n = eq.system, eq.system.n
    structure = GraphStructure.of(system.graph)
    model = model_for_structure(structure)
    alpha = np.asarray(system.alpha, dtype=float)
    w = np.asarray(model.similarity_from_full(eq.full_state()))
    jw, jwa = (np.asarray(m.full()) for m in model.similarity_jacobian(w, alpha))
    dw_da = -np.linalg.solve(jw, jwa) if jw.size else np.zeros((0, n))
    sim, shape = _second_order(structure)
    rows, branches = _blocks(eq)
    sense = math.copysign(1.0, math.sin(alpha[system.graph.components[0].reference] - eq.tau))
    js = np.asarray(model.pure_shape_jacobian(eq.theta, eq.rho_tilde, alpha)[0].full())
    lam_all, d_lam, d_lag = None, [], np.zeros((n, n))
    for k in range(n):
        e = np.zeros(n)
        e[k] = 1.0
        dwk = dw_da[:, k].reshape(w.shape, order="F")
        d_jw, d_th, d_rt = (np.asarray(m.full()) for m in sim(w, alpha, dwk, e))
        d_th, d_rt = d_th.reshape(-1), d_rt.reshape(-1)
        d_js = np.asarray(shape(eq.theta, eq.rho_tilde, alpha, d_th, d_rt, e).full())
        pairs = [(jw[np.ix_(rows, rows)], d_jw[np.ix_(rows, rows)])] if rows else []
        pairs += [(js[np.ix_(i, i)], d_js[np.ix_(i, i)]) for i in ([b, n + b] for b in branches)]
        parts = [_eig_derivative(a, d) for a, d in pairs]
        lam_all = np.concatenate([p[0] for p in parts])
        d_lam.append(np.concatenate([p[1] for p in parts]))
        d_lag[:, k] = sense * (e - d_th)
    lag = np.mod(sense * (alpha - np.asarray(eq.theta) - np.pi), 2 * np.pi)
    transverse, d_transverse = _transverse(model, eq, alpha)
    return Sensitivity(lam_all, np.stack(d_lam, axis=1), lag, d_lag, transverse, d_transverse)


def _transverse(model, eq: Equilibrium, alpha: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kappa-mode eigenvalues (real time) and their derivative in relative mu errors."""
    n = eq.system.n
    kappa, theta, rho, p = (ca.MX.sym(s, n) for s in ("k", "t", "r", "mu"))
    k_dot = model.shape_dynamics(kappa, theta, rho, ca.vertcat(ca.DM(alpha), p))[0]
    diag = ca.diag(ca.jacobian(k_dot, kappa))
    f = ca.Function("cb_transverse", [kappa, theta, rho, p], [diag, ca.jacobian(diag, p)])
    mu = np.asarray(eq.system.mu, dtype=float)
    d, dd = f(alpha, np.asarray(eq.theta), np.asarray(eq.rho_tilde), mu)
    return np.asarray(d.full()).reshape(-1), np.asarray(dd.full()).diagonal() * mu


# ------------------------------------------------------------ continuation
def _continued(system: CBSystem, tau: float) -> Equilibrium | None:
    """The existing pure-shape equilibrium with tau nearest (mod pi) to `tau`.

    Circling is the pure-shape equilibrium with ``tau = 0``, so it is among them.
    """
    m = len(system.graph.components[0].cycle)
    found = [e for e in (pure_shape(system, k) for k in range(m)) if e.exists]
    if not found:
        return None
    return min(found, key=lambda e: abs(math.remainder(float(e.tau) - tau, math.pi)))


def _max_real(system: CBSystem, tau: float) -> tuple[float, float]:
    """Largest non-neutral real part (+inf if gone) and the equilibrium's tau."""
    e = _continued(system, tau)
    if e is None:
        return math.inf, tau
    return stability(e).max_real, float(e.tau)


def stable_alpha_interval(eq: Equilibrium, agent: int, tol: float = 1e-6) -> tuple[float, float]:
    """``(delta_minus, delta_plus)``: alpha errors of `agent` (index) keeping it stable.

    Continuation in steps of `STEP` up to `REACH` on each side; each crossing
    of zero by the largest real part (or the end of the equilibrium) is
    bisected to `tol` rad. A side that stays stable up to `REACH` reports it.
    """
    ends = []
    for side in (-1.0, 1.0):
        lo, tau = 0.0, float(eq.tau)
        hi = None
        while lo < REACH:
            step = min(STEP, REACH - lo)
            r, tau_new = _max_real(_shifted(eq.system, agent, side * (lo + step)), tau)
            if not r < 0:
                hi = lo + step
                break
            lo, tau = lo + step, tau_new
        while hi is not None and hi - lo > tol:
            mid = 0.5 * (lo + hi)
            r, tau_mid = _max_real(_shifted(eq.system, agent, side * mid), tau)
            lo, hi, tau = (mid, hi, tau_mid) if r < 0 else (lo, mid, tau)
        ends.append(side * lo)
    return ends[0], ends[1]


def _shifted(system: CBSystem, agent: int, delta: float) -> CBSystem:
    alpha = list(system.alpha)
    alpha[agent] += delta
    return dataclasses.replace(system, alpha=tuple(alpha))
