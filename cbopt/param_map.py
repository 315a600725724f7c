"""Stability maps of any graph over any two parameters: one mapped CasADi kernel.

`stability_map` covers the Prop 4.1 plane in closed form; this module maps any
connected graph over any two parameters. An axis is an agent's ``alpha`` or
``mu``, or a sum of alphas (``"alpha.1+alpha.2"``): setting a sum to ``v``
shifts each of its terms by the same amount, so their differences stay as given.
A held sum (``hold``) is kept at its given value: the held agents that no axis
moves absorb the change equally (e.g. hold the cycle's sum to stay on a circling
line while an axis moves a cycle agent).

At every point the chosen equilibrium (circling, or pure shape with ``tau_k``)
is built from the alphas exactly as `cbopt.equilibria` builds it (alphas
wrapped to (-pi, pi], ``tau_k = (sum_cycle alpha - k pi) / m``, the stations of
`cbopt.equilibria.pure_shape_station` and the existence test
`cbopt.equilibria.station_signs`; circling adds the sum rule), and linearised as
`cbopt.stability.stability` linearises it: the cycle block in similarity
coordinates and each branch agent's own 2x2 block in ``(theta_b, rho_tilde_b)``,
both exact Jacobians by CasADi AD. One kernel per graph structure and
equilibrium, ``alpha -> (exists, cycle block, branch blocks)``, is mapped over
chunks of points (compiled through `cbopt.compiled` when a compiler is there);
the eigenvalues of the blocks are then taken in batches by numpy. The verdict
is `cbopt.stability`'s: ``stable`` if the largest real part (rescaled time tau)
is below ``-tol``, ``unstable`` above ``tol``, else ``marginal``; ``absent``
where the equilibrium does not exist.

Circling and pure-shape equilibria are isolated in shape space (no neutral
modes). The rectilinear equilibrium is a continuum: its maps go point by point
through `cbopt.equilibria.rectilinear` and `cbopt.stability.stability` (exact
Jacobians, neutral modes set aside as there; not compiled, so at most
`MAX_RECTILINEAR_POINTS` points).

The reduced dynamics live on the CB manifold, which attracts at any gain
``mu > 0``: a ``mu`` axis is allowed (for completeness) and gives a map constant
along it.
"""

from __future__ import annotations

import functools
import math
import re
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ._law import CASADI
from .angles import parse_number
from .compiled import compiled
from .equilibria import ANGLE_TOL, pure_shape_station, station_signs
from .errors import ParameterError
from .graph import Label, PursuitGraph
from .models import GraphStructure, model_for_structure
from .system import CBSystem

__all__ = [
    "CHUNK",
    "MAX_POINTS",
    "MAX_RECTILINEAR_POINTS",
    "VERDICTS",
    "MapAxis",
    "ParamMap",
    "param_map",
    "parameter_grid",
    "parse_axis",
    "point_kernel",
    "prop41_boundary",
]

VERDICTS = ("stable", "unstable", "marginal", "absent")
"""Verdict names by code: ``ParamMap.verdict == k`` means ``VERDICTS[k]``."""
MAX_POINTS = 1_000_000
"""Most grid points one map evaluates."""
MAX_RECTILINEAR_POINTS = 40_401
"""Most grid points of a rectilinear map (evaluated point by point, ~1 ms each)."""
CHUNK = 1024
"""Points per mapped kernel call (the last chunk is padded)."""
_TERM = re.compile(r"(alpha|mu)\.([A-Za-z0-9_.-]+)")


@dataclass(frozen=True)
class MapAxis:
    """One axis of a map: a parameter (or a sum of alphas) and its values.

    Attributes
    ----------
    name : str
        As given, e.g. ``"alpha.3"`` or ``"alpha.1+alpha.2"``.
    kind : {"alpha", "mu"}
    labels : tuple of Label
        The agents whose parameters the axis sets (summed).
    values : ndarray
        The axis values (radians for alphas), read-only.
    """

    name: str
    kind: str
    labels: tuple[Label, ...]
    values: np.ndarray

    def __post_init__(self) -> None:
        self.values.flags.writeable = False


