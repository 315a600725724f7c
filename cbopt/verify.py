"""Numerical confirmation of analytic equilibria.

Two independent checks of an `Equilibrium`:

1. **Simulation**: build the full state, simulate the full model briefly with
   tight tolerances and measure how far the scale-free shape (theta of every arc,
   rho / rho_ref) drifts.
2. **Rootfinder**: perturb the equilibrium's similarity coordinates and let a
   CasADi rootfinder (Newton on ``w_dot(w) = 0``, exact Jacobian) find it again.
   Rectilinear equilibria form a continuum (singular Jacobian), so there the
   rootfinder is IPOPT on ``min |w_dot|^2`` and the comparison uses the angles
   only (the side lengths are free within the closure cone).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ._results import read_only
from .angles import wrap
from .equilibria import Equilibrium
from .models import GraphStructure, model_for, model_for_structure
from .simulate import simulate

__all__ = [
    "Verification",
    "verify",
]


@dataclass(frozen=True)
class Verification:
    """Outcome of `verify`.

    Attributes
    ----------
    shape_drift : float
        Max ``|change|`` of (theta, rho_tilde) over the simulation.
    horizon : float
        Simulated rescaled time tau (the real time is ``(exp(l tau) - 1)/l`` with
        ``l = lambda_dot``, reference arc of length 1 at the start).
    root_error : float
        Distance from the rootfinder's solution to the analytic equilibrium, in
        (theta, rho_tilde) (angles only for rectilinear).
    root_residual : float
        Max ``|w_dot|`` at the rootfinder's solution.
    root_method : str
    ok : bool
        Both checks within `tol`.
    """

    shape_drift: float
    horizon: float
    root_error: float
    root_residual: float
    root_method: str
    ok: bool

    @property
    def success(self) -> bool:
        """Whether both checks hold (`ok`)."""
        return self.ok

    @property
    def message(self) -> str:
        """Both checks in one sentence."""
        return (
            f"{'confirmed' if self.ok else 'not confirmed'}: shape drift {self.shape_drift:.2e} "
            f"over tau = {self.horizon:g}, rootfinder ({self.root_method}) "
            f"{self.root_error:.2e} from the equilibrium (residual {self.root_residual:.2e})"
        )

    @property
    def stats(self) -> Mapping:
        """The numbers behind `ok` (every field), read-only."""
        return read_only(dict(self.__dict__))

    def as_dict(self) -> dict:
        """JSON form."""
        return dict(self.__dict__)


def verify(
    eq: Equilibrium,
    horizon: float = 3.0,
    perturbation: float = 1e-3,
    tol: float = 1e-8,
    seed: int = 0,
) -> Verification:
    """Confirm an existing equilibrium by simulation and by a rootfinder.

    Parameters
    ----------
    eq : Equilibrium
    horizon : float
        Rescaled time tau to simulate (spirals change size by ``exp(lambda_dot tau)``).
    perturbation : float
        Size of the random perturbation of the rootfinder's initial guess.
    tol : float
        Threshold for `ok`.
    seed : int
        Seed of the perturbation.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> verify(circling(s)).ok
    True
    """
    drift = _simulated_drift(eq, horizon)
    err, res, method = _rootfind(eq, perturbation, seed)
    return Verification(drift, horizon, err, res, method, drift < tol and err < 1e-6 and res < tol)


def _simulated_drift(eq: Equilibrium, horizon: float) -> float:
    x0 = eq.full_state()
    lam = eq.lambda_dot
    t_final = horizon if abs(lam) < 1e-12 else float(np.expm1(lam * horizon) / lam)
    t = np.linspace(0.0, t_final, 51)
    traj = simulate(eq.system, x0, t, rtol=1e-12, atol=1e-12, collision_distance=1e-9)
    if traj.status != "success":
        return float("inf")
    ref = eq.system.graph.components[0].reference
    rt = traj.rho / traj.rho[:, [ref]]
    d_theta = np.abs(wrap(traj.theta - eq.theta[None, :]))
    d_rho = np.abs(rt - eq.rho_tilde[None, :])
    return float(max(d_theta.max(), d_rho.max()))


def _residual(structure: GraphStructure):
    """Symbols ``w`` (vec), ``alpha`` and the residual ``vec(w_dot)``."""
    model = model_for_structure(structure)
    nf = structure.free.size
    w = ca.MX.sym("w", 2 * nf)
    alpha = ca.MX.sym("alpha", structure.n)
    return w, alpha, ca.vec(model.similarity_dynamics(ca.reshape(w, 2, nf), alpha)[0])


@functools.lru_cache(maxsize=32)
def _newton(structure: GraphStructure) -> ca.Function:
    w, alpha, res = _residual(structure)
    g = ca.Function("cb_equilibrium_residual", [w, alpha], [res], ["w", "alpha"], ["res"])
    return ca.rootfinder(
        "cb_equilibrium", "newton", g, {"abstol": 1e-13, "max_iter": 100, "error_on_fail": False}
    )


@functools.lru_cache(maxsize=32)
def _least_squares(structure: GraphStructure) -> ca.Function:
    w, alpha, res = _residual(structure)
    nlp = {"x": w, "p": alpha, "f": ca.sumsqr(res)}
    opts = {
        "ipopt.print_level": 0,
        "print_time": False,
        "ipopt.tol": 1e-16,
        "ipopt.sb": "yes",
        "error_on_fail": False,
    }
    return ca.nlpsol("cb_equilibrium_ls", "ipopt", nlp, opts)


def _rootfind(eq: Equilibrium, perturbation: float, seed: int) -> tuple[float, float, str]:
    system = eq.system
    model = model_for(system.graph)
    structure = model.structure
    nf = structure.free.size
    if nf == 0:  # a bare 2-cycle: the shape is a single point
        return 0.0, 0.0, "none (no free shape coordinates)"
    alpha = np.asarray(system.alpha)
    w_star = np.asarray(model.similarity_from_full(eq.full_state())).reshape(-1, order="F")
    rng = np.random.default_rng(seed)
    guess = w_star + perturbation * rng.standard_normal(w_star.size)
    rect = eq.kind == "rectilinear"
    if rect:
        w = np.asarray(_least_squares(structure)(x0=guess, p=alpha)["x"]).ravel()
        method = "ipopt least squares (continuum)"
    else:
        w = np.asarray(_newton(structure)(guess, alpha)).ravel()
        method = "newton"
    wm = w.reshape(2, nf, order="F")
    residual = float(np.max(np.abs(np.asarray(model.similarity_dynamics(wm, alpha)[0]))))
    theta, rt, _ = model.similarity_shape(wm, alpha)
    theta, rt = np.asarray(theta).ravel(), np.asarray(rt).ravel()
    err = float(np.max(np.abs(wrap(theta - eq.theta))))
    if not rect:
        err = max(err, float(np.max(np.abs(rt - eq.rho_tilde))))
    return err, residual, method
