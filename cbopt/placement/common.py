"""Closed forms, result types and shared pieces of station placement."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cache, cached_property, lru_cache
from types import SimpleNamespace

import casadi as ca
import numpy as np

from ..angles import format_angle, wrap
from ..equilibria import circling
from ..errors import ParameterError
from ..graph import Label, PursuitGraph
from ..system import CBSystem

TWO_PI = 2.0 * math.pi
EDGE = 1e-6  # alpha stays this far (rad) from sin(alpha_b - tau) = 0
DEGENERATE = 10 * EDGE
"""``|sin(alpha_b - tau)|`` below this (rad) is a degenerate station: rho_tilde ~ 0, the
agent on its parent. A compromise that ends there is the solver stopping at its bound
(the lag error falls only towards alpha_b -> 0), so it is never suggested."""
EXACT = 1e-7  # a station error below this (rad) counts as exact
FEAS = 1e-8  # constraint tolerance when judging a solution
_OK = ("Solve_Succeeded", "Solved_To_Acceptable_Level")

fa = format_angle


# ------------------------------- closed forms (docs: theory, stations, branch block)
def _sqrt_pos_ca(u):
    return ca.if_else(u > 0, ca.sqrt(ca.fmax(u, 1e-300)), 0)


_CA = SimpleNamespace(sin=ca.sin, cos=ca.cos, sqrt_pos=_sqrt_pos_ca)
_NP = SimpleNamespace(sin=np.sin, cos=np.cos, sqrt_pos=lambda u: np.sqrt(np.maximum(u, 0.0)))


def _block(xp, alpha, alpha_ref, tau):
    """``q = rho_tilde``, ``c`` with ``trace = -c/q``, and det of the branch block."""
    q = xp.sin(alpha - tau) / xp.sin(alpha_ref - tau)
    c = 2.0 * xp.cos(alpha - 2.0 * tau) - xp.cos(alpha)
    return q, c, 2.0 * xp.sin(alpha_ref - tau) ** 2


def _margin(xp, alpha, alpha_ref, tau):
    q, c, det = _block(xp, alpha, alpha_ref, tau)
    half = 0.5 * c / q  # -trace/2
    return half - xp.sqrt_pos(half**2 - det)


def _rh_rows(xp, alpha, alpha_ref, tau, m):
    """Routh-Hurwitz rows of ``A + m I`` times q: first ``<= 0``, second ``>= 0``."""
    q, c, det = _block(xp, alpha, alpha_ref, tau)
    return -c + 2.0 * m * q, q * det - m * c + m**2 * q


@cache
def _branch_function() -> ca.Function:
    """Station, margin and their alpha-derivatives (AD) of one branch agent."""
    a, ar, tau = ca.SX.sym("alpha_b"), ca.SX.sym("alpha_ref"), ca.SX.sym("tau")
    out = {
        "theta": ca.pi - a + 2 * tau,
        "rho_tilde": ca.sin(a - tau) / ca.sin(ar - tau),
        "lag": 2 * ca.sign(ca.sin(ar - tau)) * a,  # circling (tau = 0), not wrapped
        "margin": _margin(_CA, a, ar, tau),
    }
    exprs = [*out.values(), *(ca.jacobian(e, a) for e in out.values())]
    names = [*out, *(f"d_{k}" for k in out)]
    return ca.Function(
        "branch_station", [a, ar, tau], exprs, ["alpha_b", "alpha_ref", "tau"], names
    )


def branch_values(alpha_b, alpha_ref: float, tau: float = 0.0) -> dict[str, np.ndarray]:
    """Closed-form station, margin and d/d alpha_b of branch agents (vectorised).

    Parameters
    ----------
    alpha_b : float or array_like
        The branch agents' bearings (radians).
    alpha_ref : float
        The reference agent's bearing (radians).
    tau : float
        Pure-shape parameter tau_k (0: circling).

    Returns
    -------
    dict
        ``theta``, ``rho_tilde``, ``lag`` (``2 sense alpha_b``, unwrapped), ``margin``
        and ``d_theta``, ``d_rho_tilde``, ``d_lag``, ``d_margin`` (per radian of alpha_b).

    Examples
    --------
    >>> v = branch_values(math.radians(25), math.pi / 3)
    >>> round(float(v["margin"][0]), 3), float(v["d_lag"][0])
    (0.929, 2.0)
    """
    a = np.atleast_1d(np.asarray(alpha_b, dtype=float)).reshape(1, -1)
    res = _branch_map(a.shape[1])(alpha_b=a, alpha_ref=alpha_ref, tau=tau)
    return {k: np.asarray(v).reshape(-1) for k, v in res.items()}


@lru_cache(maxsize=8)
def _branch_map(n: int) -> ca.Function:
    """`_branch_function` mapped over n agents (one C loop instead of n calls)."""
    return _branch_function() if n == 1 else _branch_function().map(n)


# ---------------------------------------------------------------------- results
@dataclass(frozen=True)
class Candidate:
    """One parent tried for a single placement.

    Attributes
    ----------
    parent : Label
    alpha : float
        The NLP's bearing via this parent (radians).
    lag_error : float
        Station error at that alpha (circling: wrapped lag error, rad; pure shape: residual).
    margin : float
        Margin at that alpha (rescaled time, 1/tau).
    feasible : bool
        Existence, alpha bounds and ``margin >= min_margin`` hold at the solution.
    status : str
        IPOPT return status.
    exact_alpha, exact_margin : float or None
        The alpha that holds the station exactly via this parent and its margin (None if
        no circling bearing does).
    """

    parent: Label
    alpha: float
    lag_error: float
    margin: float
    feasible: bool
    status: str
    exact_alpha: float | None = None
    exact_margin: float | None = None

    def as_dict(self) -> dict:
        """JSON form with every attribute."""
        return dict(self.__dict__)


@dataclass(frozen=True)
class Placement:
    """Where one new agent goes: its parent, bearing, station and margin.

    Attributes
    ----------
    success : bool
        The station is held (exactly, or as a least-squares optimum for pure shape) with
        every constraint met.
    message : str
        What was placed, or which constraint binds and what would work.
    label, pursues : Label
        The new agent and its parent (the best compromise when not successful).
    alpha, margin : float
        Bearing (radians) and margin (rescaled time).
    kind : str
        ``"circling"``, ``"pure_shape"`` or ``"rectilinear"``.
    station, target : dict
        Achieved and requested station: circling ``lag`` (behind the parent) and
        ``lag_ref`` (behind the reference), radians; pure shape ``rho_tilde``, ``theta``;
        rectilinear ``theta``. The target also names ``behind``.
    error : float
        Circling: wrapped lag error (rad); pure shape: least-squares residual.
    sensitivities : dict
        d(station value)/d(alpha) and ``margin`` = d(margin)/d(alpha), from AD.
    candidates : tuple of Candidate
    system : CBSystem
        The collective with the new agent.
    stats : dict
        ``status`` (of the chosen solve), ``iterations`` and ``time`` (s) summed over all
        solves, ``solves``.
    """

    success: bool
    message: str
    label: Label
    pursues: Label
    alpha: float
    margin: float
    kind: str
    station: dict
    target: dict
    error: float
    sensitivities: dict
    candidates: tuple[Candidate, ...]
    system: CBSystem
    stats: dict = field(default_factory=dict)

    @property
    def lag(self) -> float | None:
        """Lag behind the parent (circling), radians."""
        return self.station.get("lag")

    @property
    def lag_ref(self) -> float | None:
        """Lag behind the reference agent (circling), radians."""
        return self.station.get("lag_ref")

    def as_dict(self) -> dict:
        """JSON form: the CLI contract keys plus station, target and candidates."""
        return {
            "success": self.success,
            "message": self.message,
            "agents": {self.label: _agent_entry(self)},
            "solver": {k: self.stats.get(k) for k in ("status", "iterations", "time")},
            "kind": self.kind,
            "target": self.target,
            "error": self.error,
            "candidates": [c.as_dict() for c in self.candidates],
            "graph": self.system.graph.to_string(),
        }


@dataclass(frozen=True)
class PlacedAgent:
    """One agent of a multi-placement (angles in radians, margin in 1/tau)."""

    label: Label
    pursues: Label
    alpha: float
    lag: float
    lag_ref: float
    target_lag_ref: float | None
    lag_error: float
    margin: float
    d_lag_d_alpha: float
    d_margin_d_alpha: float


class AgentTable(Mapping):
    """Read-only ``label -> PlacedAgent`` view over per-agent numpy arrays.

    A multi-placement of 100,000 agents keeps its per-agent results as arrays; the
    `PlacedAgent` of one label is built when it is looked up. `columns` gives the
    arrays themselves (read-only, in the order of `labels`).

    Parameters
    ----------
    labels, pursues : sequence of Label
        The new agents (request order) and the agent each pursues.
    columns : mapping of str to ndarray
        ``alpha``, ``lag``, ``lag_ref`` (radians), ``target_lag_ref`` (radians, or None
        for coverage), ``lag_error`` (rad), ``margin`` (1/tau), ``d_lag_d_alpha``,
        ``d_margin_d_alpha``: one value per agent.
    """

    _FIELDS = (
        "alpha",
        "lag",
        "lag_ref",
        "target_lag_ref",
        "lag_error",
        "margin",
        "d_lag_d_alpha",
        "d_margin_d_alpha",
    )

    def __init__(self, labels: Sequence[Label], pursues: Sequence[Label], columns: Mapping):
        self.labels = tuple(labels)
        self.pursues = tuple(pursues)
        cols = {}
        for name in self._FIELDS:
            col = columns.get(name)
            if col is not None:
                col = np.array(col, dtype=float).reshape(-1)
                col.flags.writeable = False
                if len(col) != len(self.labels):
                    raise ValueError(f"column {name}: {len(col)} values for {len(self.labels)}")
            cols[name] = col
        self.columns = cols

    @cached_property
    def _index(self) -> dict:
        return {lab: j for j, lab in enumerate(self.labels)}

    def __getitem__(self, label: Label) -> PlacedAgent:
        j = self._index[label]
        c = self.columns
        tgt = c["target_lag_ref"]
        return PlacedAgent(
            self.labels[j],
            self.pursues[j],
            *(float(c[k][j]) for k in ("alpha", "lag", "lag_ref")),
            None if tgt is None else float(tgt[j]),
            *(float(c[k][j]) for k in self._FIELDS[4:]),
        )

    def __iter__(self) -> Iterator[Label]:
        return iter(self.labels)

    def __len__(self) -> int:
        return len(self.labels)

    def __repr__(self) -> str:
        return f"AgentTable({len(self)} agents)"


@dataclass(frozen=True)
class MultiPlacement:
    """k new agents placed by one NLP.

    Attributes
    ----------
    success : bool
    message : str
    agents : AgentTable
        Label -> `PlacedAgent` (a read-only mapping; ``agents.columns`` holds the
        per-agent arrays).
    system : CBSystem
        The collective with every new agent.
    smallest_gap : float
        Smallest phase gap between consecutive agents of the whole collective (rad).
    tried : tuple of dict
        Every parent assignment solved (rule, parents changed, status, errors, margins).
    stats : dict
        ``status``, ``iterations``, ``time`` (s, all solves), ``build_time`` (s), ...
    """

    success: bool
    message: str
    agents: dict
    system: CBSystem
    smallest_gap: float
    tried: tuple[dict, ...]
    stats: dict = field(default_factory=dict)

    def as_dict(self) -> dict:
        """JSON form: the CLI contract keys plus gaps and passes tried."""
        return {
            "success": self.success,
            "message": self.message,
            "agents": {lab: _agent_entry(a) for lab, a in self.agents.items()},
            "solver": {k: self.stats.get(k) for k in ("status", "iterations", "time")},
            "smallest_gap": self.smallest_gap,
            "tried": list(self.tried),
            "stats": self.stats,
            "graph": self.system.graph.to_string(),
        }


def _agent_entry(a) -> dict:
    if isinstance(a, Placement):
        out = {"pursues": a.pursues, "alpha": a.alpha, "lag": a.lag_ref, "margin": a.margin}
        return out | {"station": a.station, "sensitivities": a.sensitivities}
    return {
        "pursues": a.pursues,
        "alpha": a.alpha,
        "lag": a.lag_ref,
        "margin": a.margin,
        "lag_behind_parent": a.lag,
        "target_lag": a.target_lag_ref,
        "lag_error": a.lag_error,
        "sensitivities": {"lag": a.d_lag_d_alpha, "margin": a.d_margin_d_alpha},
    }


# ------------------------------------------------------------------- shared pieces
@dataclass(frozen=True)
class _Circle:
    system: CBSystem
    ref: Label
    alpha_ref: float
    sense: float
    lag_ref: dict


def _circle(system: CBSystem) -> _Circle:
    g = system.graph
    if not g.is_connected:
        raise ParameterError(f"station placement needs one connected collective, got {g}")
    eq = circling(system)
    if not eq.exists:
        raise ParameterError(f"the collective has no circling equilibrium: {eq.reason}")
    ref = g.components[0].reference
    lags = {lab: st.lag_ref for lab, st in eq.stations.items()}
    sense = 1.0 if eq.details["sense"] == "ccw" else -1.0
    return _Circle(system, g.label(ref), float(system.alpha[ref]), sense, lags)


def _new_label(graph: PursuitGraph, label: Label) -> Label:
    return graph.add_agent(label, graph.labels[0]).labels[-1]


def _half_range(sense: float, bounds=None) -> tuple[float, float]:
    lo, hi = (EDGE, math.pi - EDGE) if sense > 0 else (-math.pi + EDGE, -EDGE)
    if bounds is not None:
        lo, hi = max(lo, float(bounds[0])), min(hi, float(bounds[1]))
        if not lo <= hi:
            side = "(0, 180 deg)" if sense > 0 else "(-180 deg, 0)"
            raise ParameterError(
                f"alpha_bounds {tuple(bounds)} leave no bearing inside the rotation sense's "
                f"half range {side}"
            )
    return lo, hi


def _level(min_margin: float | None) -> float | None:
    if min_margin is None or min_margin == -math.inf:
        return None
    if not math.isfinite(float(min_margin)):
        raise ParameterError(f"min_margin must be finite or None, got {min_margin}")
    return float(min_margin)


def _ipopt(tol: float) -> dict:
    return {
        "print_time": False,
        "ipopt.print_level": 0,
        "ipopt.sb": "yes",
        "ipopt.tol": tol,
        "ipopt.max_iter": 500,
    }


def _single_solver(kind: str) -> ca.Function:
    """The calling thread's cached 1-D NLP (nlpsol objects are never shared by threads)."""
    return _single_solver_for(kind, threading.get_ident())


