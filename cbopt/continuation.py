"""Continuation in one bearing angle: equilibria and eigenvalues as alpha sweeps.

The corrector at every step is the analytic equilibrium of `cbopt.equilibria`
(exact, so no drift along the branch); the branch is followed by its kind and
``k`` (for a cycle agent's alpha, ``tau_k`` moves continuously with the sum of
the cycle's alphas). Along the sweep cbopt records the spectrum from exact
Jacobians (`cbopt.stability`) and locates, by bisection on the analytic
solution, every alpha where

- the largest non-neutral real part crosses zero (e.g. ``cos(alpha_b) = 0`` for
  a branch on a circling cycle: the birth of the periodic orbits), and
- the equilibrium ceases to exist (a ``sin(alpha_i - tau)`` changes sign).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ._results import freeze_arrays
from .equilibria import Equilibrium, branch_sweep_shapes, circling, pure_shape, rectilinear
from .errors import ParameterError
from .graph import Label
from .models import mapped, model_for
from .stability import stability
from .system import CBSystem

__all__ = [
    "BISECT_STEPS",
    "AlphaLocus",
    "Event",
    "branch_blocks",
    "equilibrium_at",
    "sweep_alpha",
]


@dataclass(frozen=True)
class Event:
    """A point of interest on a sweep.

    Attributes
    ----------
    alpha : float
        Where it happens (radians), to the bisection tolerance.
    kind : str
        ``"stability_change"`` or ``"existence_boundary"``.
    description : str
    """

    alpha: float
    kind: str
    description: str


@dataclass(frozen=True)
class AlphaLocus:
    """Equilibria and eigenvalues along a sweep of one agent's alpha.

    Attributes
    ----------
    label : Label
        The agent whose alpha is swept.
    kind : str
        Equilibrium kind followed; `k` its index (None for rectilinear).
    alphas : ndarray, shape (N,)
    exists : ndarray of bool, shape (N,)
    max_real : ndarray, shape (N,)
        Largest non-neutral real part in tau (NaN where the equilibrium is absent).
    eigenvalues : ndarray of complex, shape (N, d)
        Full spectrum in tau (NaN rows where absent).
    agent_eigenvalues : ndarray of complex, shape (N, 2) or (N, 0)
        The swept agent's own block (branch agents only).
    events : tuple of Event
    """

    label: Label
    kind: str
    k: int | None
    alphas: np.ndarray
    exists: np.ndarray
    max_real: np.ndarray
    eigenvalues: np.ndarray
    agent_eigenvalues: np.ndarray
    events: tuple[Event, ...]

    def __post_init__(self) -> None:
        freeze_arrays(self, "alphas", "exists", "max_real", "eigenvalues", "agent_eigenvalues")

    def as_dict(self) -> dict:
        """JSON form (eigenvalues as [re, im] pairs, null where absent)."""

        def pairs(row):
            return [None if not np.isfinite(v) else [v.real, v.imag] for v in row]

        return {
            "label": self.label,
            "kind": self.kind,
            "k": self.k,
            "alphas": self.alphas.tolist(),
            "exists": self.exists.tolist(),
            "max_real": [None if not np.isfinite(v) else float(v) for v in self.max_real],
            "agent_eigenvalues": [pairs(r) for r in self.agent_eigenvalues],
            "events": [e.__dict__ for e in self.events],
        }


def _equilibrium(system: CBSystem, kind: str, k: int | None) -> Equilibrium:
    if kind == "rectilinear":
        return rectilinear(system)
    if kind == "circling":
        return circling(system)
    return pure_shape(system, int(k))


def equilibrium_at(
    system: CBSystem, label: Label, alpha: float, kind: str, k: int | None = None
) -> Equilibrium:
    """The `kind` (and `k`) equilibrium of `system` with agent `label`'s alpha set to `alpha`.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1", [math.pi / 3, 2 * math.pi / 3])
    >>> equilibrium_at(s, 2, 0.5, "circling").exists
    False
    """
    return _equilibrium(system.with_alpha({label: alpha}), kind, k)


def _evaluate(system: CBSystem, label: Label, value: float, kind: str, k: int | None):
    eq = equilibrium_at(system, label, value, kind, k)
    if not eq.exists:
        return eq, None
    return eq, stability(eq)


def sweep_alpha(
    system: CBSystem,
    label: Label,
    alphas: np.ndarray | list[float],
    kind: str = "circling",
    k: int | None = None,
    xtol: float = 1e-10,
) -> AlphaLocus:
    """Follow one equilibrium while agent `label`'s alpha runs over `alphas`.

    Parameters
    ----------
    system : CBSystem
        A connected system; the other alphas stay fixed.
    label : Label
        Agent whose alpha is swept.
    alphas : array_like
        Increasing values (radians).
    kind : {"circling", "pure_shape", "rectilinear"}
    k : int, optional
        Pure-shape index (required for ``kind="pure_shape"``).
    xtol : float
        Bisection tolerance on alpha for the events.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> locus = sweep_alpha(s, 4, [0.2, 1.0, 2.0, 3.0])
    >>> [round(float(e.alpha), 6) for e in locus.events if e.kind == "stability_change"]
    [1.570796]
    """
    if kind not in ("circling", "pure_shape", "rectilinear"):
        raise ParameterError(f"unknown equilibrium kind {kind!r}")
    if kind == "pure_shape" and k is None:
        raise ParameterError("kind='pure_shape' needs k")
    if not (math.isfinite(xtol) and xtol > 0):
        raise ParameterError(f"xtol must be finite and > 0, got {xtol}")
    alphas = np.asarray(alphas, dtype=float).reshape(-1)
    if alphas.size == 0 or not np.all(np.isfinite(alphas)):
        raise ParameterError("alphas must be one or more finite angles")
    label = system.graph.label(system.graph.index(label))
    if kind != "rectilinear" and system.graph.tier[system.graph.index(label)] > 0:
        return _branch_sweep(system, label, alphas, kind, k, xtol)
    results = [_evaluate(system, label, a, kind, k) for a in alphas]
    dim = max((len(r.eigenvalues_tau) for _, r in results if r is not None), default=0)
    is_branch = system.graph.tier[system.graph.index(label)] > 0
    exists = np.array([r is not None for _, r in results])
    max_real = np.full(len(alphas), np.nan)
    eig = np.full((len(alphas), dim), np.nan, dtype=complex)
    own = np.full((len(alphas), 2 if is_branch else 0), np.nan, dtype=complex)
    for i, (_, r) in enumerate(results):
        if r is None:
            continue
        max_real[i] = r.max_real
        eig[i, : len(r.eigenvalues_tau)] = r.eigenvalues_tau
        if is_branch:
            own[i] = _agent_block(r, label)
    events = _events(system, label, alphas, exists, max_real, kind, k, xtol)
    return AlphaLocus(label, kind, k, alphas, exists, max_real, eig, own, tuple(events))


def _branch_sweep(system, label, alphas, kind, k, xtol) -> AlphaLocus:
    """`sweep_alpha` of a branch agent on a circling or pure-shape equilibrium.

    The same spectra as `cbopt.stability.stability` at every point, computed at
    once: the equilibria's shapes as one array (`cbopt.equilibria.branch_sweep_shapes`,
    the analytic stations of `circling` and `pure_shape`), then every branch
    block's exact Jacobian in one mapped call of `CBModel.pure_shape_jacobian` and
    their eigenvalues as one stack. The cycle block is computed once: no cycle
    agent pursues a branch agent, so a branch agent's alpha leaves it unchanged.
    These equilibria are isolated (no neutral modes), so the largest real part is
    taken over the whole spectrum; the events' bisections use the same spectra.
    """
    exists, theta, rho, alpha = branch_sweep_shapes(system, label, alphas, kind, k)
    first = np.flatnonzero(exists)
    cycle = (
        stability(equilibrium_at(system, label, alphas[first[0]], kind, k)).cycle_eigenvalues_tau
        if first.size
        else np.zeros(0, complex)
    )
    live = (theta[exists], rho[exists], alpha[exists])
    spectra, own = _branch_spectra(system.graph, live, cycle, label)
    max_real = np.full(len(alphas), np.nan)
    eig = np.full((len(alphas), spectra.shape[1] if first.size else 0), np.nan, dtype=complex)
    agent = np.full((len(alphas), 2), np.nan, dtype=complex)
    if first.size:
        eig[exists] = spectra
        max_real[exists] = spectra.real.max(axis=1) if spectra.size else -np.inf
        agent[exists] = own

    def exists_at(a):
        return bool(branch_sweep_shapes(system, label, np.array([a]), kind, k)[0][0])

    def real_at(a):
        ok, *point = branch_sweep_shapes(system, label, np.array([a]), kind, k)
        if not ok[0]:
            return np.nan
        return float(
            _branch_spectra(system.graph, point, cycle, label)[0].real.max(initial=-np.inf)
        )

    events = _events(system, label, alphas, exists, max_real, kind, k, xtol, real_at, exists_at)
    return AlphaLocus(label, kind, k, alphas, exists, max_real, eig, agent, tuple(events))


def _pure_shape_jacobians(graph, theta, rho, alpha) -> np.ndarray:
    """Exact pure-shape Jacobians (count, 2n, 2n) at shapes given row-wise (count, n), one call."""
    n, count = graph.n, len(theta)
    f = model_for(graph).pure_shape_jacobian
    f = f if count == 1 else mapped(f, count)
    jac = f(np.asarray(theta).T, np.asarray(rho).T, np.asarray(alpha).T)[0]
    return np.asarray(jac.full()).reshape(2 * n, count, 2 * n).transpose(1, 0, 2)


def branch_blocks(equilibria: Sequence[Equilibrium], label: Label) -> np.ndarray:
    """Branch agent `label`'s 2x2 blocks at many equilibria of one graph, (count, 2, 2).

    The block `cbopt.stability.stability` gives each (``agents[label].block``:
    the exact Jacobian of ``(theta_b', rho_tilde_b')`` in rescaled time w.r.t.
    ``(theta_b, rho_tilde_b)``), from one mapped call of the pure-shape
    Jacobian. Every equilibrium must exist and have the graph of the first.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.stability import stability
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> e = circling(s)
    >>> bool(np.allclose(branch_blocks([e, e], 4)[1], stability(e).agents[4].block))
    True
    """
    if not equilibria:
        return np.zeros((0, 2, 2))
    if not all(e.exists for e in equilibria):
        raise ParameterError("branch_blocks: every equilibrium must exist")
    graph = equilibria[0].system.graph
    b, n = graph.index(label), graph.n
    if graph.tier[b] == 0:
        raise ParameterError(f"agent {label!r} is on the cycle, not a branch agent")
    rows = [[e.theta for e in equilibria], [e.rho_tilde for e in equilibria]]
    alpha = [e.system.alpha for e in equilibria]
    jac = _pure_shape_jacobians(graph, *rows, alpha)
    return jac[:, [b, n + b]][:, :, [b, n + b]]


def _branch_spectra(graph, shapes, cycle: np.ndarray, label) -> tuple[np.ndarray, np.ndarray]:
    """Spectra (count, d) at existing shapes ``(theta, rho, alpha)`` (each (count, n)), and
    agent `label`'s sorted block."""
    count = len(shapes[0])
    if not count:
        return np.zeros((0, 0), complex), np.zeros((0, 2), complex)
    branches = list(graph.components[0].branch_order)
    n = graph.n
    jac = _pure_shape_jacobians(graph, *shapes)
    blocks = [np.linalg.eigvals(jac[:, [b, n + b]][:, :, [b, n + b]]) for b in branches]
    spectra = np.concatenate([np.broadcast_to(cycle, (count, cycle.size)), *blocks], axis=1)
    return spectra, np.sort_complex(blocks[branches.index(graph.index(label))])