@dataclass(frozen=True)
class ParamMap:
    """Verdicts and the largest real part over a grid of two parameters.

    Arrays have shape ``(len(y.values), len(x.values))`` (rows: y) and are read-only.

    Attributes
    ----------
    system : CBSystem
        The system with its given parameters (the map varies two of them).
    x, y : MapAxis
    equilibrium : str
        ``"circling"`` or ``"pure_shape:K"``.
    verdict : ndarray of int8
        Codes into `VERDICTS`.
    max_real : ndarray
        Largest real part of the spectrum (tau); NaN where absent.
    counts : dict
        Verdict name -> number of points.
    hold : tuple of Label
        Agents whose alpha sum is held (empty: none).
    tol : float
    compiled : bool
        Whether the compiled kernel ran.
    """

    system: CBSystem
    x: MapAxis
    y: MapAxis
    equilibrium: str
    verdict: np.ndarray
    max_real: np.ndarray
    counts: dict
    hold: tuple[Label, ...] = ()
    tol: float = 1e-8
    compiled: bool = False
    stats: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        for name in ("verdict", "max_real"):
            getattr(self, name).flags.writeable = False

    def labels(self) -> np.ndarray:
        """Verdict names per point (a str array)."""
        return np.asarray(VERDICTS)[self.verdict]

    def as_dict(self) -> dict:
        """JSON form ``{"x": {"name", "values"}, "y", "verdict", "max_real_tau", "counts"}``."""
        return {
            "x": {"name": self.x.name, "values": self.x.values.tolist()},
            "y": {"name": self.y.name, "values": self.y.values.tolist()},
            "equilibrium": self.equilibrium,
            "hold": list(self.hold),
            "verdict": self.labels().tolist(),
            "max_real_tau": _nulls(self.max_real),
            "counts": dict(self.counts),
            "tol": self.tol,
            "compiled": self.compiled,
        }


def _nulls(values: np.ndarray) -> list:
    """Rows of `values` as lists, NaN as None (JSON null)."""
    return [[None if math.isnan(v) else v for v in row] for row in values.tolist()]


# ------------------------------------------------------------------ axes
def parse_axis(text: str, graph: PursuitGraph, flag: str = "--x") -> MapAxis:
    """An axis from ``"NAME=LO:HI:COUNT"`` (numbers may be expressions such as ``pi/2``).

    Examples
    --------
    >>> g = PursuitGraph.from_string("1>2,2>1,3>1")
    >>> a = parse_axis("alpha.1+alpha.2=0:2*pi:5", g)
    >>> a.labels, a.values.round(3).tolist()
    ((1, 2), [0.0, 1.571, 3.142, 4.712, 6.283])
    """
    name, eq, spec = text.partition("=")
    name = name.strip()
    if not eq:
        raise ParameterError(f'{flag} {text!r}: write NAME=LO:HI:COUNT, e.g. "alpha.3=-pi:pi:201"')
    kinds, labels = set(), []
    for term in name.split("+"):
        m = _TERM.fullmatch(term.strip())
        if not m:
            raise ParameterError(
                f"{flag} {name!r}: each term is alpha.LABEL or mu.LABEL (e.g. alpha.1+alpha.2)"
            )
        kinds.add(m[1])
        labels.append(graph.label(graph.index(m[2])))
    if len(kinds) > 1 or (kinds == {"mu"} and len(labels) > 1):
        raise ParameterError(f"{flag} {name!r}: sums are of alphas only")
    if len(set(labels)) != len(labels):
        raise ParameterError(f"{flag} {name!r} names an agent twice")
    parts = spec.split(":")
    if len(parts) != 3:
        raise ParameterError(f"{flag} {text!r}: the range is LO:HI:COUNT, e.g. -pi:pi:201")
    lo, hi = parse_number(parts[0]), parse_number(parts[1])
    count = parts[2].strip()
    if not (count.isascii() and count.isdigit() and 2 <= int(count) <= 100_000):
        raise ParameterError(f"{flag} {text!r}: COUNT must be an integer in 2..100000")
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ParameterError(f"{flag} {text!r}: needs finite LO < HI")
    if abs(lo) > 1e6 or abs(hi) > 1e6:
        raise ParameterError(f"{flag} {text!r}: keep the range within 1e6 of zero")
    kind = kinds.pop()
    if kind == "mu" and lo <= 0:
        raise ParameterError(f"{flag} {text!r}: gains mu must be > 0")
    return MapAxis(name, kind, tuple(labels), np.linspace(lo, hi, int(count)))


