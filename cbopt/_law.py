"""The CB pursuit law, written once for every back end (private module).

The shape variables of an arc (paper eq. 3), the CB steering law (paper eq. 6)
and the shape dynamics it induces (paper eqs. 2, 7, 8, 11-16) are written here
once, against a tiny *ops* namespace: elementwise arithmetic comes from the
operands themselves, and the namespace adds ``sin``, ``cos``, ``sqrt``,
``atan2``, ``tanh``, ``fmin``, ``fmax`` and a gather ``take(v, idx)``
(``v[idx]`` along the agents). One source then yields

- CasADi expressions (`CASADI`: SX or MX column vectors, one vectorised
  expression over all agents): `cbopt.models.CBModel` builds every model from
  them, among them the full model, the fast right-hand side of `cbopt.rhs`
  (bearing angles hoisted) and their exact Jacobians;
- numpy arrays (`NUMPY`: shape (..., n), gathered along the last axis): the
  numpy twins of `cbopt._shape_numeric` and the safe-step bound of
  `cbopt.sampling`;
- expressions of any other back end with such a namespace (numpy object
  arrays of heyoka expressions support the arithmetic and the gather as they are).

Conventions are those of `cbopt.models`: agent i pursues ``targets[i]`` and every
arc is named by its pursuer; kappa is the angle from i's heading to the line of
sight i -> j, theta (the paper's theta_ji) the angle from j's heading to the line
of sight j -> i, both counter-clockwise; ``rho = |r_j - r_i|``. The bearing angles
enter as ``cos alpha`` and ``sin alpha``, so a back end that evaluates the law
often computes them once.

Variants of the law for non-ideal agents are options of the same functions
(`RobotLaw`, used by `cbopt.robot`): a saturated turn rate (`saturate`),
measured bearings that differ from the true ones (noise or delay, `rotate`),
per-agent speeds (`full_dynamics`, `line_of_sight_rate`). Parameter mismatch
needs no option: it is other values of alpha and mu. Left at their defaults the
options build exactly the ideal expressions.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import casadi as ca
import numpy as np


class NumpyOps:
    """The ops of numpy arrays of shape (..., n): gathers along the last axis."""

    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    sqrt = staticmethod(np.sqrt)
    atan2 = staticmethod(np.arctan2)
    tanh = staticmethod(np.tanh)
    fmin = staticmethod(np.minimum)
    fmax = staticmethod(np.maximum)

    @staticmethod
    def take(v: np.ndarray, idx) -> np.ndarray:
        """``v[..., idx]``."""
        return v[..., np.asarray(idx, dtype=np.intp)]


class CasadiOps:
    """The ops of CasADi SX or MX column vectors."""

    sin = staticmethod(ca.sin)
    cos = staticmethod(ca.cos)
    sqrt = staticmethod(ca.sqrt)
    atan2 = staticmethod(ca.atan2)
    tanh = staticmethod(ca.tanh)
    fmin = staticmethod(ca.fmin)
    fmax = staticmethod(ca.fmax)

    @staticmethod
    def take(v, idx):
        """``v[idx]`` as a column (CasADi returns a row for a 1 x 1 input)."""
        idx = [int(i) for i in idx]
        return ca.reshape(v[idx], len(idx), 1)


NUMPY = NumpyOps()
CASADI = CasadiOps()


class Arcs(NamedTuple):
    """Every arc ``i -> targets[i]`` of a full state (paper eq. 3).

    Attributes
    ----------
    dx, dy
        The arc vector ``r_target - r_i``.
    rho, inv_rho
        Its length and the inverse.
    hx, hy
        The pursuer's unit heading ``(cos phi_i, sin phi_i)`` (its velocity).
    sin_kappa, cos_kappa, sin_theta, cos_theta
        Sines and cosines of the shape angles kappa_i and theta_i.
    """

    dx: Any
    dy: Any
    rho: Any
    inv_rho: Any
    hx: Any
    hy: Any
    sin_kappa: Any
    cos_kappa: Any
    sin_theta: Any
    cos_theta: Any


def arc_vectors(ops, px, py, targets) -> tuple[Any, Any]:
    """``r_target - r_i`` of every arc, as its x and y components."""
    return ops.take(px, targets) - px, ops.take(py, targets) - py


def target_bearing(hxt, hyt, dx, dy, inv_rho) -> tuple[Any, Any]:
    """``(sin theta, cos theta)``: from the target's unit heading to the line of sight back."""
    return (hyt * dx - hxt * dy) * inv_rho, -(hxt * dx + hyt * dy) * inv_rho


def arcs(ops, px, py, phi, targets) -> Arcs:
    """The arcs of positions ``(px, py)`` and headings ``phi`` (radians)."""
    dx, dy = arc_vectors(ops, px, py, targets)
    rho = ops.sqrt(dx * dx + dy * dy)
    inv_rho = 1.0 / rho
    hx, hy = ops.cos(phi), ops.sin(phi)
    sin_kappa = (hx * dy - hy * dx) * inv_rho
    cos_kappa = (hx * dx + hy * dy) * inv_rho
    sin_theta, cos_theta = target_bearing(
        ops.take(hx, targets), ops.take(hy, targets), dx, dy, inv_rho
    )
    return Arcs(dx, dy, rho, inv_rho, hx, hy, sin_kappa, cos_kappa, sin_theta, cos_theta)


