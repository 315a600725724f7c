"""Robust placement: the bearing whose margin survives an error in alpha.

A robot implements its bearing with an error: the agent placed with alpha holds
alpha + delta for some unknown ``|delta| <= D``. `place_robust` chooses the parent
and alpha of one new agent on the circling equilibrium to maximise the worst-case
margin over that interval, by an epigraph NLP per candidate parent (IPOPT)::

    maximise t over (alpha, t)
    subject to margin(alpha + delta_k) >= t,   delta_k = D s_k, s_k = -1 ... 1 (K samples)
               |lag(alpha) - requested lag| <= lag_tolerance
               alpha - D, alpha + D inside the rotation sense's half range

with the margin of the agent's own 2x2 block in rescaled time tau (`branch_values`).
``margin(a) >= t`` enters as the two Routh-Hurwitz rows of ``A(a) + t I`` (exact:
``margin >= t`` iff both hold; `cbopt.placement`), smooth polynomials in t and
trigonometric in alpha, so IPOPT sees exact derivatives without the kink of the
margin at a double eigenvalue. The lag is ``2 sense alpha`` behind the parent, so the
lag tolerance T is the bound ``|alpha - alpha_exact| <= T / 2``; with T = 0 (the
default) the station is held exactly and the NLP finds the worst case of each parent's
one bearing, and the parents compete on it.

On the circling equilibrium the margin is quasi-concave in alpha_b (it rises while
the block's eigenvalues are real and falls once they are complex, peak
``sqrt(2) |sin alpha_ref|``), so its minimum over an interval is at one of its ends:
the samples always include both ends, and the interior ones guard the claim.

Steady turn rate: on the circle every agent turns at ``1/R``, ``R = rho_ref / (2
|sin alpha_ref|)``, whatever its own alpha and parent (and whatever alpha error it
has: the station moves, the circle does not). ``|u| <= u_max`` is therefore a
condition on the collective and its scale (`steady_turn_rate`), checked before any
solve; the reference arc length ``rho_ref`` (the unit of tau) defaults to 1.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np

from .._results import brief, plain, read_only
from .._threads import per_thread_cache
from ..angles import format_angle as fa
from ..errors import ParameterError
from ..graph import Label
from ..system import CBSystem
from ._common import (
    CA_OPS,
    EDGE,
    SOLVED,
    TWO_PI,
    circle_of,
    fmt_margin,
    half_range,
    ipopt_options,
    rh_rows,
)
from ._common import branch_values as branch_values
from .results import Placement
from .single import place_agent

__all__ = [
    "ROBUST_SAMPLES",
    "RobustCandidate",
    "RobustPlacement",
    "branch_values",
    "place_robust",
    "robust_solver",
    "steady_turn_rate",
    "worst_margin",
]

ROBUST_SAMPLES = 9
"""Default number of alpha errors sampled over [-D, D] (ends included)."""


@dataclass(frozen=True)
class RobustCandidate:
    """One parent tried by `place_robust` (angles in radians, margins in 1/tau).

    ``alpha`` is None (and the margins None) when no bearing via this parent keeps
    alpha +- D inside the existence range within the lag tolerance.
    """

    parent: Label
    alpha: float | None
    nominal_margin: float | None
    worst_margin: float | None
    status: str

    def as_dict(self) -> dict:
        """JSON form with every attribute."""
        return dict(self.__dict__)


@dataclass(frozen=True, repr=False)
class RobustPlacement:
    """A placement whose margin is guaranteed over an alpha error interval.

    Attributes
    ----------
    success : bool
        The station is held within the lag tolerance and the worst-case margin is at
        least the required one.
    message : str
    placement : Placement
        The chosen parent and alpha (nominal station, margin and sensitivities).
    alpha_error : float
        D (radians): the implemented bearing is anywhere in [alpha - D, alpha + D].
    nominal_margin, worst_margin : float
        Margin at alpha and its minimum over the samples of the interval (1/tau).
    worst_alpha : float
        The sampled bearing with the worst margin (radians).
    nominal : dict
        The nominal optimum (`place_agent`, no error): ``pursues``, ``alpha``,
        ``margin`` and ``worst_margin`` (None when its interval leaves the existence range).
    steady_turn_rate : float
        ``|u|`` of every agent on the circle (radians per unit time, unit speed).
    u_max, rho_ref, lag_tolerance : float or None
        The requested turn-rate bound, the reference arc length it is judged at, and
        the allowed lag error (radians).
    candidates : tuple of RobustCandidate
    stats : dict
        ``status`` of the chosen NLP, ``iterations``, ``time`` (s), ``samples``.
    """

    success: bool
    message: str
    placement: Placement
    alpha_error: float
    nominal_margin: float
    worst_margin: float
    worst_alpha: float
    nominal: Mapping
    steady_turn_rate: float
    u_max: float | None
    rho_ref: float
    lag_tolerance: float
    candidates: tuple[RobustCandidate, ...]
    stats: Mapping = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("nominal", "stats"):
            object.__setattr__(self, name, read_only(getattr(self, name)))

    def __repr__(self) -> str:
        return brief(
            "RobustPlacement",
            label=self.placement.label,
            success=self.success,
            worst_margin=round(self.worst_margin, 6),
        )

    @property
    def system(self) -> CBSystem:
        """The collective with the new agent."""
        return self.placement.system

    def as_dict(self) -> dict:
        """`Placement.as_dict` plus the worst-case keys (per agent and ``robust``)."""
        out = self.placement.as_dict() | {"success": self.success, "message": self.message}
        entry = out["agents"][self.placement.label]
        entry |= {"nominal_margin": self.nominal_margin, "worst_margin": self.worst_margin}
        out["robust"] = {
            "alpha_error": self.alpha_error,
            "samples": self.stats.get("samples"),
            "nominal_margin": self.nominal_margin,
            "worst_margin": self.worst_margin,
            "worst_alpha": self.worst_alpha,
            "lag_tolerance": self.lag_tolerance,
            "nominal_optimum": plain(self.nominal),
            "steady_turn_rate": self.steady_turn_rate,
            "u_max": self.u_max,
            "rho_ref": self.rho_ref,
            "candidates": [c.as_dict() for c in self.candidates],
        }
        return out


def steady_turn_rate(system: CBSystem, rho_ref: float = 1.0) -> float:
    """``|u|`` of every agent on the circling equilibrium: ``2 |sin alpha_ref| / rho_ref``.

    Radians per unit time at unit speed, for a reference arc of length `rho_ref`
    (the circle's radius is ``rho_ref / (2 |sin alpha_ref|)``).

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 6, math.pi / 3, math.pi / 2])
    >>> round(steady_turn_rate(s, rho_ref=2.0), 12)
    0.5
    """
    if not (math.isfinite(rho_ref) and rho_ref > 0):
        raise ParameterError(f"rho_ref must be a positive length, got {rho_ref}")
    return 2.0 * abs(math.sin(circle_of(system).alpha_ref)) / float(rho_ref)


def worst_margin(
    alpha: float, alpha_error: float, alpha_ref: float, samples: int = ROBUST_SAMPLES
) -> tuple[float, float]:
    """Smallest margin (1/tau) over the samples of [alpha - D, alpha + D], and where.

    Examples
    --------
    >>> m, a = worst_margin(math.radians(25), math.radians(5), math.pi / 3)
    >>> round(m, 4), round(math.degrees(a), 6)
    (0.75, 30.0)
    """
    grid = float(alpha) + float(alpha_error) * np.linspace(-1.0, 1.0, int(samples))
    margins = branch_values(grid, alpha_ref)["margin"]
    k = int(np.argmin(margins))
    return float(margins[k]), float(grid[k])


@per_thread_cache(maxsize=8)
def robust_solver(samples: int) -> ca.Function:
    """Epigraph NLP in (alpha, t); p = [alpha_ref, D]; rows per sample: RH of A + t I."""
    x, p = ca.SX.sym("x", 2), ca.SX.sym("p", 2)
    alpha, t = x[0], x[1]
    rows = []
    for s in np.linspace(-1.0, 1.0, samples):
        rows.extend(rh_rows(CA_OPS, alpha + float(s) * p[1], p[0], 0.0, t))
    nlp = {"x": x, "p": p, "f": -t, "g": ca.vertcat(*rows)}
    return ca.nlpsol("place_robust", "ipopt", nlp, ipopt_options(1e-10))


def _solve(window, alpha_ref, alpha_error, samples):
    """(alpha, IPOPT status, iterations) of one parent's epigraph NLP."""
    lo, hi, exact = window
    a0 = float(np.clip(exact, lo, hi))
    t0 = worst_margin(a0, alpha_error, alpha_ref, samples)[0] - 1e-3
    big = math.inf
    res = robust_solver(samples)(
        x0=[a0, t0],
        p=[alpha_ref, alpha_error],
        lbx=[lo, -big],
        ubx=[hi, big],
        lbg=[-big, 0.0] * samples,
        ubg=[0.0, big] * samples,
    )
    st = robust_solver(samples).stats()
    alpha = float(np.clip(float(res["x"][0]), lo, hi))
    return alpha, st["return_status"], int(st["iter_count"])


