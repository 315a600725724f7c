"""Linear stability of equilibria from exact (CasADi AD) Jacobians.

The reduced dynamics are the pure-shape dynamics in rescaled time tau. The
cycle is linearised in similarity coordinates ``w`` (closure holds by
construction: the unconstrained cycle Jacobian can be transversally unstable,
docs: theory, 'The unconstrained-closure pitfall'), so translation, rotation and scale are already
factored out. Every branch agent b adds its own 2x2 block, linearised in the
paper's coordinates ``(theta_b, rho_tilde_b)``; in tier order the Jacobian is
block lower-triangular (cycle block first), so its spectrum is the union of the
blocks' spectra and every agent has eigenvalues of its own.

Neutral modes
-------------
A rectilinear equilibrium is one point of a continuum: the cycle's side lengths
may move within the closure cone (``m - rank - 1`` directions besides the scale,
rank 2 for non-collinear bearings, 1 for collinear ones), and every branch
agent's distance is free. Those directions give exactly zero eigenvalues; they
are reported as ``neutral_modes`` with the reason and excluded from the verdict.
Circling and pure-shape equilibria are isolated in shape space: no neutral modes.

Collinear rectilinear cycles (bearings ``a`` or ``a + pi``, both present) have
``m - 2`` transverse eigenvalues whose sum, the trace of the cycle block, is
``-sum_i cos(alpha_i)/rho_tilde_i``. For m = 3 that is the one transverse
eigenvalue (negative for ``(a, a + pi, a)`` iff ``cos a > 0``); from m = 4 on the
sum does not decide stability (``(a, a + pi, a, a + pi, a)`` with rho 1 : 1.5 : 1 :
1.5 : 1 at ``a = 0.3`` has trace -1.592 and eigenvalues -1.234 +- 0.366j and
+0.877, a saddle). The verdict is always taken from the exact spectrum.

Verdict: with ``r`` the largest real part of the remaining eigenvalues,
``stable`` if ``r < -tol``, ``unstable`` if ``r > tol``, else ``marginal``.
Real-time eigenvalues are ``lambda_t = lambda_tau / rho_ref`` at the stated
reference length (instantaneous for spirals, whose scale changes).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from ._results import brief, freeze_arrays, graph_text, read_only
from .equilibria import Equilibrium, equilibria
from .graph import Label
from .models import model_for
from .system import CBSystem

__all__ = [
    "VERDICTS",
    "AgentModes",
    "StabilityReport",
    "closed_form_branch_eigenvalues",
    "stability",
    "stability_all",
]

VERDICTS = ("stable", "unstable", "marginal")


@dataclass(frozen=True)
class AgentModes:
    """One branch agent's own 2x2 block in (theta_b, rho_tilde_b), rescaled time.

    Attributes
    ----------
    label : Label
    block : ndarray, shape (2, 2)
        Exact Jacobian block of ``(theta_b', rho_tilde_b')`` w.r.t. ``(theta_b, rho_tilde_b)``.
    eigenvalues_tau : ndarray of complex
    neutral : int
        How many of them are neutral (rectilinear: the free distance).
    margin : float
        Minus the largest real part of the non-neutral eigenvalues (> 0: stable).
    """

    label: Label
    block: np.ndarray
    eigenvalues_tau: np.ndarray
    neutral: int
    margin: float

    def __post_init__(self) -> None:
        freeze_arrays(self, "block", "eigenvalues_tau")


@dataclass(frozen=True, repr=False)
class StabilityReport:
    """Linear stability of one equilibrium.

    Attributes
    ----------
    equilibrium : Equilibrium
    verdict : str
        ``stable``, ``unstable`` or ``marginal`` on the non-neutral spectrum.
    eigenvalues_tau : ndarray of complex
        The whole spectrum (cycle block, then branch blocks in tier order).
    cycle_eigenvalues_tau : ndarray of complex
        The cycle block's (similarity coordinates; empty for a 2-cycle).
    neutral_modes : int
    neutral_reason : str
    neutral_eigenvalues : ndarray of complex
        The eigenvalues set aside as neutral (zero to round-off).
    max_real : float
        Largest real part of the non-neutral spectrum (-inf if there is none).
    tol : float
    rho_ref : float
        Reference arc length assumed for the real-time eigenvalues.
    agents : mapping
        Label -> `AgentModes` for every branch agent (read-only).
    cycle_jacobian : ndarray
        Exact Jacobian of the cycle block in similarity coordinates.
    """

    equilibrium: Equilibrium
    verdict: str
    eigenvalues_tau: np.ndarray
    cycle_eigenvalues_tau: np.ndarray
    neutral_modes: int
    neutral_reason: str
    neutral_eigenvalues: np.ndarray
    max_real: float
    tol: float
    rho_ref: float
    agents: Mapping = field(default_factory=dict)
    cycle_jacobian: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))

    def __post_init__(self) -> None:
        object.__setattr__(self, "agents", MappingProxyType(dict(self.agents)))
        freeze_arrays(self, "eigenvalues_tau", "cycle_eigenvalues_tau", "neutral_eigenvalues")
        freeze_arrays(self, "cycle_jacobian")

    @property
    def success(self) -> bool:
        """Whether the spectrum is finite (the verdict is then one of `VERDICTS`)."""
        return bool(np.all(np.isfinite(self.eigenvalues_tau)))

    @property
    def message(self) -> str:
        """The verdict with its margin."""
        if not self.success:
            return f"the Jacobian of the {self.equilibrium.kind} equilibrium is not finite"
        return (
            f"{self.verdict}: largest non-neutral real part {self.max_real:+.6g} per unit tau "
            f"({self.neutral_modes} neutral)"
        )

    @property
    def stats(self) -> Mapping:
        """How the verdict was reached: tolerance, reference length, block sizes."""
        return read_only(
            {
                "tol": self.tol,
                "rho_ref": self.rho_ref,
                "cycle_block": int(self.cycle_jacobian.shape[0]),
                "branch_blocks": len(self.agents),
                "neutral_modes": self.neutral_modes,
            }
        )

    def __repr__(self) -> str:
        eq = self.equilibrium
        return brief(
            "StabilityReport",
            kind=eq.kind,
            k=eq.k,
            graph=graph_text(eq.system.graph),
            verdict=self.verdict,
            max_real=self.max_real,
        )

    @property
    def eigenvalues_t(self) -> np.ndarray:
        """Eigenvalues in real time at reference length `rho_ref`."""
        return self.eigenvalues_tau / self.rho_ref

    def as_dict(self) -> dict:
        """JSON form: the equilibrium's keys plus verdict, eigenvalues, neutral modes."""
        out = self.equilibrium.as_dict()
        cycle = _pairs(self.cycle_eigenvalues_tau)
        out.update(
            {
                "verdict": self.verdict,
                "eigenvalues_tau": _pairs(self.eigenvalues_tau),
                "eigenvalues_t": _pairs(self.eigenvalues_t),
                "rho_ref": self.rho_ref,
                "neutral_modes": self.neutral_modes,
                "neutral_reason": self.neutral_reason,
                "max_real_tau": self.max_real,
                "tol": self.tol,
                "cycle_eigenvalues_tau": cycle,
            }
        )
        for lab, entry in out["agents"].items():
            modes = self.agents.get(_key(self.agents, lab))
            if modes is None:
                entry["eigenvalues_tau"] = cycle
                entry["block"] = "cycle"
            else:
                entry["eigenvalues_tau"] = _pairs(modes.eigenvalues_tau)
                entry["margin"] = modes.margin
                entry["block"] = "own"
        return out