def line_of_sight_rate(sin_kappa, sin_theta, inv_rho, speed=None, target_speed=None):
    """``(sin kappa + sin theta) / rho``: the line of sight's turn rate (paper eq. 2).

    With speeds (pursuer ``speed``, its target ``target_speed``; None: unit) it is
    ``(v_i sin kappa + v_j sin theta) / rho``.
    """
    if speed is None:
        return (sin_kappa + sin_theta) * inv_rho
    return (speed * sin_kappa + target_speed * sin_theta) * inv_rho


def steering(
    sin_kappa,
    cos_kappa,
    sin_theta,
    inv_rho,
    cos_alpha,
    sin_alpha,
    mu,
    speed=None,
    target_speed=None,
):
    """The CB law ``u = mu sin(kappa - alpha) + (sin kappa + sin theta)/rho`` (paper eq. 6).

    The turn rate (radians per unit time) that holds the bearing ``kappa = alpha``:
    gain ``mu`` (1 / time) towards the bearing plus the line of sight's own rate
    (with speeds, `line_of_sight_rate`'s).
    """
    bearing = sin_kappa * cos_alpha - cos_kappa * sin_alpha  # sin(kappa - alpha)
    return mu * bearing + line_of_sight_rate(sin_kappa, sin_theta, inv_rho, speed, target_speed)


SATURATIONS = ("smooth", "hard")
"""Turn-rate saturations: ``u_max tanh(u / u_max)`` or ``min(max(u, -u_max), u_max)``."""


def saturate(ops, u, u_max, kind: str = "smooth"):
    """The turn rate ``u`` limited to ``|u| <= u_max`` (radians per unit time).

    ``"smooth"``: ``u_max tanh(u / u_max)`` (differentiable, slope 1 at 0, so
    it also shrinks turn rates below ``u_max``); ``"hard"``: clipped with
    ``fmin``/``fmax`` (exact below ``u_max``, a kink at it).
    """
    if kind == "smooth":
        return u_max * ops.tanh(u / u_max)
    if kind == "hard":
        return ops.fmin(ops.fmax(u, -u_max), u_max)
    raise ValueError(f"saturation must be one of {', '.join(SATURATIONS)}, got {kind!r}")


def rotate(sin_a, cos_a, sin_e, cos_e) -> tuple[Any, Any]:
    """``(sin(a + e), cos(a + e))`` from the sines and cosines of a and e."""
    return sin_a * cos_e + cos_a * sin_e, cos_a * cos_e - sin_a * sin_e


class RobotLaw(NamedTuple):
    """Options of `full_dynamics` for non-ideal agents (every field None: ideal).

    Attributes
    ----------
    speed
        Each agent's speed (length n; None: unit speed).
    measured
        ``(sin kappa_m, cos kappa_m, sin theta_m, cos theta_m)``: the bearings the
        agents measure, in place of the true ones (e.g. delayed values).
    error
        ``(sin e_kappa, cos e_kappa, sin e_theta, cos e_theta)``: measurement
        errors added to the (true or `measured`) bearings by `rotate`.
    u_max, saturation
        Turn-rate limit (radians per unit time) and its kind (`saturate`).
    """

    speed: Any = None
    measured: Any = None
    error: Any = None
    u_max: Any = None
    saturation: str = "smooth"


def full_dynamics(ops, px, py, phi, cos_alpha, sin_alpha, mu, targets, robot=None):
    """Unit-speed closed loop (paper eqs. 1, 6): ``x', y', phi'`` and the arcs.

    `robot` (a `RobotLaw`, None: ideal) makes the agents non-ideal: speeds,
    measured bearings with errors, a saturated turn rate.

    Returns
    -------
    hx, hy, u
        Each agent's velocity (``(cos phi, sin phi)`` at unit speed) and turn rate.
    Arcs
        The shape of every arc (for outputs that share the expressions).
    """
    a = arcs(ops, px, py, phi, targets)
    if robot is None:
        u = steering(a.sin_kappa, a.cos_kappa, a.sin_theta, a.inv_rho, cos_alpha, sin_alpha, mu)
        return a.hx, a.hy, u, a
    return (*_robot_dynamics(ops, a, cos_alpha, sin_alpha, mu, targets, robot), a)


def _robot_dynamics(ops, a: Arcs, cos_alpha, sin_alpha, mu, targets, robot: RobotLaw):
    """Velocity and turn rate of non-ideal agents (`full_dynamics` with a `RobotLaw`)."""
    s_k, c_k, s_t, c_t = robot.measured or (a.sin_kappa, a.cos_kappa, a.sin_theta, a.cos_theta)
    if robot.error is not None:
        s_ek, c_ek, s_et, c_et = robot.error
        (s_k, c_k), (s_t, _) = rotate(s_k, c_k, s_ek, c_ek), rotate(s_t, c_t, s_et, c_et)
    v = robot.speed
    v_t = None if v is None else ops.take(v, targets)
    u = steering(s_k, c_k, s_t, a.inv_rho, cos_alpha, sin_alpha, mu, v, v_t)
    if robot.u_max is not None:
        u = saturate(ops, u, robot.u_max, robot.saturation)
    hx, hy = (a.hx, a.hy) if v is None else (v * a.hx, v * a.hy)
    return hx, hy, u


