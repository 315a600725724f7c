"""Symbolic CasADi models of CB pursuit on any pursuit graph.

Every model is a `casadi.Function` with named inputs and outputs, built once per
graph *structure* (alphas and gains are inputs, so one model serves every
parameter value) and vectorised: each quantity is one MX array expression over
all agents, never one symbolic expression per agent, so building and evaluating
the models for 100,000 agents takes well under a second. Their numpy twins for
many samples at once live in the private `cbopt._shape_numeric`.

Conventions (paper, as corrected)
---------------------------------
- Agent ``i`` pursues ``j = target(i)``; every arc is named by its pursuer.
- Full state ``x`` (length 3n): agent i's position ``(x[3i], x[3i+1])`` and
  heading ``phi_i = x[3i+2]`` (radians, counter-clockwise from the world x axis).
  Unit speed: ``r_i' = (cos phi_i, sin phi_i)``, ``phi_i' = u_i`` (paper eq. 1).
- Parameters ``p = [alpha; mu]`` (length 2n).
- Shape variables per arc i (paper eq. 3): ``kappa_i`` from agent i's heading to
  the line of sight i->j, ``theta_i`` (the paper's theta_ji) from agent j's
  heading to the line of sight j->i, both counter-clockwise, in (-pi, pi];
  ``rho_i = |r_j - r_i|``.
- CB law (paper eq. 6): ``u_i = mu_i sin(kappa_i - alpha_i) + (sin kappa_i +
  sin theta_i)/rho_i``.
- Each weakly connected component c has a reference agent ``ref_c`` (the first
  given cycle agent) and reference arc ``ref_c -> target(ref_c)``;
  ``rho_tilde_i = rho_i / rho_ref`` and the rescaled time ``d tau = dt / rho_ref``
  are per component (paper eqs. 12-16).
- Similarity coordinates ``w`` (closure by construction; docs: theory,
  'The unconstrained-closure pitfall'): on the CB manifold the state is positions only, and
  ``w_i = (z_i - z_ref) / (z_target(ref) - z_ref)`` in complex notation. ``w`` of
  the reference agent (0) and its target (1) are fixed, so the state holds the
  other ``n - 2C`` agents' ``w`` as a 2 x (n - 2C) array (column major).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from functools import cached_property

import casadi as ca
import numpy as np

from . import _law as law
from ._law import CASADI
from ._shape_numeric import shape_numeric  # noqa: F401 (cbopt.simulate imports it from here)
from ._structure import GraphStructure as GraphStructure
from ._structure import maybe_expand
from ._structure import tree_prefix_sum as tree_prefix_sum
from .angles import wrap_smooth
from .graph import PursuitGraph

__all__ = [
    "CBModel",
    "GraphStructure",
    "mapped",
    "model_for",
    "model_for_structure",
    "tree_prefix_sum",
]


@functools.lru_cache(maxsize=64)
def mapped(f: ca.Function, count: int) -> ca.Function:
    """`f` evaluated over `count` columns at once (serial map), built once per size.

    For plain Functions (models, Jacobians), which threads may share; solvers
    need one copy per thread (`cbopt._threads`).
    """
    return f.map(count)


def _columns(x: ca.MX, n: int) -> tuple[ca.MX, ca.MX, ca.MX]:
    """x, y and heading of every agent (columns) of a flat full state ``x[3n]``."""
    xm = ca.reshape(x, 3, n)
    return xm[0, :].T, xm[1, :].T, xm[2, :].T


@dataclass(frozen=True)
class CBModel:
    """All symbolic models of one graph structure (built lazily, then reused).

    Every model is built from the one statement of the CB law in the private
    `cbopt._law` (shape variables, steering law, shape dynamics), so the full
    model, the fast right-hand side that simulations integrate, the shape
    models and their Jacobians cannot drift apart. Obtain one with `model_for`;
    never build it inside a loop.
    """

    structure: GraphStructure

    @property
    def n(self) -> int:
        """Number of agents."""
        return self.structure.n

    # ------------------------------------------------------------------ full model
    def _full_expressions(self, hoisted: bool = False):
        n = self.n
        x = ca.MX.sym("x", 3 * n)
        if hoisted:
            p = ca.MX.sym("q", 3 * n)
            cos_a, sin_a, mu = p[:n], p[n : 2 * n], p[2 * n :]
        else:
            p = ca.MX.sym("p", 2 * n)
            cos_a, sin_a, mu = ca.cos(p[:n]), ca.sin(p[:n]), p[n:]
        px, py, phi = _columns(x, n)
        hx, hy, u, arcs = law.full_dynamics(
            CASADI, px, py, phi, cos_a, sin_a, mu, self.structure.targets
        )
        xdot = ca.reshape(ca.horzcat(hx, hy, u).T, 3 * n, 1)
        return x, p, xdot, u, arcs

    @cached_property
    def dynamics(self) -> ca.Function:
        """Full closed-loop model ``(x[3n], p[2n]) -> xdot[3n]`` (paper eqs. 1, 6)."""
        x, p, xdot, _, _ = self._full_expressions()
        f = ca.Function("cb_dynamics", [x, p], [xdot], ["x", "p"], ["xdot"])
        return maybe_expand(f, self.n)

    @cached_property
    def hoisted_dynamics(self) -> ca.Function:
        """The full model with hoisted parameters: ``(x[3n], q[3n]) -> xdot[3n]``.

        ``q = [cos alpha; sin alpha; mu]`` (`cbopt.rhs.hoisted_parameters`), so an
        evaluation computes only cos and sin of the headings and one square root
        per arc. The same expressions as `dynamics`; an MX Function, which
        `cbopt.rhs.fast_dynamics` expands or compiles for simulation.
        """
        x, q, xdot, _, _ = self._full_expressions(hoisted=True)
        return ca.Function("cb_fast_dynamics", [x, q], [xdot], ["x", "q"], ["xdot"])

    @cached_property
    def dynamics_jacobian(self) -> ca.Function:
        """Exact (AD) Jacobian ``(x, p) -> d xdot / d x`` (sparse, 3n x 3n)."""
        x, p, xdot, _, _ = self._full_expressions()
        jac = ca.jacobian(xdot, x)
        f = ca.Function("cb_dynamics_jac", [x, p], [jac], ["x", "p"], ["jac_xdot_x"])
        return maybe_expand(f, self.n)

    @cached_property
    def controls(self) -> ca.Function:
        """CB steering ``(x, p) -> u[n]`` (paper eq. 6)."""
        x, p, _, u, _ = self._full_expressions()
        return maybe_expand(ca.Function("cb_controls", [x, p], [u], ["x", "p"], ["u"]), self.n)

    @cached_property
    def shape(self) -> ca.Function:
        """Shape variables ``x -> kappa[n], theta[n], rho[n]`` (paper eq. 3)."""
        x, _, _, _, a = self._full_expressions()
        kappa, theta = ca.atan2(a.sin_kappa, a.cos_kappa), ca.atan2(a.sin_theta, a.cos_theta)
        f = ca.Function("cb_shape", [x], [kappa, theta, a.rho], ["x"], ["kappa", "theta", "rho"])
        return maybe_expand(f, self.n)

    # ------------------------------------------------------------- shape dynamics
    @cached_property
    def shape_dynamics(self) -> ca.Function:
        """Closed-loop shape dynamics off the CB manifold (paper eqs. 2, 7).

        ``(kappa, theta, rho, p) -> kappa_dot, theta_dot, rho_dot`` in real time.
        """
        n = self.n
        kappa, theta, rho = (ca.MX.sym(s, n) for s in ("kappa", "theta", "rho"))
        p = ca.MX.sym("p", 2 * n)
        alpha, mu = p[:n], p[n:]
        rates = law.shape_rates(
            CASADI,
            ca.sin(kappa),
            ca.cos(kappa),
            ca.sin(theta),
            ca.cos(theta),
            1.0 / rho,
            ca.cos(alpha),
            ca.sin(alpha),
            mu,
            self.structure.targets,
        )
        f = ca.Function(
            "cb_shape_dynamics",
            [kappa, theta, rho, p],
            list(rates),
            ["kappa", "theta", "rho", "p"],
            ["kappa_dot", "theta_dot", "rho_dot"],
        )
        return maybe_expand(f, n)

    def _manifold_expressions(self, lengths: str):
        """Symbols theta, lengths, alpha and the manifold rates (`cbopt._law`)."""
        n = self.n
        theta, rho, alpha = (ca.MX.sym(s, n) for s in ("theta", lengths, "alpha"))
        rates = law.manifold_rates(
            CASADI,
            ca.sin(theta),
            ca.cos(theta),
            1.0 / rho,
            ca.cos(alpha),
            ca.sin(alpha),
            self.structure.targets,
        )
        return theta, rho, alpha, rates

    @cached_property
    def manifold_dynamics(self) -> ca.Function:
        """Shape dynamics on the CB manifold (paper eqs. 8 and 11), real time.

        ``(theta, rho, alpha) -> theta_dot, rho_dot`` with
        ``theta_i' = s_i - s_target(i)``, ``s_i = (sin alpha_i + sin theta_i)/rho_i``.
        The cycle's closure constraints are not enforced: its Jacobian has
        spurious transverse modes, which can be unstable (docs: theory,
        'The unconstrained-closure pitfall').
        """
        theta, rho, alpha, rates = self._manifold_expressions("rho")
        f = ca.Function(
            "cb_manifold_dynamics",
            [theta, rho, alpha],
            list(rates),
            ["theta", "rho", "alpha"],
            ["theta_dot", "rho_dot"],
        )
        return maybe_expand(f, self.n)

    def _pure_shape_expressions(self):
        st = self.structure
        theta, rt, alpha, (theta_dot, rho_dot) = self._manifold_expressions("rho_tilde")
        th_dot, rt_dot, lam_dot = law.rescaled_rates(
            CASADI, theta_dot, rt, rho_dot, st.component, st.references
        )
        return theta, rt, alpha, th_dot, rt_dot, lam_dot

    @cached_property
    def pure_shape_dynamics(self) -> ca.Function:
        """Pure-shape dynamics in rescaled time (paper eqs. 12-16, any graph).

        ``(theta, rho_tilde, alpha) -> theta_dot, rho_tilde_dot, lambda_dot[C]``,
        derivatives with respect to each component's tau. The reference arcs'
        ``rho_tilde`` must be 1 (then their derivative is 0). The closure
        constraints are not enforced: for cycles use `similarity_dynamics`.
        """
        theta, rt, alpha, th_dot, rt_dot, lam_dot = self._pure_shape_expressions()
        f = ca.Function(
            "cb_pure_shape",
            [theta, rt, alpha],
            [th_dot, rt_dot, lam_dot],
            ["theta", "rho_tilde", "alpha"],
            ["theta_dot", "rho_tilde_dot", "lambda_dot"],
        )
        return maybe_expand(f, self.n)

    # ------------------------------------------------------ similarity coordinates
    def _w_full(self, w: ca.MX) -> ca.MX:
        """Assemble the 2 x n array of all ``w`` from the free ones."""
        st = self.structure
        base = np.zeros((2, st.n))
        base[0, [st.targets[r] for r in st.references]] = 1.0
        full = ca.MX(ca.DM(base))
        if st.free.size:
            full[:, st.free.tolist()] = w
        return full

    def _similarity_expressions(self):
        st = self.structure
        n, nf = st.n, st.free.size
        comp, refs = list(st.component), list(st.references)
        w = ca.MX.sym("w", 2, nf)
        alpha = ca.MX.sym("alpha", n)
        wf = self._w_full(w)
        wx, wy = wf[0, :].T, wf[1, :].T
        wdx, wdy, delta_x, delta_y, sin_t, cos_t, r, vx, vy = law.similarity_rates(
            CASADI, wx, wy, ca.cos(alpha), ca.sin(alpha), st.targets, refs, comp
        )
        take = CASADI.take
        free = st.free.tolist()
        wdot = ca.horzcat(take(wdx, free), take(wdy, free)).T if nf else ca.MX(2, 0)
        theta = ca.atan2(sin_t, cos_t)
        return w, alpha, wdot, delta_x, delta_y, theta, r, vx, vy

    @cached_property
    def similarity_dynamics(self) -> ca.Function:
        """Pure-shape dynamics in similarity coordinates, rescaled time.

        ``(w[2 x nfree], alpha) -> w_dot, lambda_dot[C], omega[C]``: the CB-manifold
        motion of positions modulo translation, rotation and scale, with
        ``d/d tau = rho_ref d/dt``. ``lambda_dot`` is ``d ln rho_ref / d tau``
        (equal to ``d rho_ref / dt``) and ``omega`` the turn rate of the reference
        arc's direction in tau. Closure holds by construction.
        """
        w, alpha, wdot, lx, ly, _, _, _, _ = self._similarity_expressions()
        f = ca.Function(
            "cb_similarity",
            [w, alpha],
            [wdot, lx, ly],
            ["w", "alpha"],
            ["w_dot", "lambda_dot", "omega"],
        )
        return maybe_expand(f, self.n)

    @cached_property
    def similarity_jacobian(self) -> ca.Function:
        """Exact Jacobian of `similarity_dynamics`: ``(w, alpha) -> d vec(w_dot)/d vec(w)``.

        Also returns ``d vec(w_dot) / d alpha`` (the input matrix for alpha
        perturbations). ``vec`` is column major: agent k's (x, y) are entries 2k, 2k+1.
        """
        w, alpha, wdot, _, _, _, _, _, _ = self._similarity_expressions()
        f = ca.Function(
            "cb_similarity_jac",
            [w, alpha],
            [ca.jacobian(ca.vec(wdot), ca.vec(w)), ca.jacobian(ca.vec(wdot), alpha)],
            ["w", "alpha"],
            ["jac_w", "jac_alpha"],
        )
        return maybe_expand(f, self.n)

    @cached_property
    def pure_shape_jacobian(self) -> ca.Function:
        """Exact Jacobian of `pure_shape_dynamics` in (theta, rho_tilde).

        ``(theta, rho_tilde, alpha) -> jac_state [2n x 2n], jac_alpha [2n x n]`` with
        the state ordered ``[theta; rho_tilde]``.
        """
        theta, rt, alpha, th_dot, rt_dot, _ = self._pure_shape_expressions()
        xdot = ca.vertcat(th_dot, rt_dot)
        state = ca.vertcat(theta, rt)
        f = ca.Function(
            "cb_pure_shape_jac",
            [theta, rt, alpha],
            [ca.jacobian(xdot, state), ca.jacobian(xdot, alpha)],
            ["theta", "rho_tilde", "alpha"],
            ["jac_state", "jac_alpha"],
        )
        return maybe_expand(f, self.n)

    @cached_property
    def similarity_shape(self) -> ca.Function:
        """Shape variables from similarity coordinates on the CB manifold.

        ``(w, alpha) -> theta[n], rho_tilde[n], heading[2 x n]`` where heading is
        each agent's unit velocity in the similarity frame (reference arc along +x).
        """
        w, alpha, _, _, _, theta, r, vx, vy = self._similarity_expressions()
        f = ca.Function(
            "cb_similarity_shape",
            [w, alpha],
            [theta, r, ca.horzcat(vx, vy).T],
            ["w", "alpha"],
            ["theta", "rho_tilde", "heading"],
        )
        return maybe_expand(f, self.n)

    @cached_property
    def similarity_from_full(self) -> ca.Function:
        """Similarity coordinates of a full state: ``x -> w[2 x nfree]``.

        Headings are ignored (on the CB manifold they follow from positions).
        """
        st = self.structure
        n = st.n
        x = ca.MX.sym("x", 3 * n)
        px, py, _ = _columns(x, n)
        refs, comp = list(st.references), list(st.component)
        take = CASADI.take
        rt2 = [st.targets[k] for k in refs]
        ddx, ddy = (
            take((take(px, rt2) - take(px, refs)), comp),
            take((take(py, rt2) - take(py, refs)), comp),
        )
        zx, zy = px - take(take(px, refs), comp), py - take(take(py, refs), comp)
        den = ddx**2 + ddy**2
        wx, wy = (zx * ddx + zy * ddy) / den, (zy * ddx - zx * ddy) / den
        free = st.free.tolist()
        w = ca.horzcat(take(wx, free), take(wy, free)).T if free else ca.MX(2, 0)
        return maybe_expand(ca.Function("cb_w_from_x", [x], [w], ["x"], ["w"]), n)

    # -------------------------------------------------------- state from shape
    @cached_property
    def full_from_shape(self) -> ca.Function:
        """Full state from shape variables and one frame per component.

        ``(kappa, theta, rho, frame[3 x C]) -> x[3n], closure[3 x C]``. ``frame``
        holds each reference agent's position and heading. Every arc except the
        reference arcs places the pursuer relative to its target (paper eq. 3);
        ``closure`` is the reference arcs' mismatch (kappa, theta, rho) between the
        given values and the reconstruction: zero iff the cycle closes.
        """
        st = self.structure
        n = st.n
        tgt, comp, refs = list(st.targets), list(st.component), list(st.references)
        take = CASADI.take
        kappa, theta, rho = (ca.MX.sym(s, n) for s in ("kappa", "theta", "rho"))
        frame = ca.MX.sym("frame", 3, st.n_components)
        mask = np.ones(n)
        mask[refs] = 0.0
        mask_dm = ca.DM(mask)
        parent = st.tree_parent
        # phi_i = phi_j + theta_i + pi - kappa_i along the tree to the reference
        inc = mask_dm * (theta + np.pi - kappa)
        phi = take(frame[2, :].T, comp) + tree_prefix_sum(inc, parent)
        ang = take(phi, tgt) + theta
        steps = ca.horzcat(mask_dm * rho * ca.cos(ang), mask_dm * rho * ca.sin(ang)).T
        pos = frame[:2, :][:, comp] + tree_prefix_sum(steps, parent)
        x = ca.reshape(ca.vertcat(pos, phi.T), 3 * n, 1)
        # closure: the reference arcs' shape recomputed from the reconstruction
        a = law.arcs(CASADI, pos[0, :].T, pos[1, :].T, phi, tgt)
        k_rec = ca.atan2(take(a.sin_kappa, refs), take(a.cos_kappa, refs))
        t_rec = ca.atan2(take(a.sin_theta, refs), take(a.cos_theta, refs))
        closure = ca.horzcat(
            wrap_smooth(k_rec - take(kappa, refs), CASADI),
            wrap_smooth(t_rec - take(theta, refs), CASADI),
            take(a.rho, refs) - take(rho, refs),
        ).T
        f = ca.Function(
            "cb_full_from_shape",
            [kappa, theta, rho, frame],
            [x, closure],
            ["kappa", "theta", "rho", "frame"],
            ["x", "closure"],
        )
        return maybe_expand(f, n)


@functools.lru_cache(maxsize=64)
def model_for_structure(structure: GraphStructure) -> CBModel:
    """The cached `CBModel` of a `GraphStructure` (one per structure per process)."""
    return CBModel(structure)


def model_for(graph: PursuitGraph) -> CBModel:
    """The (cached) `CBModel` of a graph's structure.

    Examples
    --------
    >>> from cbopt.graph import PursuitGraph
    >>> m = model_for(PursuitGraph.from_string("1>2,2>1,3>1"))
    >>> m.dynamics.name_in()
    ['x', 'p']
    """
    return model_for_structure(GraphStructure.of(graph))
