"""Special solutions of CB pursuit on any graph: existence, values, stations.

For each weakly connected component (cycle of m >= 2 agents plus branches and
chains of any depth) this module gives, with the corrected conditions (docs:
theory, 'Equilibria'):

- the **rectilinear** relative equilibrium (Prop 3.1(1), corrected): all headings
  equal; exists iff some side lengths ``rho_i > 0`` close the cycle,
  ``sum_i rho_i exp(j alpha_i) = 0``. Then ``theta_i = pi + alpha_i`` for every arc,
  and the side lengths form a cone (the continuum), of which one representative
  is reported together with the continuum's dimension;
- the **circling** relative equilibrium (Prop 3.1(2), corrected): every
  ``sin(alpha_i)`` (cycle and branches) of one sign and the cycle's alphas summing
  to ``k pi``. ``theta_i = pi - alpha_i``, ``rho_tilde_i = sin(alpha_i)/sin(alpha_ref)``,
  all agents on one circle of radius ``rho_ref / (2 |sin alpha_ref|)``, each trailing
  its target by the central angle ``2 |alpha_i|``;
- the **pure-shape** equilibria (Prop 3.2, extended to every branch and chain):
  ``tau_k = (sum_cycle alpha_i - k pi)/m`` for ``k = 0..m-1``; exists iff every
  ``sin(alpha_i - tau_k)`` has one sign; ``theta_i = pi - alpha_i + 2 tau_k``,
  ``rho_tilde_i = sin(alpha_i - tau_k)/sin(alpha_ref - tau_k)`` and
  ``lambda' = 2 sin(tau_k) sin(alpha_ref - tau_k)`` (= d rho_ref/dt).

Alphas are wrapped to (-pi, pi] before ``k`` is counted (``k`` depends on the
representation; equilibria are identified by ``tau mod pi``). Lags and phases are
in [0, 2 pi), measured along the direction of motion.

Tolerances
----------
Every degeneracy test uses the one angle tolerance `ANGLE_TOL` (radians), on the
quantity whose scale does not grow with the formation:

- **the sum rule** (circling): the cycle circles iff ``|tau_c| <= ANGLE_TOL`` with
  ``tau_c = (sum_cycle alpha_i - k pi)/m`` for the nearest ``k``, i.e. iff the sum
  misses ``k pi`` by at most ``m ANGLE_TOL`` (relative to the m angles summed, whose
  round-off grows like m). A pure-shape equilibrium is the circling one
  (``details["same_as_circling"]``) by the same test on its own tau, so the two
  never disagree; circling reports the computed ``offset`` (``sum - k pi``) and
  ``lambda_dot_computed`` (``2 sin(tau_c) sin(alpha_ref - tau_c)``, the growth rate
  the pure-shape formula gives) so a near-degenerate case shows how near it is;
- **a degenerate station**: ``|sin(alpha_i - tau)| <= ANGLE_TOL`` (``tau = tau_c``
  for circling) puts agent i on its target (``rho_tilde_i = 0``); the sine is
  already scale-free (at most 1), so the test is absolute;
- **the half-plane rule** (rectilinear): bearings close the cycle iff the largest
  circular gap is below ``pi - ANGLE_TOL``, or they are collinear (every
  ``|sin(alpha_i - alpha_ref)| <= ANGLE_TOL``) with a gap of at most
  ``pi + ANGLE_TOL`` (both directions present).
"""

from __future__ import annotations

import math

import numpy as np

from ._equilibrium_types import Equilibrium as Equilibrium
from ._equilibrium_types import Station as Station
from ._law import NUMPY
from .angles import format_angle, wrap
from .errors import ParameterError
from .graph import PursuitGraph
from .system import CBSystem

__all__ = [
    "ANGLE_TOL",
    "KINDS",
    "TOL",
    "Equilibrium",
    "Station",
    "branch_sweep_shapes",
    "circling",
    "component_system",
    "equilibria",
    "pure_shape",
    "pure_shape_station",
    "pure_shape_tau",
    "rectilinear",
    "station_signs",
]

KINDS = ("rectilinear", "circling", "pure_shape")
ANGLE_TOL = 1e-9
"""The one degeneracy tolerance (radians) of every existence test (module docstring)."""
TOL = ANGLE_TOL  # the name other modules import for the station sign test


