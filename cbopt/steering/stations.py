"""Stations of a branch agent on a circling collective, and station errors."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .._shape_numeric import shape_numeric
from ..angles import wrap
from ..equilibria import Equilibrium, circling
from ..errors import ParameterError
from ..graph import Label
from ..initial import state_from_shape
from ..stability import stability
from ..system import CBSystem

__all__ = [
    "BranchStation",
    "branch_station",
    "corotating_positions",
    "station_error",
    "station_lags",
    "station_state",
]


# ---------------------------------------------------------------- stations
@dataclass(frozen=True)
class BranchStation:
    """The circling station of one branch agent at a given lag behind its target.

    Attributes
    ----------
    label, pursues : Label
        The branch agent and its target.
    lag : float
        Central angle behind the target along the motion, [0, 2 pi) (rad).
    alpha : float
        Bearing angle that holds the station (rad): ``sense * lag / 2``.
    theta, rho_tilde : float
        Equilibrium shape of b's arc (rad; scale-free).
    margin : float
        Minus the largest real part of b's own eigenvalues at constant `alpha`
        (rescaled time; > 0: stable).
    sense : str
        ``"ccw"`` or ``"cw"`` (the circling direction).
    equilibrium : Equilibrium
        The circling equilibrium of the system with ``alpha_b = alpha``.
    """

    label: Label
    pursues: Label
    lag: float
    alpha: float
    theta: float
    rho_tilde: float
    margin: float
    sense: str
    equilibrium: Equilibrium = field(repr=False)

    def as_dict(self) -> dict:
        """JSON form (angles in radians)."""
        keys = ("label", "pursues", "lag", "alpha", "theta", "rho_tilde", "margin", "sense")
        return {k: getattr(self, k) for k in keys}


def branch_station(
    system: CBSystem, label: Label, lag: float | None = None, alpha: float | None = None
) -> BranchStation:
    """The station of branch agent `label` at `lag` behind its target (or for `alpha`).

    Parameters
    ----------
    system : CBSystem
        A connected system whose cycle circles; `label` is a branch agent.
    label : Label
    lag : float, optional
        Desired lag behind the agent's target, radians in (0, 2 pi).
    alpha : float, optional
        Alternatively the bearing angle (give exactly one of `lag`, `alpha`).

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> st = branch_station(s, 4, lag=math.radians(200))
    >>> round(math.degrees(st.alpha)), round(st.margin, 3)
    (100, -0.076)
    """
    graph = system.graph
    if not graph.is_connected:
        raise ParameterError(
            "steering needs a connected system; pass one component "
            "(cbopt.equilibria.component_system)"
        )
    b = graph.index(label)
    label = graph.label(b)  # "4" names the int label 4: key dicts by the real label
    if graph.tier[b] == 0:
        raise ParameterError(f"agent {label} is on the cycle: only branch agents have stations")
    if (lag is None) == (alpha is None):
        raise ParameterError("give exactly one of lag= and alpha=")
    ref = graph.components[0].reference
    sense = 1.0 if math.sin(system.alpha[ref]) > 0 else -1.0
    if alpha is None:
        lag = float(lag)
        if not (0.0 < lag < 2 * math.pi):
            raise ParameterError(f"lag must be in (0, 2 pi) radians, got {lag!r}")
        alpha = sense * lag / 2.0
    eq = circling(system.with_alpha({label: float(alpha)}))
    if not eq.exists:
        raise ParameterError(f"no circling station for alpha_{label} = {alpha:.6g}: {eq.reason}")
    st = eq.stations[label]
    margin = stability(eq).agents[label].margin
    return BranchStation(
        label,
        st.pursues,
        float(st.lag),
        float(alpha),
        st.theta,
        st.rho_tilde,
        float(margin),
        eq.details["sense"],
        eq,
    )


def station_state(
    station: BranchStation, offset: Sequence[float] = (0.0, 0.0), scale: float = 1.0
) -> np.ndarray:
    """Full state (3n,) on the station's equilibrium, agent moved by `offset`.

    ``offset = (d_theta, d_rho_tilde)`` displaces the agent's arc shape; its
    heading stays on the CB manifold (``kappa_b = alpha*``).
    """
    eq = station.equilibrium
    b = eq.system.graph.index(station.label)
    theta, rt = eq.theta.copy(), eq.rho_tilde.copy()
    theta[b] += float(offset[0])
    rt[b] += float(offset[1])
    return state_from_shape(eq.system, theta, scale * rt)


def station_error(station: BranchStation, states: np.ndarray) -> np.ndarray:
    """Station error of full states (..., 3n) or (..., n, 3): (..., 3) array.

    Columns: ``wrap(theta_b - theta*)``, ``rho_b/rho_ref - rho_tilde*``,
    ``wrap(kappa_b - alpha*)``. The norm of the first two is the station error.
    """
    graph = station.equilibrium.system.graph
    n = graph.n
    x = np.asarray(states, dtype=float)
    x = x.reshape(*x.shape[: x.ndim - (1 if x.shape[-1] == 3 * n else 2)], n, 3)
    kappa, theta, rho = shape_numeric(x, np.asarray(graph.targets))
    b, ref = graph.index(station.label), graph.components[0].reference
    return np.stack(
        [
            wrap(theta[..., b] - station.theta),
            rho[..., b] / rho[..., ref] - station.rho_tilde,
            wrap(kappa[..., b] - station.alpha),
        ],
        axis=-1,
    )


def _centre(station: BranchStation, x: np.ndarray) -> np.ndarray:
    """Circle centre (K, 2) from the reference agent's pose (x of shape (K, n, 3))."""
    g = station.equilibrium.system.graph
    ref = g.components[0].reference
    sgn = 1.0 if station.sense == "ccw" else -1.0
    r_ref = np.linalg.norm(x[:, g.targets[ref], :2] - x[:, ref, :2], axis=1)
    radius = r_ref / (2.0 * abs(math.sin(station.equilibrium.system.alpha[ref])))
    phi = x[:, ref, 2]
    return x[:, ref, :2] + sgn * radius[:, None] * np.column_stack([-np.sin(phi), np.cos(phi)])


def corotating_positions(station: BranchStation, states: np.ndarray) -> np.ndarray:
    """Positions (K, n, 2) in the frame turning with the circle, target fixed at angle 0.

    Origin at the circle's centre (from the reference agent's pose); the
    station's target agent is turned onto the +x axis at every sample, so
    circling agents at their stations are fixed points and a lag shows as the
    polar angle behind +x (clockwise for ccw circling).
    """
    g = station.equilibrium.system.graph
    x = np.asarray(states, dtype=float).reshape(-1, g.n, 3)
    z = (x[..., 0] + 1j * x[..., 1]) - (_centre(station, x) @ np.array([1.0, 1j]))[:, None]
    z = z * np.exp(-1j * np.angle(z[:, g.index(station.pursues)]))[:, None]
    return np.stack([z.real, z.imag], axis=-1)


def station_lags(station: BranchStation, states: np.ndarray) -> np.ndarray:
    """Lag of the station's agent behind its target about the circle's centre, [0, 2 pi).

    `states` are full states (K, 3n) or (K, n, 3) (or one state); returns (K,).
    """
    g = station.equilibrium.system.graph
    pos = corotating_positions(station, states)[:, g.index(station.label)]
    sgn = 1.0 if station.sense == "ccw" else -1.0
    return np.mod(-sgn * np.arctan2(pos[:, 1], pos[:, 0]), 2 * np.pi)
