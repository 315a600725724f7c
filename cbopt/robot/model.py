"""Non-ideal agents: what a robot does differently from the ideal CB unicycle.

A `RobotModel` is plain data handed to `cbopt.simulate.simulate` (keyword
``robot``). Every effect is an option of the one statement of the CB law
(`cbopt._law.RobotLaw`), so the simulated model, its turn rates and its
Jacobians come from the same expressions as the ideal model:

- **turn-rate saturation** ``|u_i| <= u_max`` (rad per unit time), smooth
  (``u_max tanh(u / u_max)``) or hard (clipped);
- **bearing noise**: each agent's measured kappa and theta carry errors drawn
  from ``N(0, noise^2)`` (radians), held constant for ``noise_dt`` time units
  and then redrawn; the draws come from ``numpy.random.default_rng(seed)``, so
  a run is reproducible by its seed;
- **parameter mismatch**: agent i implements ``alpha_i + alpha_error_i``
  (radians) and ``mu_i (1 + mu_error_i)``; zero errors leave the system as
  it is (the nominal run, bit for bit);
- **sensing delay**: the bearings the law uses are those of ``delay`` time
  units earlier (the range rho is current); before the start the agents
  hold the initial bearings;
- **speeds** ``v_i`` instead of unit speed (the law's line-of-sight term
  uses them: ``(v_i sin kappa + v_j sin theta) / rho``).

Which analysis covers which effect: the equilibria and stability theory assume
unit speeds (refused otherwise, `RobotModel.require_analysable`); it holds for a
hard saturation whose limit the station's steady turn rate stays below (then the
clip is inactive near the station) and is refused at the kink itself; Jacobians
of a saturated model are taken of the smooth saturation only.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from numbers import Real

import numpy as np

from .._law import SATURATIONS
from ..errors import CBoptError
from ..system import CBSystem

__all__ = ["PerAgent", "RobotModel", "RobotModelError"]

PerAgent = float | tuple[float, ...]


class RobotModelError(CBoptError):
    """A `RobotModel` that is malformed, or that an analysis does not cover."""


def _values(name: str, value, n: int) -> np.ndarray:
    """One value per agent from a number or a sequence of n numbers."""
    out = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else None
    if out is None:
        out = np.asarray(value, dtype=float).reshape(-1)
        if out.size != n:
            raise RobotModelError(f"{name} needs one value per agent ({n}), got {out.size}")
    return out


@dataclass(frozen=True)
class RobotModel:
    """How the agents differ from ideal unit-speed CB unicycles.

    Parameters
    ----------
    u_max : float, optional
        Turn-rate limit (rad per unit time); None: unlimited.
    saturation : {"smooth", "hard"}
        ``u_max tanh(u / u_max)`` or ``clip(u, -u_max, u_max)``.
    noise : float
        Standard deviation of the bearing errors on kappa and theta (rad).
    noise_dt : float
        How long each draw of the errors holds (time units).
    seed : int
        Seed of the errors' random generator.
    alpha_error : float or tuple of float
        Added to each agent's alpha (rad); one value for all, or one per agent.
    mu_error : float or tuple of float
        Relative gain error: agent i implements ``mu_i (1 + mu_error_i)``.
    delay : float
        Sensing delay of the measured bearings (time units).
    speed : float or tuple of float, optional
        Speeds (length per time unit); None: unit speed.

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system
    >>> from cbopt.simulate import simulate
    >>> s = cb_system("1>2,2>3,3>1,4>1", np.pi * np.array([1 / 3, 1 / 4, 5 / 12, 1 / 6]))
    >>> x0 = [0, 0, 0, 2, 0, 1, 1, 2, 2, -1, 1, 0]
    >>> traj = simulate(s, x0, np.linspace(0, 5, 6), robot=RobotModel(u_max=0.5))
    >>> bool(np.max(np.abs(traj.stats["turn_rates"])) <= 0.5)
    True
    """

    u_max: float | None = None
    saturation: str = "smooth"
    noise: float = 0.0
    noise_dt: float = 1.0
    seed: int = 0
    alpha_error: PerAgent = 0.0
    mu_error: PerAgent = 0.0
    delay: float = 0.0
    speed: PerAgent | None = None

    def __post_init__(self) -> None:
        for name in ("alpha_error", "mu_error", "speed"):
            value = getattr(self, name)
            if value is not None and np.ndim(value) > 0:
                object.__setattr__(self, name, tuple(float(v) for v in np.ravel(value)))
        if self.u_max is not None and not (_finite(self.u_max) and self.u_max > 0):
            raise RobotModelError(f"u_max must be finite and > 0 (or None), got {self.u_max!r}")
        if self.saturation not in SATURATIONS:
            raise RobotModelError(
                f"saturation must be one of {', '.join(SATURATIONS)}, got {self.saturation!r}"
            )
        for name in ("noise", "delay"):
            if not (_finite(getattr(self, name)) and getattr(self, name) >= 0):
                raise RobotModelError(
                    f"{name} must be finite and >= 0, got {getattr(self, name)!r}"
                )
        if not (_finite(self.noise_dt) and self.noise_dt > 0):
            raise RobotModelError(f"noise_dt must be finite and > 0, got {self.noise_dt!r}")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise RobotModelError(f"seed must be an integer >= 0, got {self.seed!r}")
        for name in ("alpha_error", "mu_error", "speed"):
            value = getattr(self, name)
            if value is not None and not all(_finite(v) for v in np.ravel(value)):
                raise RobotModelError(f"{name} must be finite, got {value!r}")
        if self.speed is not None and np.min(self.speed) <= 0:
            raise RobotModelError(f"speeds must be > 0, got {self.speed!r}")

    # ------------------------------------------------------------ per system
    def speeds(self, n: int) -> np.ndarray | None:
        """Each agent's speed, or None at unit speed (all exactly 1)."""
        if self.speed is None:
            return None
        v = _values("speed", self.speed, n)
        return None if np.all(v == 1.0) else v

    def implemented(self, system: CBSystem) -> CBSystem:
        """The system the agents implement: ``alpha + alpha_error``, ``mu (1 + mu_error)``.

        `system` itself (the same object) when both errors are zero.
        """
        n = system.n
        da, dm = _values("alpha_error", self.alpha_error, n), _values("mu_error", self.mu_error, n)
        if not (np.any(da) or np.any(dm)):
            return system
        mu = np.asarray(system.mu) * (1.0 + dm)
        if np.min(mu) <= 0:
            raise RobotModelError(f"mu_error must keep every gain > 0 (mu_error > -1), got {dm}")
        alpha = tuple((np.asarray(system.alpha) + da).tolist())
        return CBSystem(system.graph, alpha, tuple(mu.tolist()))

    def dynamic(self, n: int) -> bool:
        """Whether a run needs the non-ideal integrator (beyond changed parameters)."""
        return bool(
            self.u_max is not None or self.noise > 0 or self.delay > 0 or self.speeds(n) is not None
        )

    def require_analysable(self, n: int, what: str = "the stability analysis") -> None:
        """Raise `RobotModelError` if `what` (equilibria, Jacobians) cannot cover this model."""
        if self.speeds(n) is not None:
            raise RobotModelError(
                f"{what} assumes unit speed: the theory of CB stations does not cover "
                "heterogeneous speeds; simulate them instead (leave speed=None for analysis)"
            )
        if self.u_max is not None and self.saturation == "hard":
            raise RobotModelError(
                f"{what} differentiates the law: use saturation='smooth' (the hard clip has "
                "no derivative at its kink)"
            )


def _finite(value) -> bool:
    return isinstance(value, Real) and not isinstance(value, bool) and math.isfinite(value)