def equilibria(system: CBSystem) -> tuple[Equilibrium, ...]:
    """Every special solution of every component of `system`.

    For each component, in order: the rectilinear equilibrium, the circling
    equilibrium, then the pure-shape equilibria for ``k = 0..m-1`` (each with
    ``exists`` and, if not, ``reason``).

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> [(e.kind, e.k, e.exists) for e in equilibria(s)][:2]
    [('rectilinear', None, False), ('circling', 1, True)]
    >>> round(math.degrees(equilibria(s)[1].stations[4].lag))
    60
    """
    out: list[Equilibrium] = []
    for c in range(len(system.graph.components)):
        sub = component_system(system, c)
        out.append(rectilinear(sub, c))
        out.append(circling(sub, c))
        m = len(sub.graph.components[0].cycle)
        out.extend(pure_shape(sub, kk, c) for kk in range(m))
    return tuple(out)


def component_system(system: CBSystem, component: int) -> CBSystem:
    """The sub-system of one weakly connected component (labels kept)."""
    graph = system.graph
    if graph.is_connected:
        return system
    agents = graph.components[component].agents
    return CBSystem(
        graph.subgraph(component),
        tuple(system.alpha[i] for i in agents),
        tuple(system.mu[i] for i in agents),
    )


# --------------------------------------------------------------- helpers
def _cycle(system: CBSystem) -> tuple[np.ndarray, np.ndarray]:
    comp = system.graph.components[0]
    alpha = wrap(np.asarray(system.alpha, dtype=float))
    return np.asarray(comp.cycle), alpha


def _stations(system: CBSystem, theta: np.ndarray, rt: np.ndarray, lags=None) -> dict:
    g = system.graph
    out = {}
    for i, lab in enumerate(g.labels):
        lag = lag_ref = None
        if lags is not None:
            lag, lag_ref = float(lags[0][i]), float(lags[1][i])
        out[lab] = Station(
            lab, g.label(g.targets[i]), float(wrap(theta[i])), float(rt[i]), lag, lag_ref, g.tier[i]
        )
    return out


def station_signs(sines, reference: int):
    """Which stations exist: ``sin(alpha_i - tau)`` beyond `ANGLE_TOL`, reference's sign.

    The existence test of the circling (``tau = tau_c``) and pure-shape stations
    (module docstring): per agent, true (1) where ``|sin(alpha_i - tau)| >
    ANGLE_TOL`` with the sign of the reference agent's. Elementwise, so `sines`
    may be a numpy array or a CasADi SX vector (then the result is an SX vector
    of 0 and 1, e.g. for compiled maps).

    Examples
    --------
    >>> station_signs(np.array([0.5, 0.2, -0.1]), 0).tolist()
    [True, True, False]
    """
    return (sines * sines[reference] > 0) * (abs(sines) > ANGLE_TOL)


def pure_shape_tau(total: float, k: int, m: int) -> float:
    """``tau_k = (sum_cycle alpha - k pi) / m`` of an m-cycle whose alphas sum to `total`."""
    return (total - k * math.pi) / m


def pure_shape_station(alpha, tau, reference: int, ops):
    """Unwrapped theta, ``sin(alpha_i - tau)`` and rho_tilde of the pure-shape stations.

    ``theta_i = pi - alpha_i + 2 tau``, ``rho_tilde_i = sin(alpha_i - tau) /
    sin(alpha_ref - tau)`` (Prop 3.2, every branch and chain agent; circling is
    ``tau = 0``). `ops` provides ``sin`` (numpy, or CasADi for symbolic alphas).
    """
    sines = ops.sin(alpha - tau)
    return math.pi - alpha + 2.0 * tau, sines, sines / sines[reference]


def _sign_failure(system: CBSystem, s: np.ndarray, what: str) -> str:
    """Name the first agent that fails `station_signs` (its value in `s`), or ''."""
    g = system.graph
    ref = g.components[0].reference
    ok = station_signs(s, ref)
    if not ok[ref]:
        return f"{what} of the reference agent {g.label(ref)} is zero"
    for i in g.depth_order:
        if ok[i]:
            continue
        if abs(s[i]) <= ANGLE_TOL:
            return f"{what} of agent {g.label(i)} is zero (degenerate station)"
        return (
            f"{what} of agent {g.label(i)} ({s[i]:+.4g}) has the opposite sign to the "
            f"reference agent {g.label(ref)}'s ({s[ref]:+.4g})"
        )
    return ""