def _windows(circ, target, parents, alpha_error, lag_tolerance):
    """Per parent: (lo, hi, exact) of admissible alpha, or None; and the largest D."""
    lo, hi = half_range(circ.sense)
    out, largest = {}, 0.0
    for par in parents:
        r = float(np.mod(target - circ.lag_ref[par], TWO_PI))
        if not 2 * EDGE < r < TWO_PI - 2 * EDGE:
            out[par] = None
            continue
        exact = circ.sense * r / 2
        a_lo, a_hi = max(exact - lag_tolerance / 2, lo), min(exact + lag_tolerance / 2, hi)
        middle = float(np.clip(0.5 * (lo + hi), a_lo, a_hi))
        largest = max(largest, min(middle - lo, hi - middle))
        w = (max(a_lo, lo + alpha_error), min(a_hi, hi - alpha_error), exact)
        out[par] = w if w[0] <= w[1] else None
    return out, largest


def place_robust(
    system: CBSystem,
    label: Label,
    target_lag: float,
    *,
    alpha_error: float,
    behind: Label | None = None,
    parents: Sequence[Label] | None = None,
    min_margin: float | None = 0.0,
    u_max: float | None = None,
    rho_ref: float = 1.0,
    lag_tolerance: float = 0.0,
    samples: int = ROBUST_SAMPLES,
) -> RobustPlacement:
    """Place one agent on the circle maximising its worst-case margin over alpha errors.

    Parameters
    ----------
    system : CBSystem
        A connected collective with a circling equilibrium.
    label : Label
        The new agent's label.
    target_lag : float
        Requested lag behind `behind` (radians, along the motion).
    alpha_error : float
        D >= 0 (radians): the implemented bearing is anywhere in [alpha - D, alpha + D].
    behind : Label, optional
        The agent the lag is measured behind (default: the reference agent).
    parents : sequence of Label, optional
        Candidate parents (default: every agent).
    min_margin : float or None
        Required worst-case margin (1/tau); None: no requirement.
    u_max : float, optional
        Bound on the steady turn rate ``|u|`` (radians per unit time).
    rho_ref : float
        Reference arc length the turn rate is judged at (default 1).
    lag_tolerance : float
        Allowed station error (radians, default 0: exact).
    samples : int
        Alpha errors sampled over [-D, D], ends included (at least 2).

    Returns
    -------
    RobustPlacement
        ``success`` False (with the reason) when the worst-case margin misses `min_margin`.

    Raises
    ------
    ParameterError
        D or the lag tolerance out of range, no bearing whose whole interval exists (D too
        large: the message gives the largest D), or u_max below the steady turn rate.

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12])
    >>> r = place_robust(s, 4, math.radians(200), alpha_error=math.radians(5))
    >>> r.success, r.placement.pursues, round(r.worst_margin, 4), round(r.nominal_margin, 4)
    (True, 3, 0.75, 0.9286)
    """
    start = time.perf_counter()
    d, tol = _checked(alpha_error, lag_tolerance, samples)
    rate = steady_turn_rate(system, rho_ref)
    if u_max is not None and not rate <= u_max:
        raise ParameterError(
            f"u_max {u_max:g} is below the steady turn rate {rate:.6g} = 2|sin alpha_ref|/"
            f"rho_ref of every agent on this circle (any alpha, any parent): give u_max >= "
            f"{rate:.6g} or rho_ref >= {rho_ref * rate / u_max:.6g}"
        )
    nominal = place_agent(
        system, label, target_lag, behind=behind, parents=parents, min_margin=min_margin
    )
    circ = circle_of(system)
    req = _Request(
        nominal.label,
        float(target_lag),
        nominal.target["behind"],
        d,
        tol,
        min_margin,
        u_max,
        float(rho_ref),
        int(samples),
    )
    names = [c.parent for c in nominal.candidates]
    windows, largest = _windows(circ, nominal.target["lag_ref"], names, d, tol)
    if all(w is None for w in windows.values()):
        raise ParameterError(
            f"alpha error {fa(d)} too large: no bearing holding lag {fa(target_lag)} behind "
            f"{req.behind} keeps alpha +- D inside the existence range; give one below "
            f"{fa(largest + EDGE)}"
        )
    tried, iters, best = [], 0, None
    for par in names:
        if windows[par] is None:
            tried.append(RobustCandidate(par, None, None, None, "interval_leaves_range"))
            continue
        alpha, status, it = _solve(windows[par], circ.alpha_ref, d, samples)
        iters += it
        worst = worst_margin(alpha, d, circ.alpha_ref, samples)[0]
        nom = float(branch_values(alpha, circ.alpha_ref)["margin"][0])
        tried.append(RobustCandidate(par, alpha, nom, worst, status))
        if status in SOLVED and (best is None or worst > best.worst_margin):
            best = tried[-1]
    if best is None:
        raise ParameterError(f"the robust NLP failed for every parent ({tried[-1].status})")
    stats = {"status": best.status, "iterations": iters, "samples": req.samples}
    return _result(system, req, nominal, best, tuple(tried), rate, stats, start)


