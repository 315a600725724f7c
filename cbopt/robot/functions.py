"""CasADi Functions of non-ideal agents, from the one statement of the CB law.

Every Function here comes from `cbopt._law.full_dynamics` with a
`cbopt._law.RobotLaw`, one cached object per graph structure and *options*
(saturation kind, delay on or off, speeds on or off); the values (alphas,
gains, bearing errors, speeds, ``u_max``, delayed bearings) are inputs, so a
Monte-Carlo study or a noisy run segment by segment never rebuilds anything.

Parameter vector ``p`` (length `param_size`), blocks of n values unless noted:
``alpha, mu, e_kappa, e_theta, speed, [u_max] (1), ck (4n), ct (4n)``. With a
delay, the measured kappa of agent i over a segment of normalised time ``s`` in
[0, 1] is the cubic ``ck[i] + ck[n + i] s + ck[2n + i] s^2 + ck[3n + i] s^3``
(likewise theta with ``ct``); the bearing errors are added to it.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import casadi as ca

from .. import _law as law
from .._law import CASADI, RobotLaw
from ..models import GraphStructure

__all__ = [
    "Options",
    "RobotFunctions",
    "param_size",
    "robot_functions",
    "robot_integrator",
    "robot_jacobian",
]


class Options(NamedTuple):
    """Which non-ideal effects a Function has (values are inputs)."""

    saturation: str | None  # "smooth", "hard" or None (no limit)
    delay: bool
    speeds: bool


def param_size(n: int) -> int:
    """Length of the parameter vector ``p`` for n agents."""
    return 13 * n + 1


class RobotFunctions(NamedTuple):
    """The Functions of one structure and `Options`.

    Attributes
    ----------
    dynamics : casadi.Function
        ``(x[3n], p, s) -> xdot[3n]``.
    rates : casadi.Function
        ``(x, p, s) -> u[n], kappa[n], theta[n], kappa_dot[n], theta_dot[n]``:
        applied turn rates and the true shape angles with their rates.
    """

    dynamics: ca.Function
    rates: ca.Function


def _expressions(structure: GraphStructure, options: Options):
    n = structure.n
    x, p, s = ca.SX.sym("x", 3 * n), ca.SX.sym("p", param_size(n)), ca.SX.sym("s")
    block = [p[k * n : (k + 1) * n] for k in range(5)]
    alpha, mu, e_k, e_t, v = block
    u_max = p[5 * n]
    ck, ct = p[5 * n + 1 : 9 * n + 1], p[9 * n + 1 :]
    measured = None
    if options.delay:
        kd, td = (sum(c[j * n : (j + 1) * n] * s**j for j in range(4)) for c in (ck, ct))
        measured = (ca.sin(kd), ca.cos(kd), ca.sin(td), ca.cos(td))
    robot = RobotLaw(
        speed=v if options.speeds else None,
        measured=measured,
        error=(ca.sin(e_k), ca.cos(e_k), ca.sin(e_t), ca.cos(e_t)),
        u_max=u_max if options.saturation else None,
        saturation=options.saturation or "smooth",
    )
    xm = ca.reshape(x, 3, n)
    px, py, phi = xm[0, :].T, xm[1, :].T, xm[2, :].T
    targets = structure.targets
    hx, hy, u, a = law.full_dynamics(
        CASADI, px, py, phi, ca.cos(alpha), ca.sin(alpha), mu, targets, robot
    )
    xdot = ca.reshape(ca.horzcat(hx, hy, u).T, 3 * n, 1)
    v_t = None if robot.speed is None else CASADI.take(v, targets)
    w = law.line_of_sight_rate(a.sin_kappa, a.sin_theta, a.inv_rho, robot.speed, v_t)
    kappa, theta = ca.atan2(a.sin_kappa, a.cos_kappa), ca.atan2(a.sin_theta, a.cos_theta)
    return x, p, s, xdot, u, kappa, theta, w - u, w - CASADI.take(u, targets)


@functools.lru_cache(maxsize=32)
def robot_functions(structure: GraphStructure, options: Options) -> RobotFunctions:
    """The cached `RobotFunctions` of a structure and its options."""
    x, p, s, xdot, u, kappa, theta, k_dot, t_dot = _expressions(structure, options)
    names = ["x", "p", "s"]
    dynamics = ca.Function("cb_robot_dynamics", [x, p, s], [xdot], names, ["xdot"])
    rates = ca.Function(
        "cb_robot_rates",
        [x, p, s],
        [u, kappa, theta, k_dot, t_dot],
        names,
        ["u", "kappa", "theta", "kappa_dot", "theta_dot"],
    )
    return RobotFunctions(dynamics, rates)


@functools.lru_cache(maxsize=32)
def robot_jacobian(structure: GraphStructure, options: Options) -> ca.Function:
    """Exact Jacobian ``(x, p, s) -> d xdot / d x`` of a non-ideal model.

    Refused for the hard saturation (its clip has no derivative at the kink):
    the analysis of a saturated model uses the smooth one.
    """
    if options.saturation == "hard":
        from .model import RobotModelError

        raise RobotModelError("Jacobians are taken of saturation='smooth' only (hard has a kink)")
    x, p, s, xdot, *_ = _expressions(structure, options)
    jac = ca.jacobian(xdot, x)
    return ca.Function("cb_robot_jac", [x, p, s], [jac], ["x", "p", "s"], ["jac_xdot_x"])


@functools.lru_cache(maxsize=32)
def robot_integrator(structure: GraphStructure, options: Options, method) -> ca.Function:
    """CVODES over one segment: ``dx/ds = T f(x, p, s)``, s in [0, 1], output at s = 1.

    The integrator's ``p`` is ``[p; T]`` (`param_size` + 1): one object serves
    every segment and duration.
    """
    n = structure.n
    f = robot_functions(structure, options).dynamics
    x, q, s = ca.SX.sym("x", 3 * n), ca.SX.sym("q", param_size(n) + 1), ca.SX.sym("s")
    ode = q[q.numel() - 1] * f(x, q[: param_size(n)], s)
    return ca.integrator(
        "cb_robot", "cvodes", {"x": x, "p": q, "t": s, "ode": ode}, 0.0, [1.0], method.options(1)
    )