def parameter_grid(
    system: CBSystem, x: MapAxis, y: MapAxis, hold: tuple[Label, ...] = ()
) -> np.ndarray:
    """The alphas ``(n, ny * nx)`` at every grid point (row-major over ``(y, x)``).

    Each axis shifts its agents' alphas equally to reach its value; a held sum is
    then restored by the held agents no axis moves (module docstring).
    """
    g = system.graph
    base = np.asarray(system.alpha, dtype=float)
    moved = [set(x.labels) if x.kind == "alpha" else set(), set()]
    moved[1] = set(y.labels) if y.kind == "alpha" else set()
    if moved[0] & moved[1]:
        raise ParameterError(
            f"--x {x.name} and --y {y.name} move the same agent's alpha: give disjoint axes"
        )
    gx, gy = np.meshgrid(x.values, y.values)
    alpha = np.repeat(base[:, None], gx.size, axis=1)
    for axis, values in ((x, gx.ravel()), (y, gy.ravel())):
        if axis.kind != "alpha":
            continue
        idx = [g.index(lab) for lab in axis.labels]
        shift = (values - base[idx].sum()) / len(idx)
        alpha[idx] += shift[None, :]
    if hold:
        idx = [g.index(lab) for lab in hold]
        free = [i for i in idx if g.label(i) not in moved[0] | moved[1]]
        if not free:
            raise ParameterError(
                "--hold: every held agent is moved by an axis; hold a sum that includes an "
                "agent no axis moves"
            )
        change = alpha[idx].sum(axis=0) - base[idx].sum()
        alpha[free] -= change[None, :] / len(free)
    return alpha


# ------------------------------------------------------------------ kernel
def point_kernel(graph: PursuitGraph, kind: str, k: int | None) -> ca.Function:
    """``alpha -> exists, cycle_block, branch_blocks`` of one point (exact Jacobians).

    ``cycle_block`` is the cycle's Jacobian in similarity coordinates (column
    major, ``c x c``), ``branch_blocks`` the 2x2 blocks of the branch agents in
    tier order (each column major), as `cbopt.stability.stability` forms them.
    An SX Function, built once per graph structure and equilibrium.

    Examples
    --------
    >>> g = PursuitGraph.from_string("1>2,2>1,3>1")
    >>> f = point_kernel(g, "circling", None)
    >>> [float(v) for v in f(ca.DM([1.0, math.pi - 1.0, 0.4]))[0].full().ravel()]
    [1.0]
    """
    comp = graph.components[0]
    return _kernel(GraphStructure.of(graph), tuple(comp.cycle), tuple(comp.branch_order), kind, k)


@functools.lru_cache(maxsize=16)
def _kernel(structure: GraphStructure, cycle: tuple, branch: tuple, kind: str, k) -> ca.Function:
    model = model_for_structure(structure)
    n = structure.n
    graph_cycle = list(cycle)
    m = len(graph_cycle)
    ref = int(structure.references[0])
    alpha_in = ca.MX.sym("alpha", n)
    alpha = ca.atan2(ca.sin(alpha_in), ca.cos(alpha_in))  # wrapped as cbopt.equilibria does
    total = sum(alpha[i] for i in graph_cycle)
    if kind == "circling":
        kk = ca.floor(total / math.pi + 0.5)
        tau_c = (total - kk * math.pi) / m
        summed = (ca.fabs(tau_c) <= ANGLE_TOL) * (ca.fabs(kk) >= 1) * (ca.fabs(kk) <= m - 1)
        theta, _, rho_tilde = pure_shape_station(alpha, 0.0, ref, CASADI)
        sines = ca.sin(alpha - tau_c)
    else:
        tau = (total - k * math.pi) / m
        theta, sines, rho_tilde = pure_shape_station(alpha, tau, ref, CASADI)
        summed = 1.0
    signs = station_signs(sines, ref)
    exists = summed
    for i in range(n):
        exists = exists * signs[i]
    safe = ca.if_else(exists, rho_tilde, ca.DM.ones(n))  # finite blocks where absent
    x, _ = model.full_from_shape(alpha, theta, safe, ca.DM.zeros(3, 1))
    w = model.similarity_from_full(x)
    jac_w = model.similarity_jacobian(w, alpha)[0]
    free = [int(i) for i in structure.free]
    rows = [2 * j + d for j, i in enumerate(free) if i in cycle for d in (0, 1)]
    cyc = jac_w[rows, rows] if rows else ca.MX(0, 1)
    jac_s = model.pure_shape_jacobian(theta, safe, alpha)[0]
    blocks = [ca.vec(jac_s[[b, n + b], [b, n + b]]) for b in branch]
    f = ca.Function(
        "cb_param_point",
        [alpha_in],
        [exists, ca.vec(cyc), ca.vertcat(*blocks) if blocks else ca.MX(0, 1)],
        ["alpha"],
        ["exists", "cycle_block", "branch_blocks"],
    )
    return f.expand()


