"""Orbits of eq. halfPiDynamics and their periods (`cbopt.periodic`).

Private module: import these names from `cbopt.periodic`, whose docstring holds the
conventions. It holds `Orbit` (with ``KINDS``, the orbit kinds) and
`orbit_through`: the orbit through a point is integrated with CVODES and its period
found from two crossings of the reverser's fixed lines ``theta = +-pi/2`` (Birkhoff),
each refined by safeguarded Newton steps; the separatrix uses the closed-form
collision time.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .._results import brief, freeze_arrays, read_only
from ..angles import wrap
from ..errors import ParameterError
from ..graph import Label
from ..simulate import IntegratorMethod
from ..system import CBSystem
from ._dynamics import (
    BranchSetup,
    branch_dynamics_2d,
    branch_setup,
    centre,
    conserved_quantity,
    separatrix_tau,
)

KINDS = ("libration", "rotation", "separatrix")
_GRID_POINTS = 128  # output samples per search chunk of one linear period
_NEWTON_TOL = 1e-13  # step size (tau) at which a crossing counts as refined


@functools.lru_cache(maxsize=128)
def _integrator(
    system: CBSystem, label: Label, method: IntegratorMethod, grid: tuple[float, ...]
) -> ca.Function:
    """Cached integrator of `branch_dynamics_2d` over s in [0, 1]; ``p`` is the tau span."""
    f = branch_dynamics_2d(system, label)
    z, span = ca.SX.sym("z", 2), ca.SX.sym("span")
    return ca.integrator(
        "branch_2d",
        method.name,
        {"x": z, "p": span, "ode": span * f(z)},
        0.0,
        list(grid),
        method.options(),
    )


ORBIT_METHOD = IntegratorMethod(
    "cvodes", rtol=1e-12, atol=1e-12, max_num_steps=1_000_000, steps_per_interval=1,
    multistep="adams",
)  # fmt: skip
"""How `orbit_through` integrates (its `rtol` and `atol` replace these)."""


# ------------------------------------------------------------------ orbits
@dataclass(frozen=True, repr=False)
class Orbit:
    """One orbit of eq. halfPiDynamics through a given point.

    Attributes
    ----------
    theta0, rho0 : float
        The start (radians wrapped to (-pi, pi]; scale-free).
    energy : float
        ``E`` (``sign = +1``) or ``E-`` (``sign = -1``) at the start.
    kind : str
        ``"libration"`` (closed curve around the centre), ``"rotation"`` (theta winds
        by 2 pi per period) or ``"separatrix"`` (E = 0, ends in collision).
    period_tau : float
        Period in rescaled time (inf on the separatrix, nan on failure).
    period_t : float
        Period in real time, ``rho_ref * period_tau``.
    tau : ndarray, shape (K,)
        Sample times from the start over one period (to near collision on the separatrix).
    theta, rho_tilde : ndarray, shape (K,)
        The orbit at `tau` (theta wrapped to (-pi, pi]).
    energy_drift : float
        ``max |E - E(start)|`` over the samples.
    alpha_ref : float
        Reference agent's bearing angle (radians, wrapped).
    sign : int
        ``+1`` for ``alpha_b = pi/2``, ``-1`` for ``-pi/2``.
    winding : int
        Net turns of theta per period: 0 (libration, separatrix) or +-1 (rotation).
    collision_tau : float or None
        Separatrix only: tau of the collision, ``mod(sign theta0 + pi/2, 2 pi)/sigma``.
    crossings : tuple of float
        Tau of the two successive crossings of the reverser's fixed line
        ``theta = +-pi/2`` that give the period (Birkhoff: twice their gap).
    success : bool
        False if no two crossings were found or the motion contradicts E.
    message : str
        How the orbit was classified, or what failed.
    stats : mapping
        Read-only: ``rtol``, ``atol``, ``sigma``; ``target_arc_term`` (b's target's
        ``(sin alpha_j + sin theta_j)/rho_tilde_j``, = 2 sin alpha_ref);
        ``crossing_theta``, ``crossing_rho`` (the two crossings: rho_tilde's extremes);
        ``closure_error`` (max ``|z(period) - z(0)|``, theta less the winding; large only
        on orbits passing near collision, where theta' ~ 2/rho_tilde).
    """

    theta0: float
    rho0: float
    energy: float
    kind: str
    period_tau: float
    period_t: float
    tau: np.ndarray
    theta: np.ndarray
    rho_tilde: np.ndarray
    energy_drift: float
    alpha_ref: float
    sign: int
    winding: int
    collision_tau: float | None
    crossings: tuple[float, ...]
    success: bool
    message: str
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "stats", read_only(self.stats))
        freeze_arrays(self, "tau", "theta", "rho_tilde")

    def __repr__(self) -> str:
        return brief(
            "Orbit", kind=self.kind, period_tau=self.period_tau, success=self.success,
            message=self.message,
        )  # fmt: skip


def _kind_from_energy(energy: float, sigma: float, tol: float) -> str:
    if sigma < 0.0:
        return "rotation"
    if abs(energy) <= tol:
        return "separatrix"
    return "libration" if energy > 0 else "rotation"


class _Flow:
    """Integration helpers for one orbit search (all integrators cached)."""

    def __init__(self, system: CBSystem, label: Label, method: IntegratorMethod) -> None:
        self.system, self.label, self.method = system, label, method
        self.f = branch_dynamics_2d(system, label)

    def run(self, z: np.ndarray, span: float, grid: tuple[float, ...]) -> np.ndarray:
        """States (len(grid), 2) at ``span * grid`` from z."""
        integ = _integrator(self.system, self.label, self.method, grid)
        out = np.asarray(integ(x0=z, p=span)["xf"]).T
        if not np.all(np.isfinite(out)):
            raise RuntimeError("non-finite state")
        return out

    def step(self, z: np.ndarray, h: float) -> np.ndarray:
        return z.copy() if h == 0.0 else self.run(z, h, (1.0,))[0]

    def crossing(self, z_a: np.ndarray, span: float, line: float) -> tuple[float, np.ndarray]:
        """Refine ``theta(h) = line`` for h in (0, span] (Newton, bisection safeguard)."""
        lo, hi = 0.0, span
        f_lo = z_a[0] - line
        z_b = self.step(z_a, span)
        f_hi = z_b[0] - line
        h = span * f_lo / (f_lo - f_hi) if f_lo != f_hi else 0.5 * span
        z_h = z_a
        for _ in range(100):
            z_h = self.step(z_a, h)
            g = z_h[0] - line
            if g == 0.0:
                return h, z_h
            if (g > 0) == (f_lo > 0):
                lo, f_lo = h, g
            else:
                hi = h
            slope = float(self.f(z_h)[0])
            h_new = h - g / slope if slope != 0.0 else 0.5 * (lo + hi)
            if not lo < h_new < hi:
                h_new = 0.5 * (lo + hi)
            if abs(h_new - h) < _NEWTON_TOL:
                return h_new, self.step(z_a, h_new)
            h = h_new
        return h, z_h


def _lines_crossed(th_a: float, th_b: float) -> list[float]:
    """Fixed lines pi/2 + k pi in (th_a, th_b] (or [th_b, th_a)), in the order met."""
    lo, hi = min(th_a, th_b), max(th_a, th_b)
    ks = range(
        math.ceil((lo - math.pi / 2) / math.pi), math.floor((hi - math.pi / 2) / math.pi) + 1
    )
    lines = [math.pi / 2 + k * math.pi for k in ks]
    lines = [L for L in lines if (th_a < L <= th_b) or (th_b <= L < th_a)]
    return lines if th_b >= th_a else lines[::-1]


def _find_crossings(flow: _Flow, z0: np.ndarray, chunk: float, max_tau: float):
    """First two crossings of theta = +-pi/2 after the start: [(tau, line, z), ...]."""
    grid = tuple(np.linspace(0.0, 1.0, _GRID_POINTS + 1)[1:].tolist())
    dt = chunk / _GRID_POINTS
    found: list[tuple[float, float, np.ndarray]] = []
    k0 = round((z0[0] - math.pi / 2) / math.pi)
    line0 = math.pi / 2 + k0 * math.pi
    th_prev = z0[0]
    if abs(z0[0] - line0) <= 1e-12:  # starts on the fixed line: that is the first crossing
        found.append((0.0, line0, z0.copy()))
        th_prev = line0
    t, z = 0.0, z0.copy()
    while t < max_tau:
        zs = flow.run(z, chunk, grid)
        prev = z
        for k in range(zs.shape[0]):
            for line in _lines_crossed(th_prev, zs[k, 0]):
                h, zc = flow.crossing(prev, dt, line)
                found.append((t + k * dt + h, line, zc))
                if len(found) == 2:
                    return found
            th_prev, prev = zs[k, 0], zs[k]
        t, z = t + chunk, zs[-1]
    return found


def orbit_through(
    system: CBSystem,
    label: Label,
    theta0: float,
    rho_tilde0: float,
    *,
    rho_ref: float = 1.0,
    samples: int = 401,
    rtol: float = 1e-12,
    atol: float = 1e-12,
    separatrix_tol: float = 1e-12,
    rho_stop: float = 1e-3,
    max_periods: float = 1000.0,
) -> Orbit:
    """The orbit of eq. halfPiDynamics through (theta0, rho_tilde0), with its period.

    The orbit is integrated with CVODES (`branch_dynamics_2d`, tolerances `rtol`,
    `atol`). Its period follows from the paper's Birkhoff argument: the reverser
    ``F(theta, rho) = (pi - theta, rho)`` fixes the lines ``theta = +-pi/2``, and
    an orbit that meets them twice is periodic with period twice the gap between
    the two crossings. Each crossing is refined by safeguarded Newton steps on
    ``theta(tau) - line`` with the integrator, to a tau step below 1e-13; the
    period's accuracy is the integrator's, about 1e-9 at the default tolerances
    (checked against quadrature and the full model). Orbits passing close to the
    collision (a small ``stats["crossing_rho"]``) are ill-conditioned: near the
    separatrix the period grows like ``log(1/|E|)``, so an error dE costs about
    ``dE/|E|``. The kind comes from E (librations ``0 < E < E_c``, rotations ``E < 0``, all
    rotations when ``sign sin alpha_ref < 0``) and is checked against the motion
    (the two crossings on the same line: libration; on opposite lines: rotation).
    On the separatrix ``|E| <= separatrix_tol`` the closed-form collision time is
    reported and the orbit is sampled until its closed-form rho_tilde is `rho_stop`.

    Parameters
    ----------
    system : CBSystem
        The system; agent `label`'s cycle must be circling.
    label : Label
        A branch agent with ``alpha = +-pi/2``.
    theta0 : float
        Start theta (radians).
    rho_tilde0 : float
        Start arc length over the reference arc's (> 0).
    rho_ref : float, default 1.0
        Reference arc length; only scales `Orbit.period_t` (real time).
    samples : int, default 401
        Samples K over one period.
    rtol, atol : float
        CVODES tolerances.
    separatrix_tol : float
        ``|E|`` below which the orbit is taken to be the separatrix.
    rho_stop : float
        Separatrix sampling stops at this closed-form rho_tilde.
    max_periods : float
        Give up (``success=False``) after this many small-amplitude periods of tau.

    Returns
    -------
    Orbit

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, math.pi / 2])
    >>> o = orbit_through(s, 3, math.pi / 2, 1.0)
    >>> o.kind, o.winding, round(o.period_tau, 4)
    ('libration', 0, 5.136)
    """
    st = branch_setup(system, label)
    theta0, rho0 = float(wrap(float(theta0))), float(rho_tilde0)
    if not (math.isfinite(theta0) and math.isfinite(rho0) and rho0 > 0):
        raise ParameterError(f"need finite theta0 and rho_tilde0 > 0, got {theta0}, {rho0}")
    if not (rho_ref > 0 and math.isfinite(rho_ref)):
        raise ParameterError(f"rho_ref must be finite and > 0, got {rho_ref}")
    if not (rtol > 0 and atol > 0 and samples >= 2 and max_periods > 0 and rho_stop > 0):
        raise ParameterError("rtol, atol, max_periods and rho_stop must be > 0, samples >= 2")
    method = dataclasses.replace(ORBIT_METHOD, rtol=float(rtol), atol=float(atol))
    flow = _Flow(system, label, method)
    e0 = _start_energy(theta0, rho0, st)
    kind = _kind_from_energy(e0, st.sigma, separatrix_tol)
    z0 = np.array([theta0, rho0])
    res = _Result(
        dict(theta0=theta0, rho0=rho0, energy=e0, alpha_ref=st.alpha_ref, sign=st.sign),
        rho_ref,
        {"rtol": rtol, "atol": atol, "target_arc_term": st.arc_term, "sigma": st.sigma},
    )
    c = centre(st.alpha_ref, st.sign)
    try:
        if kind == "separatrix":
            return _separatrix(flow, z0, st, rho_stop, samples, res)
        if c is not None and abs(wrap(theta0 - c.theta)) + abs(rho0 - c.rho_tilde) <= 1e-12:
            zs = np.full((samples, 2), z0)
            msg = "at the centre: small-amplitude period"
            return res.make("libration", c.period_tau, c.period_tau, zs, message=msg)
        t_lin = 2 * math.pi / (math.sqrt(2.0) * abs(math.sin(st.alpha_ref)))
        found = _find_crossings(flow, z0, t_lin, max_periods * t_lin)
        if len(found) < 2:
            msg = (
                f"fewer than two crossings of theta = +-pi/2 within tau = {max_periods * t_lin:.6g}"
            )
            return res.failed(kind, z0, msg, tuple(f[0] for f in found))
        (t1, l1, z1), (t2, l2, z2) = found
        period = 2.0 * float(t2 - t1)
        zs = np.vstack([z0, flow.run(z0, period, _sample_grid(samples))])
    except RuntimeError as exc:
        return res.failed(kind, z0, f"integrator failed: {str(exc).splitlines()[0]}")
    winding = 0 if abs(l2 - l1) < 1.0 else int(np.sign(l2 - l1))
    motion = "libration" if winding == 0 else "rotation"
    closure = zs[-1] - z0 - np.array([2 * math.pi * winding, 0.0])
    ok = motion == kind
    msg = (
        f"{kind}: E = {e0:.12g}, period tau = {period:.12g}"
        if ok
        else f"E = {e0:.6g} says {kind} but the motion is a {motion}"
    )
    stats = {
        "crossing_rho": (float(z1[1]), float(z2[1])),
        "crossing_theta": (l1, l2),
        "closure_error": float(np.max(np.abs(closure))),
    }
    return res.make(
        motion,
        period,
        period,
        zs,
        winding=winding,
        crossings=(t1, t2),
        success=ok,
        message=msg,
        stats=stats,
    )


def _start_energy(theta0: float, rho0: float, st: BranchSetup) -> float:
    """The conserved quantity at the start; refused where it overflows."""
    with np.errstate(over="ignore", invalid="ignore"):
        e0 = float(conserved_quantity(theta0, rho0, st.alpha_ref, st.sign))
    if not math.isfinite(e0):
        raise ParameterError(
            f"rho_tilde0 = {rho0:g} is too large: E = rho_tilde (1 +- sin theta) -+ "
            "rho_tilde^2 sin alpha_ref overflows; give rho_tilde0 below 1e150"
        )
    return e0


def _sample_grid(samples: int) -> tuple[float, ...]:
    return tuple(np.linspace(0.0, 1.0, samples)[1:].tolist())


@dataclass(frozen=True)
class _Result:
    """What every `Orbit` of one `orbit_through` call shares."""

    common: dict
    rho_ref: float
    stats: dict

    def make(
        self,
        kind: str,
        period: float,
        span: float,
        zs: np.ndarray,
        *,
        winding: int = 0,
        collision_tau: float | None = None,
        crossings: tuple[float, ...] = (),
        success: bool = True,
        message: str = "",
        stats: dict | None = None,
    ) -> Orbit:
        """An `Orbit` from samples `zs` (K, 2) equally spaced over [0, span]."""
        c = self.common
        energy = conserved_quantity(zs[:, 0], zs[:, 1], c["alpha_ref"], c["sign"])
        tau = np.linspace(0.0, span, zs.shape[0])
        theta, rho = wrap(zs[:, 0].copy()), zs[:, 1].copy()
        for a in (tau, theta, rho):
            a.setflags(write=False)
        return Orbit(
            **c,
            kind=kind,
            period_tau=period,
            period_t=self.rho_ref * period,
            tau=tau,
            theta=theta,
            rho_tilde=rho,
            energy_drift=float(np.max(np.abs(energy - c["energy"]))),
            winding=winding,
            collision_tau=collision_tau,
            crossings=tuple(float(t) for t in crossings),
            success=success,
            message=message,
            stats={**self.stats, **(stats or {})},
        )

    def failed(self, kind: str, z0: np.ndarray, message: str, crossings=()) -> Orbit:
        """An unsuccessful `Orbit` holding only the start."""
        return self.make(
            kind, math.nan, 0.0, z0[None, :], crossings=crossings, success=False, message=message
        )


def _separatrix(flow: _Flow, z0, st: BranchSetup, rho_stop: float, samples: int, res: _Result):
    sigma, sign = st.sigma, st.sign
    t_c = separatrix_tau(z0[0], sigma, sign)
    t_end = separatrix_tau(z0[0], sigma, sign, rho_stop) if sigma * rho_stop < 2 else 0.0
    zs = z0[None, :]
    if t_end > 0.0:
        zs = np.vstack([z0, flow.run(z0, t_end, _sample_grid(samples))])
    msg = f"separatrix (E = 0): collision with the target at tau = {t_c:.12g}"
    stats = {"rho_stop": rho_stop, "sampled_to_tau": max(t_end, 0.0)}
    return res.make(
        "separatrix", math.inf, max(t_end, 0.0), zs, collision_tau=t_c, message=msg, stats=stats
    )