def _agent_block(report, label) -> np.ndarray:
    for lab, modes in report.agents.items():
        if str(lab) == str(label):
            return np.sort_complex(modes.eigenvalues_tau)
    raise KeyError(label)


def _events(
    system, label, alphas, exists, max_real, kind, k, xtol, real_at=None, exists_at=None
) -> list[Event]:
    out: list[Event] = []

    def equilibrium_exists_at(a):
        return equilibrium_at(system, label, a, kind, k).exists

    def stability_real_at(a):
        r = _evaluate(system, label, a, kind, k)[1]
        return np.nan if r is None else r.max_real

    real_at = real_at or stability_real_at
    exists_at = exists_at or equilibrium_exists_at

    for i in range(len(alphas) - 1):
        a0, a1 = alphas[i], alphas[i + 1]
        if exists[i] != exists[i + 1]:
            left = bool(exists[i])
            edge = _bisect(lambda a, left=left: exists_at(a) == left, a0, a1, xtol)
            what = "ceases to exist" if exists[i] else "comes into existence"
            out.append(
                Event(
                    edge,
                    "existence_boundary",
                    f"the {kind} equilibrium {what} at alpha_{label} = {edge:.10g}",
                )
            )
        elif exists[i] and np.sign(max_real[i]) != np.sign(max_real[i + 1]):
            s0 = np.sign(max_real[i])
            edge = _bisect(lambda a, s0=s0: np.sign(real_at(a)) == s0, a0, a1, xtol)
            after = "unstable" if s0 < 0 else "stable"
            out.append(
                Event(
                    edge,
                    "stability_change",
                    f"largest real part crosses zero at alpha_{label} = {edge:.10g}: "
                    f"{after} beyond",
                )
            )
    return out


BISECT_STEPS = 200
"""Most halvings of an event's bracket (2^-200 of any double bracket is below eps)."""


def _bisect(same_as_left, lo: float, hi: float, xtol: float) -> float:
    """Boundary between lo (predicate true) and hi (false), to xtol.

    The width is also relative (four ulps of the larger end), since a bracket at
    ``alpha ~ 1e7`` cannot shrink to an absolute 1e-10, and at most `BISECT_STEPS`
    halvings are made.
    """
    for _ in range(BISECT_STEPS):
        if hi - lo <= max(xtol, 4 * np.spacing(max(abs(lo), abs(hi)))):
            break
        mid = 0.5 * (lo + hi)
        if same_as_left(mid):
            lo = mid
        else:
            hi = mid
    return float(0.5 * (lo + hi))
