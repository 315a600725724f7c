"""Placing a branch agent on a circling station: open-loop steering and feedback holding.

A branch agent ``b`` pursuing ``p`` with constant ``alpha_b`` on a circling
equilibrium settles (if its margin is > 0) on the circle ``lag = 2 |alpha_b|``
behind ``p`` in the direction of motion (docs: theory, 'Stations and lags'), so a station at ``lag``
needs ``alpha* = lag / 2`` (counter-clockwise circling, ``sin alpha_ref > 0``)
or ``alpha* = -lag / 2`` (clockwise). Its own 2x2 block has margin > 0 iff
``cos alpha* > 0`` (docs: theory, 'The general branch block'), so stations more than
180 deg behind the target are unstable at constant alpha.

- `steer_to_station` chooses a piecewise-constant schedule ``alpha_b(t)`` that
  brings ``b`` to its station by a given time under a steering-rate bound and a
  safety distance: direct multiple shooting over one CasADi integrator per
  segment (built once, mapped over the segments), solved by IPOPT, then checked
  by an independent piecewise `cbopt.simulate` run.
- `hold_station` holds a station, stable or not, by state feedback on ``alpha_b``:
  LQR on the agent's own linear block (`cbopt.linear`), closed around the full
  nonlinear model in CasADi. The linear block treats a change of ``alpha_b`` as
  an instant jump of the heading; in the full model the heading follows with gain
  ``mu`` (``kappa_b' = -mu sin(kappa_b - alpha_b)``), which on Fig 2b's 200 deg
  station slows the designed decay rate 0.76 to 0.058. `heading_model` adds that
  lag, and ``design="heading"`` designs the gain on it (decay rate 0.41).
- `transient_example` and `feedback_example` are the worked examples (drawn and
  saved by `cbopt.plotting.steering.transient_demo` and ``feedback_demo``).

Station error: ``(wrap(theta_b - theta*), rho_b / rho_ref - rho_tilde*)`` (paper
eq. 3 shape variables of b's arc; ``theta*`` and ``rho_tilde*`` from
`cbopt.equilibria.circling`), its Euclidean norm being "the" error; the heading
error ``kappa_b - alpha*`` (off the CB manifold) is reported besides. Times are
real time ``t``; linear models are in rescaled time ``tau`` (``dt = rho_ref dtau``),
and `hold_station` starts at reference arc length 1, so there ``t = tau``.
Angles in radians.
"""

from .examples import feedback_example as feedback_example
from .examples import transient_example as transient_example
from .examples import write_summary as write_summary
from .feedback import FeedbackResult as FeedbackResult
from .feedback import heading_model as heading_model
from .feedback import hold_station as hold_station
from .shooting import ShootingOptions as ShootingOptions
from .shooting import SteeringResult as SteeringResult
from .shooting import steer_to_station as steer_to_station
from .stations import BranchStation as BranchStation
from .stations import branch_station as branch_station
from .stations import corotating_positions as corotating_positions
from .stations import station_error as station_error
from .stations import station_lags as station_lags
from .stations import station_state as station_state

__all__ = [
    "BranchStation",
    "FeedbackResult",
    "ShootingOptions",
    "SteeringResult",
    "branch_station",
    "corotating_positions",
    "feedback_example",
    "heading_model",
    "hold_station",
    "station_error",
    "station_lags",
    "station_state",
    "steer_to_station",
    "transient_example",
    "write_summary",
]