@functools.lru_cache(maxsize=16)
def _chunk_kernel(kernel: ca.Function) -> tuple[ca.Function, bool]:
    """`kernel` mapped over `CHUNK` points, compiled if possible."""
    mapped = kernel.map(CHUNK, "serial")
    fast = compiled(mapped, derivatives=False)
    return (mapped, False) if fast is None else (fast, True)


def _blocks(kernel: ca.Function, alpha: np.ndarray) -> tuple[np.ndarray, ...]:
    """Kernel outputs at every column of `alpha`: exists (N,), cycle (N, r), branch (N, s)."""
    mapped, is_compiled = _chunk_kernel(kernel)
    n_pts = alpha.shape[1]
    outs = [np.empty((kernel.nnz_out(j), n_pts)) for j in range(3)]
    for lo in range(0, n_pts, CHUNK):
        hi = min(lo + CHUNK, n_pts)
        chunk = np.zeros((alpha.shape[0], CHUNK))
        chunk[:, : hi - lo] = alpha[:, lo:hi]
        chunk[:, hi - lo :] = alpha[:, lo : lo + 1]  # padding: any valid point
        res = mapped(chunk)
        for j in range(3):
            if outs[j].shape[0]:
                outs[j][:, lo:hi] = np.asarray(res[j]).reshape(outs[j].shape[0], CHUNK)[
                    :, : hi - lo
                ]
    return outs[0][0] > 0.5, outs[1].T, outs[2].T, is_compiled


def _max_real(cycle: np.ndarray, branch: np.ndarray) -> np.ndarray:
    """Largest real part over the cycle block and every branch block, per point."""
    n_pts = cycle.shape[0]
    best = np.full(n_pts, -np.inf)
    c = math.isqrt(cycle.shape[1])
    if c:
        mats = cycle.reshape(n_pts, c, c).transpose(0, 2, 1)  # column major -> matrices
        best = np.maximum(best, np.linalg.eigvals(mats).real.max(axis=1))
    if branch.shape[1]:
        b = branch.reshape(n_pts, -1, 4)  # (a00, a10, a01, a11) per block
        half = 0.5 * (b[..., 0] + b[..., 3])
        det = b[..., 0] * b[..., 3] - b[..., 1] * b[..., 2]
        disc = half * half - det
        root = np.sqrt(np.abs(disc))
        top = np.where(disc >= 0, half + root, half)
        best = np.maximum(best, top.max(axis=1))
    return best


def _equilibrium(text: str, m: int) -> tuple[str, int | None]:
    """``(kind, k)`` of an equilibrium name for an m-cycle."""
    kind, _, k_text = text.partition(":")
    if kind in ("circling", "rectilinear") and not k_text:
        return kind, None
    if kind == "pure_shape" and k_text.isascii() and k_text.isdigit() and int(k_text) < m:
        return kind, int(k_text)
    raise ParameterError(
        f"equilibrium {text!r}: maps take circling, rectilinear or pure_shape:K (K in 0..{m - 1})"
    )


def _rectilinear(system: CBSystem, alpha: np.ndarray, tol: float) -> tuple[np.ndarray, ...]:
    """Existence and largest non-neutral real part per column of `alpha`, point by point.

    The rectilinear equilibrium is a continuum whose neutral modes depend on its
    closure cone, so each point goes through `cbopt.equilibria.rectilinear` and
    `cbopt.stability.stability` (exact Jacobians, not compiled).
    """
    from .equilibria import rectilinear
    from .stability import stability

    labels = system.graph.labels
    exists = np.zeros(alpha.shape[1], dtype=bool)
    best = np.full(alpha.shape[1], np.nan)
    for p in range(alpha.shape[1]):
        eq = rectilinear(system.with_alpha(dict(zip(labels, alpha[:, p].tolist(), strict=True))))
        if eq.exists:
            exists[p], best[p] = True, stability(eq, tol=tol).max_real
    return exists, best


