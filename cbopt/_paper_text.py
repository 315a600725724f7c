"""The paper's statements and cbopt's corrections, as `cbopt.paper` reports them.

Private module: `cbopt.paper` pairs each text with what cbopt computes. For every claim,
``STATEMENTS[key] = (paper, correction)``: what the paper says as printed (or
`NOT_IN_PAPER`), and the corrected statement with its reason in one or two sentences
(or `HOLDS_AS_PRINTED`, possibly followed by an extension), readable without the paper.
Notation as in `cbopt.paper`'s report: alpha_i bearing angles, theta_i and rho_i the arc
from agent i to its target, rho_tilde_i = rho_i / rho_12, tau the rescaled time, m the
cycle length, n the paper's branch agent.
"""

from __future__ import annotations

HOLDS_AS_PRINTED = "none: holds as printed"
"""The correction text of a claim the paper gets right."""

NOT_IN_PAPER = "(not in the paper)"
"""The paper text of a result beyond the paper."""

FIG2A_CORRECTION = (
    f"{HOLDS_AS_PRINTED} (the figure). Its alphas violate the printed rectilinear "
    "condition of Prop 3.1(1), which cannot hold for a 3-cycle; the corrected condition "
    "admits them (claim prop3.1-rectilinear)"
)
"""Fig 2a is right, its Prop 3.1(1) condition is not."""