def shape_rates(ops, sin_k, cos_k, sin_t, cos_t, inv_rho, cos_alpha, sin_alpha, mu, targets):
    """``kappa', theta', rho'`` of every arc in real time (paper eqs. 2, 7).

    ``kappa_i' = w_i - u_i``, ``theta_i' = w_i - u_target(i)`` with ``w`` the line
    of sight's rate, ``rho_i' = -(cos kappa_i + cos theta_i)``.
    """
    w = line_of_sight_rate(sin_k, sin_t, inv_rho)
    u = steering(sin_k, cos_k, sin_t, inv_rho, cos_alpha, sin_alpha, mu)
    return w - u, w - ops.take(u, targets), -(cos_k + cos_t)


def manifold_rates(ops, sin_t, cos_t, inv_rho, cos_alpha, sin_alpha, targets):
    """``theta', rho'`` on the CB manifold ``kappa = alpha`` (paper eqs. 8, 11).

    `shape_rates` at ``kappa = alpha``: the bearing term of `steering` vanishes
    (exactly), so ``u = w`` and the gains drop out.
    """
    _, theta_dot, rho_dot = shape_rates(
        ops, sin_alpha, cos_alpha, sin_t, cos_t, inv_rho, cos_alpha, sin_alpha, 0.0, targets
    )
    return theta_dot, rho_dot


def rescaled_rates(ops, theta_dot, rho_tilde, rho_dot, component, references):
    """Rates in each component's rescaled time tau (paper eqs. 12-16).

    From the rates of `manifold_rates` evaluated at the scale-free lengths
    ``rho_tilde`` (reference arcs 1): ``theta' `` as it is, ``rho_tilde_i' =
    rho_i' - rho_tilde_i rho_ref'`` and ``lambda' = rho_ref'`` (``lambda = ln
    rho_ref``), per component.
    """
    ref_rate = ops.take(rho_dot, references)
    return theta_dot, rho_dot - rho_tilde * ops.take(ref_rate, component), ref_rate


def manifold_heading(ex, ey, cos_alpha, sin_alpha) -> tuple[Any, Any]:
    """Unit velocity on the CB manifold: the line of sight ``(ex, ey)`` turned by -alpha."""
    return cos_alpha * ex + sin_alpha * ey, -sin_alpha * ex + cos_alpha * ey


def similarity_shape(ops, wx, wy, cos_alpha, sin_alpha, targets):
    """Shape of similarity coordinates ``w`` (all n agents) on the CB manifold.

    Returns
    -------
    sin_theta, cos_theta, rho_tilde, vx, vy
        theta and the arc lengths in the reference arc's unit, and each agent's
        unit velocity in the similarity frame (`manifold_heading`).
    """
    dx, dy = arc_vectors(ops, wx, wy, targets)
    r = ops.sqrt(dx * dx + dy * dy)
    inv_r = 1.0 / r
    vx, vy = manifold_heading(dx * inv_r, dy * inv_r, cos_alpha, sin_alpha)
    sin_t, cos_t = target_bearing(ops.take(vx, targets), ops.take(vy, targets), dx, dy, inv_r)
    return sin_t, cos_t, r, vx, vy


def similarity_rates(ops, wx, wy, cos_alpha, sin_alpha, targets, references, component):
    """Rates of every agent's similarity coordinates on the CB manifold, rescaled time.

    From all n similarity coordinates ``(wx, wy)`` (reference agents at 0,
    their targets at 1): ``w_i' = v_i - v_ref - w_i (v_ref_target - v_ref)``
    (complex product), per component, with ``v`` the unit velocities of
    `similarity_shape` (whose outputs are returned too).

    Returns
    -------
    wdx, wdy
        ``w'`` of every agent (zero for the fixed ones).
    delta_x, delta_y
        ``v_ref_target - v_ref`` per component: ``lambda' = d ln rho_ref / d tau``
        and the reference arc's turn rate.
    sin_t, cos_t, r, vx, vy
        `similarity_shape`.
    """
    sin_t, cos_t, r, vx, vy = similarity_shape(ops, wx, wy, cos_alpha, sin_alpha, targets)
    take = ops.take
    rt2 = [targets[k] for k in references]
    delta_x = take(vx, rt2) - take(vx, references)
    delta_y = take(vy, rt2) - take(vy, references)
    ddx, ddy = take(delta_x, component), take(delta_y, component)
    wdx = vx - take(take(vx, references), component) - (wx * ddx - wy * ddy)
    wdy = vy - take(take(vy, references), component) - (wx * ddy + wy * ddx)
    return wdx, wdy, delta_x, delta_y, sin_t, cos_t, r, vx, vy
