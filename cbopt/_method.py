"""How `cbopt.simulate` integrates: the method object and what it can carry out.

Private module; the names are re-exported by `cbopt.simulate`. An
`IntegratorMethod` says how to integrate (plugin, tolerances, step limits,
multistep family); every tool that integrates takes one. `check_method`
refuses, before anything is integrated, a request whose method cannot produce a
solution: tolerances outside `RTOL_RANGE`, fixed-step RK4 beyond its stability
limit (it would return bounded nonsense, never a NaN) and CVODES on a problem so
stiff it would grind for hours before failing.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from numbers import Integral, Real

import numpy as np

from .errors import SimulationError

METHODS = ("cvodes", "rk")
MULTISTEP = ("auto", "adams", "bdf")
RTOL_RANGE = (1e-14, 1e-2)
"""Accepted ``rtol`` (and ``atol``): tighter is below double precision, looser is no
longer a solution of the model (an ``rtol`` of 1e10 integrates nothing at all)."""
RK4_STABILITY = 2.5
"""Largest ``h * max(mu)`` fixed-step RK4 is run with. The heading relaxes onto its
bearing at rate ``mu`` (eigenvalue ``-mu`` of the CB law, paper eq. 6) and RK4 is
stable for ``|h lambda| < 2.785`` on the negative real axis; the margin covers the
``1/rho`` terms. Beyond it RK4 returns bounded nonsense, never a NaN."""
BDF_MIN_AGENTS = 200
"""``multistep="auto"`` uses BDF from this many agents on, Adams below (see `simulate`)."""
STIFF_LIMIT = 1e6
"""Largest ``max(mu) * duration`` CVODES is run with. Its functional iteration (no
Jacobian) needs about one step per ``1/mu`` time units, measured ~10 us each for four
agents: ``mu = 1e4`` over ``t = 100`` (the limit) takes ~10 s, ``mu = 1e6`` over
``t = 200`` would take over half an hour."""


@dataclass(frozen=True)
class IntegratorMethod:
    """How to integrate: CasADi plugin, tolerances, step limits, multistep family.

    The defaults are `cbopt.simulate.simulate`'s. Validate one for a run with
    `check` (`check_method`).

    Attributes
    ----------
    name : {"cvodes", "rk"}
        CVODES (adaptive) or fixed-step RK4.
    rtol, atol : float
        CVODES tolerances, each in `RTOL_RANGE`.
    max_num_steps : int
        CVODES step limit per output interval.
    steps_per_interval : int
        RK4 steps between consecutive output times.
    multistep : {"auto", "adams", "bdf"}
        CVODES's family, both with functional iteration (which never evaluates
        a Jacobian); ``"auto"`` is resolved per system size by `for_agents`.

    Examples
    --------
    >>> IntegratorMethod(rtol=1e-10).for_agents(4).multistep
    'adams'
    """

    name: str = "cvodes"
    rtol: float = 1e-8
    atol: float = 1e-10
    max_num_steps: int = 200_000
    steps_per_interval: int = 20
    multistep: str = "auto"

    def for_agents(self, n: int) -> IntegratorMethod:
        """This method with ``multistep="auto"`` resolved for n agents (`multistep_for`)."""
        family = multistep_for(n, self.multistep)
        return self if family == self.multistep else dataclasses.replace(self, multistep=family)

    def check(self, mu: Sequence[float], timepts: Sequence[float] | np.ndarray) -> None:
        """`check_method` of these settings for gains `mu` over `timepts`."""
        check_method(
            mu,
            timepts,
            method=self.name,
            rtol=self.rtol,
            atol=self.atol,
            steps_per_interval=self.steps_per_interval,
            max_num_steps=self.max_num_steps,
            multistep=self.multistep,
        )

    def options(self, intervals: int = 1) -> dict:
        """CasADi integrator options for an output grid of `intervals` intervals."""
        if self.name == "cvodes":
            if self.multistep not in ("adams", "bdf"):
                raise ValueError(f"resolve multistep {self.multistep!r} first (for_agents)")
            return {
                "reltol": self.rtol,
                "abstol": self.atol,
                "max_num_steps": self.max_num_steps,
                "disable_internal_warnings": True,
                "show_eval_warnings": False,
                "linear_multistep_method": self.multistep,
                "nonlinear_solver_iteration": "functional",
            }
        # CasADi counts RK steps over the whole horizon, not per output interval
        return {
            "number_of_finite_elements": self.steps_per_interval * intervals,
            "show_eval_warnings": False,
        }


def multistep_for(n: int, multistep: str = "auto") -> str:
    """CVODES family for n agents: `multistep` itself unless ``"auto"`` (see `simulate`)."""
    if multistep != "auto":
        return multistep
    return "bdf" if n >= BDF_MIN_AGENTS else "adams"


def check_method(
    mu: Sequence[float],
    timepts: Sequence[float] | np.ndarray,
    *,
    method: str = "cvodes",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    steps_per_interval: int = 20,
    max_num_steps: int = 200_000,
    multistep: str = "auto",
) -> None:
    """Refuse, before any work, a method that cannot integrate these gains and times.

    Checks the options of `simulate` (names, `RTOL_RANGE`), fixed-step RK4's
    stability (``h * max(mu) <= RK4_STABILITY`` with ``h`` the longest output
    interval over `steps_per_interval`) and, for CVODES, the stiffness
    ``max(mu) * duration <= STIFF_LIMIT``.

    Raises
    ------
    SimulationError
        Saying what to change.

    Examples
    --------
    >>> check_method([1.0, 1.0], [0.0, 10.0], method="rk")
    >>> check_method([1e3, 1.0], [0.0, 10.0], method="rk", steps_per_interval=20)
    Traceback (most recent call last):
    ...
    cbopt.errors.SimulationError: fixed-step RK4 is unstable here: step h = 0.5 times ...
    """
    if method not in METHODS:
        raise SimulationError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if multistep not in MULTISTEP:
        raise SimulationError(
            f"unknown multistep {multistep!r}; choose one of {', '.join(MULTISTEP)}"
        )
    lo, hi = RTOL_RANGE
    for name, tol in (("rtol", rtol), ("atol", atol)):
        if isinstance(tol, bool) or not (isinstance(tol, Real) and lo <= tol <= hi):
            shown = f"{tol:g}" if isinstance(tol, Real) and not isinstance(tol, bool) else repr(tol)
            raise SimulationError(f"{name} must be > 0, in [{lo:g}, {hi:g}], got {shown}")
    for name, count in (
        ("steps_per_interval", steps_per_interval),
        ("max_num_steps", max_num_steps),
    ):
        if isinstance(count, bool) or not isinstance(count, Integral) or count < 1:
            raise SimulationError(f"{name} must be > 0 (an integer), got {count!r}")
    t = np.asarray(timepts, dtype=float).reshape(-1)
    gain = float(np.max(mu))
    if method == "rk":
        h = float(np.max(np.diff(t))) / steps_per_interval
        if h * gain > RK4_STABILITY:
            need = math.ceil(h * gain / RK4_STABILITY * steps_per_interval)
            raise SimulationError(
                f"fixed-step RK4 is unstable here: step h = {h:.3g} times the largest gain "
                f"mu = {gain:g} is {h * gain:.3g} > {RK4_STABILITY:g}; use method cvodes, or "
                f"at least {need} steps per output interval (or more output samples)"
            )
    elif gain * (t[-1] - t[0]) > STIFF_LIMIT:
        raise SimulationError(
            f"mu = {gain:g} over t = {t[-1] - t[0]:g} is too stiff: CVODES would need about "
            f"{gain * (t[-1] - t[0]):.2g} steps (at most {STIFF_LIMIT:.0e}); lower mu (a "
            "heading settles on its bearing in about 1/mu time units, so mu = 1e3 is already "
            "instant) or shorten the run"
        )


def method_from(method: str | IntegratorMethod, **settings) -> IntegratorMethod:
    """The `IntegratorMethod` of `simulate`'s `method` and keyword settings.

    `settings` left at None take the method's own (or `IntegratorMethod`'s
    defaults for a method name); a setting given besides a method object is
    refused, so nothing is silently overridden.

    Examples
    --------
    >>> how = method_from("rk", steps_per_interval=8, rtol=None)
    >>> how.name, how.steps_per_interval, how.rtol
    ('rk', 8, 1e-08)
    """
    given = {k: v for k, v in settings.items() if v is not None}
    if isinstance(method, IntegratorMethod):
        if given:
            raise SimulationError(
                f"give {', '.join(sorted(given))} in the IntegratorMethod, not besides it"
            )
        return method
    if not isinstance(method, str):
        raise SimulationError(
            f"method must be an IntegratorMethod or one of {', '.join(METHODS)}, "
            f"got {type(method).__name__}"
        )
    return IntegratorMethod(method, **given)