STATEMENTS: dict[str, tuple[str, str]] = {
    "prop3.1-rectilinear": (
        "a rectilinear relative equilibrium (all headings equal, theta_i = pi + alpha_i) "
        "exists iff alpha_i = pi + alpha_{i-1} for every cycle agent, with arbitrary side "
        "lengths",
        "it exists iff some side lengths rho_i > 0 close the cycle, sum over the cycle of "
        "rho_i exp(j alpha_i) = 0: the directions exp(j alpha_i) do not lie in a closed "
        "half-plane (largest circular gap < pi), or they are collinear with both senses "
        "present (the gap rule). The printed condition cannot hold for odd m: once around "
        "an m-cycle it gives alpha_1 = alpha_1 + m pi, yet Fig 2a is a rectilinear 3-cycle. "
        "Nor are the side lengths arbitrary: closure leaves a cone of solutions, with m - 3 "
        "free cycle ratios besides the scale (m - 2 when collinear) and free branch distances",
    ),
    "prop3.1-circling": (
        "a circling relative equilibrium (every agent on one circle) exists iff all "
        "sin(alpha_i) share a sign and sum alpha_i = 0",
        "the cycle's alphas must sum to k pi for an integer k (|k|: how often the cycle's "
        "polygon winds around the centre), not to 0: with theta_i = pi - alpha_i the "
        "heading advances by 2 alpha_i along each arc, so heading closure needs only "
        "2 sum alpha_i = 0 (mod 2 pi), and with all sin(alpha_i) of one sign and alpha_i in "
        "(-pi, pi] the sum is never 0 (Fig 2b's alphas sum to pi). The sign condition holds as "
        "printed, over the cycle and every branch",
    ),
    "station": (
        "alpha_n sets the branch agent's position (its station) on the circle",
        f"{HOLDS_AS_PRINTED}. Made precise: on a circling equilibrium every agent trails "
        "the agent it pursues by the central angle 2|alpha_i| in the direction of motion "
        "(polar angle psi_i = psi_target(i) - 2 alpha_i about the centre); along a chain "
        "the lags add",
    ),
    "prop3.2": (
        "pure-shape equilibria (constant shape, size changing at the rate lambda') with "
        "tau_k = (sum alpha - k pi)/m and, for the branch agent n pursuing agent 1, "
        "theta = pi - alpha_n + 2 tau_k, rho_tilde = sin(alpha_n - tau_k)/sin(alpha_1 - tau_k)",
        f"{HOLDS_AS_PRINTED}, and for every k = 0..m-1 and every branch and chain agent (the "
        "derivation uses only the target's arc term, the same on every arc at the "
        "equilibrium). Equilibrium k exists iff every sin(alpha_i - tau_k) has one sign; "
        "lambda' = 2 sin(tau_k) sin(alpha_1 - tau_k) is also d rho_12/dt in real time",
    ),
    "periodic": (  # both periodic-alpha1=+-pi/3 claims
        "a branch agent with alpha_n = pi/2 on a circling cycle (premise: the "
        "circling conditions, including sin(alpha_n) sin(alpha_1) > 0) conserves "
        "E = rho_tilde (1 + sin theta) - rho_tilde^2 sin alpha_1; centre eigenvalues "
        "+-j sqrt(2) sin(alpha_1); every solution is periodic",
        "E is conserved. The centre (pi/2, 1/sin alpha_1) exists only for "
        "sin alpha_1 > 0, with eigenvalues +-j sqrt(2) |sin alpha_1|; for "
        "sin alpha_1 < 0 every orbit is a rotation (theta winds). The premise needs "
        "only a circling cycle: as printed it excludes sin alpha_1 < 0, yet Fig 3a uses "
        "alpha_1 = -pi/3. Not every solution is periodic: for sin alpha_1 > 0 the level "
        "E = 0 is an orbit with theta' = -sin alpha_1 that reaches rho_tilde = 0, a "
        "collision, at tau = ((theta_0 + pi/2) mod 2 pi) / sin alpha_1",
    ),
    "prop4.1": (
        "3 agents (1<->2, 3 pursues 1), beta = (alpha_1 + alpha_2)/2: agent 3's block at the "
        "pure-shape equilibrium has det = 2 cos^2(alpha_1 - beta); the pure shape is stable "
        "iff 2 cos(alpha_1 + alpha_2 - alpha_3) + cos(alpha_3) < 0; circling (alpha_2 = "
        "pi - alpha_1) is stable iff cos alpha_3 > 0",
        f"{HOLDS_AS_PRINTED} (on the 2-cycle only k = 1 is admissible). It generalises to "
        "any branch agent b of any graph: its own 2x2 block has det = 2 sin^2(alpha_1 - tau) "
        "and is stable iff 2 cos(alpha_b - 2 tau) - cos(alpha_b) > 0 (circling: cos alpha_b "
        "> 0)",
    ),
    "remark4.1": (
        "at the rectilinear equilibrium the branch eigenvalues are -cos(alpha_3)/rho_tilde "
        "and 0 (a continuum of equilibria)",
        f"{HOLDS_AS_PRINTED}; the 0 is the free branch distance (a neutral direction along "
        "the continuum), and the continuum attracts iff cos(alpha_3) > 0",
    ),
    "fig2c-bad-branch": (
        NOT_IN_PAPER,
        "result beyond the paper: on Fig 2c's expanding spiral (alpha = 2pi/3 on the 3-cycle, "
        "tau_1 = pi/3, lambda' = 1.5) a branch agent with alpha_4 = -pi/5 has no station, "
        "since sin(alpha_4 - tau_1) < 0 < sin(alpha_1 - tau_1), and no collision in finite "
        "rescaled time either. It settles into a tail chase behind agent 1 "
        "(theta_4 -> pi + alpha_4), where d rho_4/dt = tan(alpha_4) u_1 rho_4 with agent 1 "
        "turning at u_1 = omega / rho_12, omega = 2 sin(alpha_1 - tau_1) cos(tau_1) = "
        "sqrt(3)/2, and rho_12 ~ lambda' t: so rho_41 ~ t^-p with p = tan(pi/5) omega / "
        "lambda' = 0.4195, and rho_tilde_41 decays exponentially in tau. Whether a given "
        "collision distance is reached within a run depends on the start",
    ),
    "pitfall-example": (
        NOT_IN_PAPER,
        "result beyond the paper: a cycle's eigenvalues must come from coordinates that "
        "satisfy the closure constraints. The shape ODE in (theta, rho_tilde) with closure "
        "dropped has extra transverse eigenvalues, which can be unstable: on the graph "
        "1>2,2>1,3>1 with alpha = (-0.4631, 1.6642, -0.8383) the physical eigenvalues are "
        "-0.4329 +- 0.5332j (stable), while the unconstrained Jacobian adds 0.8014 +- 0.5489j, "
        "so integrated unconstrained a 1e-9 kick grows like exp(0.80 tau); on the 3-cycle "
        "1>2,2>3,3>1 the same alphas give -0.3469 and -1.7262, with 0.7143 +- 0.5369j added. "
        "cbopt linearises in similarity coordinates, where closure holds by construction",
    ),
    "collinear-rectilinear": (
        NOT_IN_PAPER,
        "result beyond the paper: a collinear rectilinear cycle is neutral along its family "
        "of side lengths, and -sum cos(alpha_i)/rho_tilde_i is the trace of its cycle block, "
        "the sum of its m - 2 transverse eigenvalues. Only for m = 3 is it the transverse "
        "eigenvalue; from m = 4 on its sign does not decide stability, so cbopt always takes "
        "the verdict from the exact spectrum",
    ),
}
"""(paper, correction) of every claim but Fig 2's, by claim key."""