# ----------------------------------------------------------- rectilinear
def rectilinear(system: CBSystem, component: int = 0) -> Equilibrium:
    """The rectilinear relative equilibrium of a connected system (corrected Prop 3.1(1)).

    See the theory chapter, 'Rectilinear relative equilibria' (the printed
    condition ``alpha_i = pi + alpha_(i-1)`` cannot hold for odd m).

    Exists iff the unit vectors ``exp(j alpha_i)`` of the cycle do not lie in a
    closed half-plane, or are collinear with both directions present.
    """
    cyc, alpha = _cycle(system)
    g = system.graph
    ang = np.sort(np.mod(alpha[cyc], 2 * np.pi))
    gaps = np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))
    largest = float(gaps.max())
    vec = np.vstack([np.cos(alpha[cyc]), np.sin(alpha[cyc])])
    collinear = bool(np.max(np.abs(np.sin(alpha[cyc] - alpha[cyc[0]]))) <= ANGLE_TOL)
    ok = largest < np.pi - ANGLE_TOL or (collinear and largest <= np.pi + ANGLE_TOL)
    if not ok:
        j = int(np.argmax(gaps))
        return Equilibrium(
            kind="rectilinear",
            k=None,
            exists=False,
            reason=f"the cycle's bearing directions exp(j alpha) lie in a closed half-plane "
            f"(largest gap {format_angle(largest)} >= 180 deg after "
            f"{format_angle(float(ang[j]))}): no side lengths close the cycle with all "
            "headings equal",
            system=system,
            component=component,
        )
    rho_cycle = _closure_lengths(vec)
    n = g.n
    rt = np.ones(n)
    rt[cyc] = rho_cycle / rho_cycle[0]
    theta = wrap(np.pi + alpha)
    rank = 1 if collinear else 2
    details = {
        "continuum_dim": len(cyc) - rank - 1 + (n - len(cyc)),
        "collinear": collinear,
        "cycle_continuum_dim": len(cyc) - rank - 1,
    }
    return Equilibrium(
        kind="rectilinear",
        k=None,
        exists=True,
        reason="",
        system=system,
        component=component,
        theta=theta,
        rho_tilde=rt,
        stations=_stations(system, theta, rt),
        details=details,
    )


def _closure_lengths(vec: np.ndarray) -> np.ndarray:
    """Strictly positive rho with ``vec @ rho = 0`` (a point inside the closure cone).

    The least-squares projection of all-ones onto the null space is used when it
    is positive (the common case, e.g. 1:2:1 for Fig 2a); otherwise the max-min
    linear program ``max t s.t. vec @ rho = 0, rho >= t, sum(rho) = m`` is solved
    with IPOPT.
    """
    m = vec.shape[1]
    ones = np.ones(m)
    rho = ones - np.linalg.pinv(vec) @ (vec @ ones)
    if rho.min() > 1e-6 * rho.max():
        return rho
    import casadi as ca

    opti = ca.Opti()
    r = opti.variable(m)
    t = opti.variable()
    opti.minimize(-t)
    opti.subject_to(ca.mtimes(ca.DM(vec), r) == 0)
    opti.subject_to(r >= t)
    opti.subject_to(ca.sum1(r) == m)
    opti.subject_to(t <= 1)
    opti.set_initial(r, np.maximum(rho, 0.0))
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "sb": "yes", "tol": 1e-12})
    sol = opti.solve_limited()
    return np.asarray(sol.value(r), dtype=float).ravel()