def _key(agents: dict, label) -> Label | None:
    for k in agents:
        if str(k) == str(label):
            return k
    return None


def _pairs(values: np.ndarray) -> list[list[float]]:
    return [[float(v.real), float(v.imag)] for v in np.asarray(values, dtype=complex)]


def stability(equilibrium: Equilibrium, tol: float = 1e-8, rho_ref: float = 1.0) -> StabilityReport:
    """Linearise the reduced dynamics at an existing equilibrium (exact Jacobians).

    Parameters
    ----------
    equilibrium : Equilibrium
        From `cbopt.equilibria.equilibria`; must exist.
    tol : float
        Real parts within ``tol`` of zero make the verdict ``marginal``.
    rho_ref : float
        Reference arc length for the real-time eigenvalues.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
    >>> stability(circling(s)).verdict
    'stable'
    """
    if not equilibrium.exists:
        raise ValueError(f"the {equilibrium.kind} equilibrium does not exist: {equilibrium.reason}")
    system = equilibrium.system
    graph = system.graph
    comp = graph.components[0]
    model = model_for(graph)
    alpha = np.asarray(system.alpha)
    # cycle block in similarity coordinates
    x = equilibrium.full_state()
    w = np.asarray(model.similarity_from_full(x))
    jac_w = np.asarray(model.similarity_jacobian(w, alpha)[0].full())
    free = list(model.structure.free)
    cycle_free = [k for k, i in enumerate(free) if graph.tier[i] == 0]
    rows = [2 * k + d for k in cycle_free for d in (0, 1)]
    cyc_j = jac_w[np.ix_(rows, rows)]
    cyc_eig = np.linalg.eigvals(cyc_j) if rows else np.zeros(0, dtype=complex)
    # branch blocks in (theta, rho_tilde)
    jac_s = np.asarray(
        model.pure_shape_jacobian(equilibrium.theta, equilibrium.rho_tilde, alpha)[0].full()
    )
    n = graph.n
    rect = equilibrium.kind == "rectilinear"
    agents = {}
    for b in comp.branch_order:
        idx = [b, n + b]
        block = jac_s[np.ix_(idx, idx)]
        eig = np.linalg.eigvals(block)
        keep = _drop_nearest_zero(eig, 1 if rect else 0)
        margin = -float(np.max(keep.real)) if keep.size else float("inf")
        agents[graph.label(b)] = AgentModes(graph.label(b), block, eig, 1 if rect else 0, margin)
    cyc_neutral = equilibrium.details.get("cycle_continuum_dim", 0) if rect else 0
    cyc_keep = _drop_nearest_zero(cyc_eig, cyc_neutral)
    neutral = [*_nearest_zero(cyc_eig, cyc_neutral)]
    remaining = [*cyc_keep]
    for modes in agents.values():
        neutral.extend(_nearest_zero(modes.eigenvalues_tau, modes.neutral))
        remaining.extend(_drop_nearest_zero(modes.eigenvalues_tau, modes.neutral))
    all_eig = (
        np.concatenate([cyc_eig, *[m.eigenvalues_tau for m in agents.values()]])
        if agents
        else cyc_eig
    )
    max_real = float(np.max(np.real(remaining))) if remaining else float("-inf")
    verdict = "stable" if max_real < -tol else ("unstable" if max_real > tol else "marginal")
    reason = (
        _neutral_reason(equilibrium, cyc_neutral, len(agents))
        if rect
        else (
            "none: translation, rotation and scale are factored out by the similarity "
            "coordinates, and the equilibrium is isolated in shape space"
        )
    )
    return StabilityReport(
        equilibrium=equilibrium,
        verdict=verdict,
        eigenvalues_tau=np.asarray(all_eig, dtype=complex),
        cycle_eigenvalues_tau=cyc_eig,
        neutral_modes=len(neutral),
        neutral_reason=reason,
        neutral_eigenvalues=np.asarray(neutral, dtype=complex),
        max_real=max_real,
        tol=tol,
        rho_ref=rho_ref,
        agents=agents,
        cycle_jacobian=cyc_j,
    )