@lru_cache(maxsize=16)
def _single_solver_for(kind: str, thread: int) -> ca.Function:
    """1-D NLP in alpha_b; p = [target_1, target_2, alpha_ref, tau, min_margin, weight]."""
    a, p = ca.SX.sym("alpha_b"), ca.SX.sym("p", 6)
    t1, t2, ar, tau, m, w = ca.vertsplit(p)
    if kind == "circling":
        f = 1 - ca.cos(2 * ca.sign(ca.sin(ar)) * a - t1)
    else:
        rho = ca.sin(a - tau) / ca.sin(ar - tau)
        f = (rho - t1) ** 2 + 2 * w * (1 - ca.cos(ca.pi - a + 2 * tau - t2))
    g = ca.vertcat(*_rh_rows(_CA, a, ar, tau, m))
    return ca.nlpsol(f"place_{kind}", "ipopt", {"x": a, "p": p, "f": f, "g": g}, _ipopt(1e-12))


def _solve_1d(kind, starts, p, lo, hi, m):
    """Best of several starts: (alpha, objective, status, iterations, seconds)."""
    solver = _single_solver(kind)
    big = math.inf
    lbg, ubg = ([-big, 0.0], [0.0, big]) if m is not None else ([-big, -big], [big, big])
    best, iters, secs = None, 0, 0.0
    for x0 in starts:
        tic = time.perf_counter()
        res = solver(x0=x0, p=p, lbx=lo, ubx=hi, lbg=lbg, ubg=ubg)
        secs += time.perf_counter() - tic
        st = solver.stats()
        iters += int(st["iter_count"])
        alpha = float(np.clip(float(res["x"]), lo, hi))
        ok = st["return_status"] in _OK
        # a degenerate compromise only wins if nothing else is found (exact ones always do)
        f = float(res["f"])
        key = (not ok, degenerate_station(alpha, p[3]) and f >= 1e-14, f)
        if best is None or key < best[0]:
            best = (key, alpha, st["return_status"])
        if ok and best[0][2] < 1e-14:
            break
    return best[1], best[0][2], best[2], iters, secs


def degenerate_station(alpha_b: float, tau: float = 0.0) -> bool:
    """Whether bearing `alpha_b` puts the agent on its parent (`DEGENERATE`).

    Examples
    --------
    >>> degenerate_station(2e-6), degenerate_station(0.1)
    (True, False)
    """
    return abs(math.sin(float(alpha_b) - float(tau))) < DEGENERATE


def _feasible(alpha, alpha_ref, tau, m, lo, hi) -> bool:
    if not lo - 1e-12 <= alpha <= hi + 1e-12:
        return False
    if m is None:
        return True
    h1, h2 = _rh_rows(_NP, alpha, alpha_ref, tau, m)
    return bool(h1 <= FEAS and h2 >= -FEAS)


def _m(value: float) -> str:
    """A margin with 3 decimals and no '-0.000'."""
    return f"{round(float(value), 3) + 0.0:.3f}"


def _small(angle: float) -> str:
    return f"{angle:.2g} rad" if abs(angle) < 1e-3 else fa(angle)


def _lag_error(a, b):
    return np.abs(wrap(np.asarray(a, dtype=float) - np.asarray(b, dtype=float)))
