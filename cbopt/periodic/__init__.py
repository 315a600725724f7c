"""Periodic orbits of a branch agent with alpha = +-pi/2 on a circling cycle.

The paper's Section "A Special Case: Periodic Orbits in the Pure Shape Space",
with its corrections (docs: theory, 'Periodic orbits'). A branch agent ``b`` with
``alpha_b = +pi/2`` (``sign = +1``) or ``-pi/2`` (``sign = -1``) pursues an agent
of a component whose cycle sits at its circling equilibrium. Its arc's shape
``(theta, rho_tilde)`` (the paper's ``(theta_1n, rho_tilde_n1)``) then obeys, in
rescaled time ``tau`` (``d tau = dt / rho_ref``), eq. halfPiDynamics::

    theta'     = (sign + sin theta) / rho_tilde - 2 sin alpha_ref,
    rho_tilde' = -cos theta,

whatever agent of the component ``b`` pursues: the target's arc term
``(sin alpha_j + sin theta_j) / rho_tilde_j`` equals ``2 sin alpha_ref`` on the
circling equilibrium. The dynamics are built from `CBModel.pure_shape_dynamics`
(nothing is re-derived); the closed forms are only used for classification.

Conventions
-----------
- ``alpha_ref`` is the bearing angle of the component's reference agent (the paper's
  alpha_1), wrapped to (-pi, pi]; ``sigma = sign * sin(alpha_ref)``.
- Conserved quantity: ``E = rho_tilde (1 + sign sin theta) -
  sign rho_tilde^2 sin alpha_ref``; the paper's E for ``sign = +1``, the mirror
  E- for ``sign = -1`` (docs: theory, 'The mirror case').
- Reverser ``F(theta, rho_tilde) = (pi - theta, rho_tilde)`` (paper's Lemma, both
  signs); its fixed-point set, the lines ``theta = +-pi/2``, is also the
  ``rho_tilde' = 0`` nullcline.
- ``sigma > 0``: centre at ``(sign pi/2, 1/|sin alpha_ref|)`` with eigenvalues
  ``+-j sqrt(2) |sin alpha_ref|`` and ``E_c = 1/|sin alpha_ref|``; librations for
  ``0 < E < E_c``, rotations (theta winds) for ``E < 0``, and the separatrix
  ``E = 0`` ends in collision. ``sigma < 0``: every orbit is a rotation.
- Periods are in ``tau``; in real time they scale by ``rho_ref`` (constant on a
  circling cycle). Angles in orbit samples are wrapped to (-pi, pi].
- Validation: ``alpha_b`` must be ``+-pi/2`` to 1e-12 and `circling` must hold for the
  cycle plus the chain from b's target to it. Not `circling` of the whole system:
  its sign rule covers every branch, so with ``sin alpha_ref < 0`` it would reject
  the ``pi/2`` branch itself (Fig 3a), while the theorem needs only a circling
  cycle: agents not upstream of b do not enter b's equations (docs: theory, 'The
  premise: a circling cycle is enough').

Modules
-------
The code lives in private modules; import every name from ``cbopt.periodic``.

- ``_dynamics``: the closed forms (`Centre`, `conserved_quantity`, `centre`, the
  separatrix's collision time), the validated set-up of the branch agent
  (``ALPHA_TOL``) and `branch_dynamics_2d`.
- ``_orbits``: `Orbit` and `orbit_through`, integration of one orbit and its period
  from the reverser's fixed lines (``KINDS``).
- ``_portrait``: `phase_portrait`, the data for paper Figs 3 and 4.
"""

from ._dynamics import ALPHA_TOL as ALPHA_TOL
from ._dynamics import Centre as Centre
from ._dynamics import branch_dynamics_2d as branch_dynamics_2d
from ._dynamics import centre as centre
from ._dynamics import conserved_quantity as conserved_quantity
from ._orbits import KINDS as KINDS
from ._orbits import Orbit as Orbit
from ._orbits import orbit_through as orbit_through
from ._portrait import phase_portrait as phase_portrait

__all__ = [
    "ALPHA_TOL",
    "KINDS",
    "Centre",
    "Orbit",
    "branch_dynamics_2d",
    "centre",
    "conserved_quantity",
    "orbit_through",
    "phase_portrait",
]
