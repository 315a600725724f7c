"""Station placement: the bearing alpha that puts a new agent where it is wanted.

Definitions
-----------
- Lag of agent b behind agent r on a circling equilibrium: the angle about the circle's
  centre, measured along the direction of motion, that b must travel to reach r's current
  position, in [0, 2*pi). (Fig 2b: agent 4 with alpha_4 = pi/6 pursuing agent 1 has lag
  2*alpha_4 = 60 deg behind agent 1.) A new agent b pursuing parent p with bearing alpha_b
  trails p by lag = (2 alpha_b * sense) mod 2pi, sense = +1 for ccw (sin alpha > 0), -1 for
  cw; it exists only if sin(alpha_b) has the collective's sign. Lags add along chains.
- Margin of a placed agent: minus the largest real part of its own 2x2 block's eigenvalues
  in rescaled time tau. Positive = locally asymptotically stable. On a circling equilibrium
  (tau = 0) the block has det = 2 sin^2(alpha_ref) and trace = -(sin alpha_ref / sin alpha_b)
  cos(alpha_b) (docs: theory, 'The general branch block'), alpha_ref = the reference agent's alpha.
- Stations on pure-shape equilibria are (rho_tilde, theta) of the branch arc: theta = pi -
  alpha_b + 2 tau, rho_tilde = sin(alpha_b - tau)/sin(alpha_ref - tau); on rectilinear ones
  the bearing (theta = pi + alpha_b; the distance is neutral — say so instead of pretending
  to place it).

Margin as a smooth constraint (Routh-Hurwitz)
---------------------------------------------
Every eigenvalue ``lambda`` of the real 2x2 block A has ``Re lambda <= -m`` iff the
shifted block ``A + m I`` (eigenvalues ``lambda + m``) has no eigenvalue in the open right
half-plane. Its characteristic polynomial is ``s^2 - trace(A + mI) s + det(A + mI)``, and a
real quadratic has both roots in the open left half-plane iff both coefficients are
positive, so ``margin > m`` iff ``trace(A) + 2m < 0`` and ``det(A) + m trace(A) + m^2 > 0``
(``trace(A + mI) = trace A + 2m``, ``det(A + mI) = det A + m trace A + m^2``). The closure
(``<= 0``, ``>= 0``) is exactly ``margin >= m``. With ``q = sin(alpha_b - tau)/sin(alpha_ref
- tau)`` (> 0 wherever the agent exists) and ``c = 2 cos(alpha_b - 2 tau) - cos(alpha_b)``
(``cos alpha_b`` on circling), ``trace = -c/q``, so both rows are multiplied by q to remove
the 1/sin singularity: ``-c + 2 m q <= 0`` and ``q det - m c + m^2 q >= 0``.

Design
------
- One agent (`place_agent`): one 1-D IPOPT NLP per candidate parent, built once
  (cached per thread), the relative target lag, alpha_ref and min_margin as NLP
  parameters; started at the exact alpha and at both ends of the alpha range (the station
  error ``1 - cos`` can have a local minimum at each end of the feasible interval). The
  best parent holds the station exactly, then has the largest margin.
- Many agents (`place_agents`, `cover`): ONE NLP over every station at once. Decision
  vector: all N = n + k stations ``Z`` (lag behind the reference, in the fixed cyclic
  order sorted by target lag; existing agents fixed by equal bounds), the k new alphas and
  the smallest gap g. Links ``Z_j = Z_parent + 2 sense alpha_j - 2 pi wrap_j`` (lags add
  along chains), the Routh-Hurwitz rows, and adjacent gaps ``Z_i+1 - Z_i >= g`` (with
  ``g = min_separation`` fixed for target requests, maximised for coverage). The graph is
  built from MX array expressions (index vectors, no per-agent Python loop), cached on the
  sizes and the two index vectors (new agents' and parents' positions): the parent
  assignment is structure, so each call builds at most ``1 + max_passes`` graphs, never one
  per agent; targets, weights, wraps, alpha_ref and min_margin are NLP parameters. Parents:
  greedy nearest-ahead agent (existing, or an earlier new one when chains are allowed)
  whose exact station meets min_margin (plus 1e-6, so no parent is borderline), then up to
  `max_passes` improvement passes giving each agent the parent with the largest margin at
  the solved stations, re-solving and keeping the result only if it is better (smaller
  station error, larger gap, then larger smallest margin). Every pass is reported.
- Fixed parents (`place_agents(..., parents=...)` naming every new agent's parent, no
  separation): the NLP separates into one bearing per agent (`fixed`): built once per
  agent count from vectorised MX expressions, started at the closed-form bearing, then
  every station and margin re-checked in closed form with numpy (chains summed by pointer
  doubling). 10,000 agents take about 0.1 s end to end, 100,000 about 1.3 s. Input checks
  (`inputs`) are vectorised too. Every cached nlpsol belongs to one thread (one copy per
  thread, `cbopt._threads`); `clear_solver_caches` drops them for cold timings.
- Coverage: the count of new agents per arc between existing stations comes from the
  greedy allocation "next agent to the arc with the largest current gap arc/(n + 1)",
  which is optimal for max-min of decreasing functions; the NLP then places them.
- Sensitivities d(station)/d(alpha) and d(margin)/d(alpha) come from CasADi AD of one
  cached Function of the closed forms.
- New agents get gain mu = 1: stations and margins live on the CB manifold and do not
  depend on mu. Agents are appended in the order given; every result is frozen and
  carries the new `CBSystem`.
"""

from ._caches import clear_solver_caches as clear_solver_caches
from ._common import branch_values as branch_values
from .many import cover as cover
from .many import place_agents as place_agents
from .results import AgentTable as AgentTable
from .results import Candidate as Candidate
from .results import MultiPlacement as MultiPlacement
from .results import PlacedAgent as PlacedAgent
from .results import Placement as Placement
from .robust import RobustPlacement as RobustPlacement
from .robust import place_robust as place_robust
from .single import place_agent as place_agent
from .single import place_pure_shape as place_pure_shape
from .single import place_rectilinear as place_rectilinear

__all__ = [
    "AgentTable",
    "Candidate",
    "MultiPlacement",
    "PlacedAgent",
    "Placement",
    "branch_values",
    "clear_solver_caches",
    "cover",
    "place_agent",
    "place_agents",
    "place_pure_shape",
    "place_rectilinear",
]