@dataclass(frozen=True)
class _Request:
    """One robust placement request, checked (angles in radians)."""

    label: Label
    target_lag: float
    behind: Label
    alpha_error: float
    lag_tolerance: float
    min_margin: float | None
    u_max: float | None
    rho_ref: float
    samples: int


def _checked(alpha_error, lag_tolerance, samples) -> tuple[float, float]:
    d, tol = float(alpha_error), float(lag_tolerance)
    if not (math.isfinite(d) and 0 <= d < math.pi / 2):
        raise ParameterError(
            f"alpha error {fa(d) if math.isfinite(d) else d} must be in [0, 90 deg): a "
            "larger one always reaches a bearing where the agent does not exist"
        )
    if not (math.isfinite(tol) and 0 <= tol <= math.pi):
        raise ParameterError(f"lag tolerance {tol:g} rad must be in [0, 180 deg]")
    if int(samples) < 2:
        raise ParameterError(f"samples must be at least 2 (both ends), got {samples}")
    return d, tol


def _inside(alpha: float, d: float, alpha_ref: float) -> bool:
    """Whether the agent exists for every bearing of [alpha - D, alpha + D]."""
    side = math.copysign(1.0, math.sin(alpha_ref))
    return all(side * math.sin(alpha + s * d) > EDGE for s in (-1.0, 0.0, 1.0))


