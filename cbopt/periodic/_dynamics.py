"""Closed forms and reduced dynamics of eq. halfPiDynamics (`cbopt.periodic`).

Private module: import these names from `cbopt.periodic`, whose docstring holds the
conventions. It holds the closed forms of the corrected theorem (docs: theory, 'Periodic orbits'):
`Centre`, `conserved_quantity`, `centre` and the separatrix's collision time; the
validated set-up of a ``+-pi/2`` branch agent on a circling cycle (``ALPHA_TOL``);
and `branch_dynamics_2d`, that agent's row of `CBModel.pure_shape_dynamics` with
every other arc frozen at the circling equilibrium.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import NamedTuple

import casadi as ca
import numpy as np

from .._law import line_of_sight_rate
from ..angles import wrap
from ..equilibria import circling
from ..errors import ParameterError
from ..graph import Label, PursuitGraph
from ..models import model_for
from ..system import CBSystem

ALPHA_TOL = 1e-12  # how close alpha_b must be to +-pi/2 (radians)


# ------------------------------------------------------------------ closed forms
class Centre(NamedTuple):
    """The centre of eq. halfPiDynamics (eigenvalues with ``|sin alpha_ref|``, corrected).

    Attributes
    ----------
    theta, rho_tilde : float
        Location ``(sign pi/2, 1/|sin alpha_ref|)`` (radians, scale-free).
    eigenvalues : ndarray, shape (2,)
        ``+-j sqrt(2) |sin alpha_ref|`` (1/tau).
    energy : float
        ``E`` at the centre, ``1/|sin alpha_ref|`` (the librations' upper bound).
    period_tau : float
        Small-amplitude period ``2 pi / (sqrt(2) |sin alpha_ref|)`` in tau.
    """

    theta: float
    rho_tilde: float
    eigenvalues: np.ndarray
    energy: float
    period_tau: float


def _check_sign(sign: int) -> int:
    if sign not in (1, -1):
        raise ParameterError(
            f"sign must be +1 (alpha_b = pi/2) or -1 (alpha_b = -pi/2), got {sign}"
        )
    return int(sign)


def conserved_quantity(
    theta: float | np.ndarray,
    rho_tilde: float | np.ndarray,
    alpha_ref: float,
    sign: int = 1,
) -> np.ndarray:
    """Conserved quantity E (or its mirror E-) of eq. halfPiDynamics.

    ``E = rho_tilde (1 + sign sin theta) - sign rho_tilde^2 sin alpha_ref``
    (paper eq. halfPiDynamics_CONSRVD_qty for ``sign = +1``; the mirror
    ``E- = rho_tilde (1 - sin theta) + rho_tilde^2 sin alpha_ref`` for ``sign = -1``).

    Parameters
    ----------
    theta : float or array_like
        The branch arc's theta (radians).
    rho_tilde : float or array_like
        Its length over the reference arc's (scale-free).
    alpha_ref : float
        Bearing angle of the reference agent (the paper's alpha_1, radians).
    sign : {+1, -1}
        ``+1`` for ``alpha_b = pi/2``, ``-1`` for ``alpha_b = -pi/2``.

    Returns
    -------
    ndarray
        E, broadcast over the inputs (dimensionless).

    Examples
    --------
    >>> import math
    >>> float(conserved_quantity(math.pi / 2, 2.0, math.pi / 6))
    2.0
    """
    s = _check_sign(sign)
    th, rt = np.asarray(theta, dtype=float), np.asarray(rho_tilde, dtype=float)
    return rt * (1.0 + s * np.sin(th)) - s * rt**2 * math.sin(alpha_ref)


def centre(alpha_ref: float, sign: int = 1) -> Centre | None:
    """The centre of eq. halfPiDynamics, or None when there is none.

    Exists iff ``sign sin(alpha_ref) > 0`` (paper: ``sin alpha_1 > 0`` for
    ``alpha_n = pi/2``). The eigenvalues are ``+-j sqrt(2)|sin alpha_1|`` (the paper
    prints them without the absolute value, which the mirror case ``sign = -1`` needs).

    Parameters
    ----------
    alpha_ref : float
        Bearing angle of the reference agent (radians).
    sign : {+1, -1}
        ``+1`` for ``alpha_b = pi/2``, ``-1`` for ``alpha_b = -pi/2``.

    Returns
    -------
    Centre or None

    Examples
    --------
    >>> import math
    >>> c = centre(math.pi / 6)
    >>> round(c.theta, 4), round(c.rho_tilde, 4), round(c.period_tau, 4)
    (1.5708, 2.0, 8.8858)
    >>> centre(-math.pi / 6) is None
    True
    """
    s = _check_sign(sign)
    sigma = s * math.sin(alpha_ref)
    if sigma <= 0.0:
        return None
    omega = math.sqrt(2.0) * sigma
    return Centre(
        s * math.pi / 2,
        1.0 / sigma,
        np.array([1j * omega, -1j * omega]),
        1.0 / sigma,
        2.0 * math.pi / omega,
    )


def separatrix_tau(theta0: float, sigma: float, sign: int, rho_tilde: float = 0.0) -> float:
    """Tau at which the E = 0 orbit from theta0 reaches `rho_tilde` (0: collision).

    On ``E = 0``: ``rho_tilde = (1 + sign sin theta)/sigma`` and ``theta' = -sign sigma``
    (docs: theory, 'The colliding orbit E = 0'), so collision (``theta = -sign pi/2``) comes at
    ``tau = mod(sign theta0 + pi/2, 2 pi)/sigma``.
    """
    tau_c = math.fmod(sign * theta0 + math.pi / 2 + 4 * math.pi, 2 * math.pi) / sigma
    return tau_c - math.acos(max(-1.0, 1.0 - sigma * rho_tilde)) / sigma


# --------------------------------------------------------------- the set-up
@dataclass(frozen=True)
class BranchSetup:
    """Validated indices and the circling values that b's equations see."""

    b: int
    target: int
    sign: int
    alpha_ref: float
    theta_eq: tuple[float, ...]  # every arc's theta (b's entry unused)
    rho_eq: tuple[float, ...]  # every arc's rho_tilde (b's entry unused)
    arc_term: float  # (sin alpha_j + sin theta_j)/rho_tilde_j of b's target j

    @property
    def sigma(self) -> float:
        return self.sign * math.sin(self.alpha_ref)


def _upstream(system: CBSystem, b: int) -> tuple[CBSystem, list[int]]:
    """The cycle of b's component plus the chain from b's target to it (labels kept)."""
    g = system.graph
    keep = set(g.components[g.component_of[b]].cycle)
    j = g.targets[b]
    while j not in keep:
        keep.add(j)
        j = g.targets[j]
    idx = sorted(keep)
    pos = {i: k for k, i in enumerate(idx)}
    graph = PursuitGraph(tuple(g.labels[i] for i in idx), tuple(pos[g.targets[i]] for i in idx))
    sub = CBSystem(graph, tuple(system.alpha[i] for i in idx), tuple(system.mu[i] for i in idx))
    return sub, idx


@functools.lru_cache(maxsize=128)
def branch_setup(system: CBSystem, label: Label) -> BranchSetup:
    g = system.graph
    b = g.index(label)
    if g.tier[b] == 0:
        raise ParameterError(
            f"agent {label} is on the cycle; the periodic-orbit analysis needs a branch "
            "agent (tier >= 1) pursuing the circling collective"
        )
    a_b = float(wrap(system.alpha[b]))
    if abs(abs(a_b) - math.pi / 2) > ALPHA_TOL:
        raise ParameterError(
            f"alpha of agent {label} is {a_b:.12g} rad; the periodic-orbit analysis needs "
            f"alpha = +-pi/2 (to {ALPHA_TOL:g} rad)"
        )
    sign = 1 if a_b > 0 else -1
    sub, idx = _upstream(system, b)
    eq = circling(sub)
    if not eq.exists:
        raise ParameterError(
            f"agent {label}'s cycle is not circling (the analysis needs a circling "
            f"equilibrium of the agents it follows): {eq.reason}"
        )
    alpha = np.asarray(system.alpha, dtype=float)
    theta = np.pi - alpha
    rho = np.ones(g.n)
    theta[idx] = eq.theta
    rho[idx] = eq.rho_tilde
    ref = g.components[g.component_of[b]].reference
    j = g.targets[b]
    arc = line_of_sight_rate(math.sin(alpha[j]), math.sin(theta[j]), 1.0 / rho[j])
    return BranchSetup(b, j, sign, float(wrap(alpha[ref])), tuple(theta), tuple(rho), arc)


@functools.lru_cache(maxsize=128)
def branch_dynamics_2d(system: CBSystem, label: Label) -> ca.Function:
    """Reduced dynamics of a +-pi/2 branch agent on a circling cycle (eq. halfPiDynamics).

    Every other arc is frozen at the circling equilibrium (corrected Prop 3.1(2))
    and agent `label`'s row of `CBModel.pure_shape_dynamics` is kept, so the
    result is the paper's eq. halfPiDynamics with alpha_1 = alpha_ref (mirror
    form for ``alpha_b = -pi/2``). Built once per (system, label).

    Parameters
    ----------
    system : CBSystem
        The system; its cycle must be circling.
    label : Label
        A branch agent with ``alpha = +-pi/2`` (to 1e-12).

    Returns
    -------
    casadi.Function
        ``branch_dynamics_2d(z=[theta, rho_tilde]) -> z_dot`` (derivatives in tau).

    Raises
    ------
    ParameterError
        If `label` is a cycle agent, its alpha is not +-pi/2 or its cycle is not circling.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, math.pi / 2])
    >>> f = branch_dynamics_2d(s, 3)
    >>> f([0.0, 0.5]).T  # theta' = 1/0.5 - 2 sin(pi/3), rho' = -cos(0)
    DM([[0.267949, -1]])
    """
    st = branch_setup(system, label)
    z = ca.SX.sym("z", 2)
    theta = ca.SX(ca.DM(st.theta_eq))
    rho = ca.SX(ca.DM(st.rho_eq))
    theta[st.b] = z[0]
    rho[st.b] = z[1]
    th_dot, rt_dot, _ = model_for(system.graph).pure_shape_dynamics(theta, rho, ca.DM(system.alpha))
    zdot = ca.vertcat(th_dot[st.b], rt_dot[st.b])
    return ca.Function("branch_dynamics_2d", [z], [zdot], ["z"], ["z_dot"])