# -------------------------------------------------------------- circling
def circling(system: CBSystem, component: int = 0) -> Equilibrium:
    """The circling relative equilibrium of a connected system (corrected Prop 3.1(2)).

    The cycle's alphas sum to ``k pi``, not 0, and every agent trails its
    target by ``2 |alpha_i|`` (docs: theory, 'Circling relative equilibria'
    and 'Stations and lags').

    Exists iff the sum rule holds (``|tau_c| <= ANGLE_TOL``, module docstring) and
    every ``sin(alpha_i - tau_c)`` has the reference agent's sign. ``details`` adds
    the computed ``offset`` (``sum_cycle alpha - k pi``, rad) and
    ``lambda_dot_computed`` (the growth rate at that offset, within the tolerance
    of the reported ``lambda_dot = 0``).

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12 + 2e-9])
    >>> e = circling(s)
    >>> e.exists, f"{e.details['offset']:.1e}", f"{e.details['lambda_dot_computed']:.2e}"
    (True, '2.0e-09', '1.15e-09')
    """
    cyc, alpha = _cycle(system)
    g = system.graph
    m = len(cyc)
    k, off, tau_c = _sum_rule(alpha[cyc])
    summed = abs(tau_c) <= ANGLE_TOL
    # the signs pure_shape tests at this tau (identical when the sum rule holds)
    failure = _sign_failure(system, np.sin(alpha - tau_c if summed else alpha), "sin(alpha)")
    if failure:
        return Equilibrium("circling", None, exists=False, reason=failure, system=system,
                           component=component)  # fmt: skip
    if not summed or not 1 <= abs(k) <= m - 1:
        return Equilibrium(
            kind="circling",
            k=None,
            exists=False,
            reason=f"the cycle's alphas sum to {float(np.sum(alpha[cyc])):.6g} rad, not a multiple "
            f"k*pi (off by {off:+.3g} rad, more than m * {ANGLE_TOL:g})",
            system=system,
            component=component,
        )
    ref = g.components[0].reference
    theta, sines, rt = pure_shape_station(alpha, 0.0, ref, NUMPY)  # circling: tau = 0
    theta, s_ref = wrap(theta), float(sines[ref])
    sense = 1.0 if s_ref > 0 else -1.0
    lag = np.mod(sense * 2.0 * alpha, 2 * np.pi)
    lag_ref = _lags_behind_reference(g, lag)
    details = {
        "radius_tilde": 1.0 / (2.0 * abs(s_ref)),
        "turn_rate_tau": 2.0 * s_ref,
        "sense": "ccw" if sense > 0 else "cw",
        "winding": abs(k),
        "offset": off,
        "lambda_dot_computed": 2.0 * math.sin(tau_c) * math.sin(alpha[ref] - tau_c),
    }
    return Equilibrium(
        kind="circling",
        k=abs(k),
        exists=True,
        reason="",
        system=system,
        component=component,
        tau=0.0,
        theta=theta,
        rho_tilde=rt,
        stations=_stations(system, theta, rt, (lag, lag_ref)),
        details=details,
    )


def _sum_rule(alpha_cycle: np.ndarray) -> tuple[int, float, float]:
    """``(k, offset, tau_c)``: the nearest multiple ``k pi`` of the cycle's sum of alphas.

    ``offset = sum - k pi`` (rad) and ``tau_c = offset / m``; the cycle circles iff
    ``|tau_c| <= ANGLE_TOL`` (the sum rule of the module docstring).
    """
    total = float(np.sum(alpha_cycle))
    k = round(total / np.pi)
    off = total - k * np.pi
    return k, off, off / len(alpha_cycle)


def _lags_behind_reference(graph: PursuitGraph, lag: np.ndarray) -> np.ndarray:
    """Lag of each agent behind the reference agent: lags add along the chain.

    Visits the cycle backwards from the reference, then the branches in tier
    order, so every agent's target is settled before the agent.
    """
    comp = graph.components[0]
    out = np.zeros(graph.n)
    for i in (*comp.cycle[:0:-1], *comp.branch_order):
        out[i] = np.mod(out[graph.targets[i]] + lag[i], 2 * np.pi)
    return out