def _result(system, req: _Request, nominal, chosen, tried, rate, stats, start):
    """The robust result of the `chosen` candidate (`nominal`: `place_agent`'s answer)."""
    ar = circle_of(system).alpha_ref
    placed = place_agent(
        system,
        req.label,
        req.target_lag,
        behind=req.behind,
        parents=[chosen.parent],
        min_margin=None,
        alpha_bounds=(chosen.alpha, chosen.alpha),
    )
    worst, where = worst_margin(chosen.alpha, req.alpha_error, ar, req.samples)
    held = placed.error <= req.lag_tolerance + 1e-7
    robust = req.min_margin is None or worst >= req.min_margin - 1e-8
    text = (
        f"agent {req.label} pursues {chosen.parent} with alpha {fa(chosen.alpha)}: worst-case "
        f"margin {fmt_margin(worst)} over alpha +- {fa(req.alpha_error)} (nominal "
        f"{fmt_margin(chosen.nominal_margin)}), lag {fa(np.mod(req.target_lag, TWO_PI))} behind "
        f"{req.behind} within {fa(placed.error)}"
    )
    if not robust:
        text = f"worst-case margin {fmt_margin(worst)} < {req.min_margin:g} binds: " + text
        exact = [(c.parent, c.exact_alpha) for c in nominal.candidates if c.exact_alpha]
        text += _largest_error(exact, ar, req.min_margin, req.samples)
    nominal_worst = (
        worst_margin(nominal.alpha, req.alpha_error, ar, req.samples)[0]
        if _inside(nominal.alpha, req.alpha_error, ar)
        else None
    )
    ok = bool(held and robust)
    stats = stats | {"time": time.perf_counter() - start}
    return RobustPlacement(
        success=ok,
        message=text,
        placement=replace(placed, success=ok, message=text, stats=stats),
        alpha_error=req.alpha_error,
        nominal_margin=float(chosen.nominal_margin),
        worst_margin=worst,
        worst_alpha=where,
        nominal={
            "pursues": nominal.pursues,
            "alpha": nominal.alpha,
            "margin": nominal.margin,
            "worst_margin": nominal_worst,
        },
        steady_turn_rate=rate,
        u_max=req.u_max,
        rho_ref=req.rho_ref,
        lag_tolerance=req.lag_tolerance,
        candidates=tried,
        stats=stats,
    )


def _largest_error(exact, alpha_ref, min_margin, samples) -> str:
    """What would work: the largest D whose worst case meets min_margin at an exact station."""
    best = (0.0, None)
    for parent, alpha in exact:
        if worst_margin(alpha, 0.0, alpha_ref, 2)[0] < min_margin:
            continue
        lo, hi = 0.0, min(abs(alpha), math.pi - abs(alpha)) - EDGE  # inside the range
        for _ in range(60):  # the worst case only falls as D grows
            mid = 0.5 * (lo + hi)
            ok = worst_margin(alpha, mid, alpha_ref, samples)[0] >= min_margin
            lo, hi = (mid, hi) if ok else (lo, mid)
        best = max(best, (lo, parent), key=lambda b: b[0])
    if best[1] is None:
        return "; no parent's exact station meets it even without error"
    return f"; an alpha error of at most {fa(best[0])} would, via {best[1]} at its exact station"