def param_map(
    system: CBSystem,
    x: MapAxis,
    y: MapAxis,
    *,
    equilibrium: str = "circling",
    hold: tuple[Label, ...] = (),
    tol: float = 1e-8,
) -> ParamMap:
    """Existence and linear stability of one equilibrium over a grid of two parameters.

    Parameters
    ----------
    system : CBSystem
        A connected system; the parameters the axes do not set keep its values.
    x, y : MapAxis
        From `parse_axis`; they must move different agents.
    equilibrium : str
        ``"circling"``, ``"pure_shape:K"`` with ``K`` in ``0..m-1`` (one compiled
        kernel), or ``"rectilinear"`` (point by point, see `_rectilinear`).
    hold : tuple of Label
        Agents whose alpha sum is held at its given value (module docstring).
    tol : float
        Real parts within `tol` of zero are ``marginal``.

    Returns
    -------
    ParamMap

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1,3>1", [1.0, math.pi - 1.0, 0.4])
    >>> g = s.graph
    >>> m = param_map(s, parse_axis("alpha.3=-3:3:7", g), parse_axis("alpha.1=0.5:1.5:3", g),
    ...               hold=(1, 2))
    >>> [str(v) for v in m.labels()[1]]  # circling: sin(alpha_3) > 0, stable iff cos > 0
    ['absent', 'absent', 'absent', 'absent', 'stable', 'unstable', 'unstable']
    """
    graph = system.graph
    if not graph.is_connected:
        raise ParameterError("maps need a connected graph (one cycle with its branches)")
    kind, k = _equilibrium(equilibrium, len(graph.components[0].cycle))
    if not (math.isfinite(tol) and tol >= 0):
        raise ParameterError(f"tol must be >= 0, got {tol!r}")
    size = x.values.size * y.values.size
    limit = MAX_POINTS if kind != "rectilinear" else MAX_RECTILINEAR_POINTS
    if size > limit:
        raise ParameterError(f"{size} grid points: at most {limit} for {kind}; ask for fewer")
    hold = tuple(graph.label(graph.index(lab)) for lab in hold)
    alpha = parameter_grid(system, x, y, hold)
    if kind == "rectilinear":
        exists, best, is_compiled = *_rectilinear(system, alpha, tol), False
    else:
        exists, cycle, branch, is_compiled = _blocks(point_kernel(graph, kind, k), alpha)
        best = _max_real(cycle, branch)
    code = np.where(best < -tol, 0, np.where(best > tol, 1, 2)).astype(np.int8)
    code[~exists] = 3
    best[~exists] = np.nan
    shape = (y.values.size, x.values.size)
    counts = {v: int(np.count_nonzero(code == i)) for i, v in enumerate(VERDICTS)}
    return ParamMap(
        system=system,
        x=x,
        y=y,
        equilibrium=equilibrium,
        verdict=code.reshape(shape),
        max_real=best.reshape(shape),
        counts=counts,
        hold=hold,
        tol=float(tol),
        compiled=is_compiled,
    )


def prop41_boundary(pm: ParamMap):
    """The closed-form stability boundary when the map is the Prop 4.1 plane, else None.

    On ``1>2,2>1,3>1`` with axes ``alpha.1+alpha.2`` and ``alpha.3`` (either way
    round) the pure-shape equilibrium is stable iff ``2 cos(s - alpha_3) +
    cos(alpha_3) < 0`` (Prop 4.1, which holds as printed; s = alpha_1 + alpha_2).
    Returns ``(f, label)`` with the boundary ``f(x, y) = 0`` in the map's axes.
    """
    g = pm.system.graph
    if sorted(map(str, g.labels)) != ["1", "2", "3"] or g.to_string() != "1>2,2>1,3>1":
        return None
    names = {frozenset(map(str, pm.x.labels)), frozenset(map(str, pm.y.labels))}
    if names != {frozenset({"1", "2"}), frozenset({"3"})} or pm.x.kind == "mu" or pm.y.kind == "mu":
        return None

    def f(a, b):
        s, a3 = (a, b) if len(pm.x.labels) == 2 else (b, a)
        return 2 * np.cos(s - a3) + np.cos(a3)

    return f, "Prop 4.1: 2 cos(s - alpha_3) + cos(alpha_3) = 0"