# ------------------------------------------------- one branch agent's sweep
def branch_sweep_shapes(
    system: CBSystem, label, alphas: np.ndarray, kind: str, k: int | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`circling` or `pure_shape` of `system` as branch agent `label`'s alpha runs over `alphas`.

    The same existence test and shape coordinates as calling `circling(s)` or
    `pure_shape(s, k)` on ``s = system.with_alpha({label: a})`` for every ``a`` in
    `alphas`, at once: a branch agent's alpha changes neither tau (a sum over the
    cycle) nor any other agent's station, only its own ``theta = pi - alpha +
    2 tau`` and ``rho_tilde = sin(alpha - tau) / sin(alpha_ref - tau)`` and its own
    sign test.

    Parameters
    ----------
    system : CBSystem
        A connected system.
    label : Label
        A branch agent (tier >= 1).
    alphas : ndarray, shape (N,)
        Its alpha values (radians, any range; stored unwrapped, as `CBSystem.with_alpha`).
    kind : {"circling", "pure_shape"}
    k : int, optional
        Pure-shape index.

    Returns
    -------
    exists : ndarray of bool, shape (N,)
    theta, rho_tilde : ndarray, shape (N, n)
        Shape coordinates (theta wrapped to (-pi, pi]); rows where the equilibrium
        does not exist hold whatever the formula gives there.
    alpha : ndarray, shape (N, n)
        Every agent's alpha at each point.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> ok, theta, rt, _ = branch_sweep_shapes(s, 4, np.array([-0.5, 0.5]), "circling")
    >>> ok.tolist(), round(float(rt[1, 3]), 12) == round(float(circling(
    ...     s.with_alpha({4: 0.5})).rho_tilde[3]), 12)
    ([False, True], True)
    """
    g = system.graph
    b = g.index(label)
    if g.tier[b] == 0:
        raise ParameterError(f"agent {label!r} is on the cycle, not a branch agent")
    cyc, alpha = _cycle(system)
    ref = g.components[0].reference
    raw = np.asarray(alphas, dtype=float).reshape(-1)
    if kind == "circling":
        k_c, _, tau_c = _sum_rule(alpha[cyc])
        summed = abs(tau_c) <= ANGLE_TOL
        fixed = summed and 1 <= abs(k_c) <= len(cyc) - 1
        tau_test, tau = (tau_c if summed else 0.0), 0.0
    elif kind == "pure_shape":
        tau = tau_test = float(pure_shape_tau(float(np.sum(alpha[cyc])), int(k), len(cyc)))
        fixed = True
    else:
        raise ParameterError(f"kind must be 'circling' or 'pure_shape', got {kind!r}")
    ok = station_signs(np.sin(alpha - tau_test), ref)
    fixed = fixed and bool(np.delete(ok, b).all())
    swept = wrap(raw)
    s_b = np.sin(swept - tau_test)
    s_ref = math.sin(alpha[ref] - tau_test)
    exists = fixed & (s_b * s_ref > 0) & (np.abs(s_b) > ANGLE_TOL)
    wrapped = np.tile(alpha, (raw.size, 1))
    wrapped[:, b] = swept
    with np.errstate(divide="ignore", invalid="ignore"):
        theta, _, rt = pure_shape_station(wrapped.T, tau, ref, NUMPY)
    full = np.tile(np.asarray(system.alpha, dtype=float), (raw.size, 1))
    full[:, b] = raw
    return exists, wrap(theta.T), rt.T, full


# ------------------------------------------------------------ pure shape
def pure_shape(system: CBSystem, k: int, component: int = 0) -> Equilibrium:
    """The pure-shape equilibrium with ``tau_k`` (Prop 3.2, for every agent).

    The paper states the branch values for one branch agent; they hold for every
    branch and chain agent (docs: theory, 'Pure-shape equilibria').

    Exists iff every ``|sin(alpha_i - tau_k)| > ANGLE_TOL`` with the reference
    agent's sign. ``details["same_as_circling"]`` applies the sum rule of
    `circling` (module docstring) to this tau: it is True exactly when
    ``tau_k = tau_c (mod pi)`` with ``|tau_c| <= ANGLE_TOL``.
    """
    cyc, alpha = _cycle(system)
    g = system.graph
    m = len(cyc)
    tau = float(pure_shape_tau(float(np.sum(alpha[cyc])), k, m))
    ref = g.components[0].reference
    with np.errstate(divide="ignore", invalid="ignore"):  # rt is only used if it exists
        theta, s, rt = pure_shape_station(alpha, tau, ref, NUMPY)
    failure = _sign_failure(system, s, f"sin(alpha - tau_{k})")
    if failure:
        return Equilibrium("pure_shape", k, exists=False, reason=failure, system=system,
                           component=component, tau=tau)  # fmt: skip
    theta = wrap(theta)
    lam = 2.0 * math.sin(tau) * math.sin(alpha[ref] - tau)
    k_c, _, tau_c = _sum_rule(alpha[cyc])
    same = abs(tau_c) <= ANGLE_TOL and (k - k_c) % m == 0  # the circling test, module doc
    return Equilibrium(
        kind="pure_shape",
        k=k,
        exists=True,
        reason="",
        system=system,
        component=component,
        tau=tau,
        lambda_dot=lam,
        theta=theta,
        rho_tilde=rt,
        stations=_stations(system, theta, rt),
        details={"same_as_circling": same},
    )