def _nearest_zero(eig: np.ndarray, count: int) -> np.ndarray:
    order = np.argsort(np.abs(eig))
    return eig[order[:count]]


def _drop_nearest_zero(eig: np.ndarray, count: int) -> np.ndarray:
    order = np.argsort(np.abs(eig))
    return eig[np.sort(order[count:])]


def _neutral_reason(eq: Equilibrium, cycle_dim: int, branches: int) -> str:
    parts = []
    if cycle_dim:
        kind = "collinear" if eq.details.get("collinear") else "non-collinear"
        parts.append(
            f"{cycle_dim} free side-length ratio(s) of the cycle within the closure "
            f"cone ({kind} bearings)"
        )
    if branches:
        parts.append(f"the free distance of each of the {branches} branch agent(s)")
    if not parts:
        return "none: the rectilinear cycle's side lengths are fixed up to scale"
    return "continuum of rectilinear equilibria: " + " and ".join(parts)


def stability_all(system: CBSystem, tol: float = 1e-8, rho_ref: float = 1.0):
    """Equilibria of `system` with a `StabilityReport` for each existing one.

    Returns a tuple of ``(Equilibrium, StabilityReport | None)``.
    """
    return tuple(
        (e, stability(e, tol=tol, rho_ref=rho_ref) if e.exists else None)
        for e in equilibria(system)
    )


def closed_form_branch_eigenvalues(equilibrium: Equilibrium, label: Label) -> np.ndarray:
    """A branch agent's own eigenvalues from the closed forms, rescaled time.

    Pure shape (circling: tau = 0), from the general branch block:
    ``det = 2 sin^2(alpha_ref - tau)`` and
    ``trace = -(sin(alpha_ref - tau)/sin(alpha_b - tau)) (2 cos(alpha_b - 2 tau) - cos alpha_b)``.
    Rectilinear (paper's Remark after Prop 4.1): ``-cos(alpha_b)/rho_tilde_b`` and 0.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
    >>> ev = closed_form_branch_eigenvalues(circling(s), 3)
    >>> bool(ev.real.max() < 0)  # stable iff cos(alpha_3) > 0
    True
    """
    graph = equilibrium.system.graph
    b = graph.index(label)
    if graph.tier[b] == 0:
        raise ValueError(f"agent {label} is on the cycle: no own 2x2 block")
    alpha = np.asarray(equilibrium.system.alpha, dtype=float)
    a_b = alpha[b]
    if equilibrium.kind == "rectilinear":
        return np.array([-np.cos(a_b) / equilibrium.rho_tilde[b], 0.0], dtype=complex)
    a_1 = alpha[graph.components[0].reference]
    tau = float(equilibrium.tau or 0.0)
    det = 2.0 * np.sin(a_1 - tau) ** 2
    trace = -(np.sin(a_1 - tau) / np.sin(a_b - tau)) * (2 * np.cos(a_b - 2 * tau) - np.cos(a_b))
    disc = np.sqrt(complex(trace**2 / 4.0 - det))
    return np.array([trace / 2.0 + disc, trace / 2.0 - disc])
