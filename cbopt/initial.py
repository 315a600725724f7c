"""Initial states for simulation: random, on the CB manifold, from shape variables.

All states use the layout of `cbopt.models`: agent i at ``x[3i:3i+3]`` =
(position x, position y, heading phi), world frame, radians.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .errors import ParameterError
from .graph import PursuitGraph
from .models import model_for
from .system import CBSystem

__all__ = [
    "manifold_state",
    "on_manifold",
    "random_state",
    "state_from_shape",
    "state_from_similarity",
]


def random_state(
    graph: PursuitGraph,
    seed: int | None = 0,
    scale: float | None = None,
    min_distance: float | None = None,
) -> np.ndarray:
    """A generic random full state (positions in a disc, uniform headings).

    Parameters
    ----------
    graph : PursuitGraph
        The graph (only its size and arcs matter).
    seed : int or None
        Seed of `numpy.random.default_rng`; the same seed gives the same state.
    scale : float, optional
        Disc radius; default ``2 sqrt(n)`` (about unit spacing).
    min_distance : float, optional
        Every arc starts at least this long (default ``scale / (4 sqrt(n))``);
        positions are redrawn until it holds.

    Returns
    -------
    ndarray, shape (3n,)

    Examples
    --------
    >>> from cbopt.graph import cycle
    >>> random_state(cycle(3), seed=1).shape
    (9,)
    """
    n = graph.n
    if seed is not None and (not isinstance(seed, int | np.integer) or seed < 0):
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(seed)
    scale = 2.0 * np.sqrt(n) if scale is None else float(scale)
    if not (np.isfinite(scale) and scale > 0):
        raise ParameterError(f"scale must be finite and > 0, got {scale}")
    d_min = scale / (4.0 * np.sqrt(n)) if min_distance is None else float(min_distance)
    targets = np.asarray(graph.targets)
    pos = _disc(rng, n, scale)
    for _ in range(1000):
        short = np.linalg.norm(pos[targets] - pos, axis=1) < d_min
        if not short.any():
            break
        pos[short] = _disc(rng, int(short.sum()), scale)
    else:
        raise ParameterError(f"cannot place {n} agents {d_min:g} apart in radius {scale:g}")
    phi = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([pos, phi]).reshape(-1)


def _disc(rng: np.random.Generator, k: int, radius: float) -> np.ndarray:
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, k))
    a = rng.uniform(-np.pi, np.pi, k)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def on_manifold(system: CBSystem, state: Sequence[float] | np.ndarray) -> np.ndarray:
    """Replace the headings of `state` so that every agent is on the CB manifold.

    Agent i's heading becomes ``angle(r_j - r_i) - alpha_i``, i.e. ``kappa_i =
    alpha_i`` (paper: Lambda_i = -1). Positions are kept.
    """
    x = np.array(state, dtype=float).reshape(system.n, 3)
    d = x[np.asarray(system.graph.targets), :2] - x[:, :2]
    x[:, 2] = np.arctan2(d[:, 1], d[:, 0]) - np.asarray(system.alpha)
    return x.reshape(-1)


def manifold_state(
    system: CBSystem, seed: int | None = 0, scale: float | None = None
) -> np.ndarray:
    """A random state on the CB manifold (random positions, CB headings).

    Examples
    --------
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    >>> manifold_state(s, seed=0).shape
    (6,)
    """
    return on_manifold(system, random_state(system.graph, seed=seed, scale=scale))


def state_from_shape(
    system: CBSystem,
    theta: Sequence[float] | np.ndarray,
    rho: Sequence[float] | np.ndarray,
    kappa: Sequence[float] | np.ndarray | None = None,
    frame: Sequence[float] | np.ndarray = (0.0, 0.0, 0.0),
    closure_tol: float = 1e-8,
) -> np.ndarray:
    """Full state from shape variables of every arc plus a frame.

    Parameters
    ----------
    system : CBSystem
        The system (its alphas are the default `kappa`: on the CB manifold).
    theta, rho : array_like, shape (n,)
        Per arc (named by the pursuer, graph order): the paper's theta_ji and rho_ij.
    kappa : array_like, shape (n,), optional
        Per arc; default ``alpha`` (on the CB manifold).
    frame : array_like, shape (3,) or (3, C)
        Position and heading of each component's reference agent.
    closure_tol : float
        The reference arcs are implied by the others; their given values must
        agree with the reconstruction to this tolerance, or a `ParameterError`
        says by how much the cycle fails to close.

    Returns
    -------
    ndarray, shape (3n,)
    """
    n = system.n
    kappa = np.asarray(system.alpha if kappa is None else kappa, dtype=float)
    theta, rho = np.asarray(theta, dtype=float), np.asarray(rho, dtype=float)
    for name, v in (("kappa", kappa), ("theta", theta), ("rho", rho)):
        if v.shape != (n,) or not np.all(np.isfinite(v)):
            raise ParameterError(f"{name} must be {n} finite values")
    if np.any(rho <= 0):
        raise ParameterError("every rho must be > 0")
    n_comp = len(system.graph.components)
    frame_arr = np.asarray(frame, dtype=float).reshape(3, -1)
    if frame_arr.shape[1] == 1 and n_comp > 1:
        frame_arr = np.repeat(frame_arr, n_comp, axis=1)
    model = model_for(system.graph)
    x, closure = model.full_from_shape(kappa, theta, rho, frame_arr)
    residual = float(np.max(np.abs(np.asarray(closure))))
    if residual > closure_tol:
        raise ParameterError(
            f"shape variables do not close the cycle (residual {residual:.3g} > {closure_tol:g})"
        )
    return np.asarray(x).reshape(-1)


def state_from_similarity(
    system: CBSystem, w: np.ndarray, log_scale: np.ndarray | float = 0.0
) -> np.ndarray:
    """Full state on the CB manifold from similarity coordinates.

    Parameters
    ----------
    system : CBSystem
    w : ndarray, shape (2 nfree,)
        Column-major vec of the free agents' similarity coordinates
        (`cbopt.models`, ``w_i = (z_i - z_ref)/(z_target(ref) - z_ref)``).
    log_scale : float or ndarray (C,)
        ``ln rho_ref`` of each component. Each component's reference arc is laid
        along +x; component c is shifted by ``4 c`` times the largest scale so the
        components stay apart.

    Returns
    -------
    ndarray, shape (3n,)
    """
    from .models import GraphStructure

    st = GraphStructure.of(system.graph)
    z = np.zeros(st.n, dtype=complex)
    z[[st.targets[r] for r in st.references]] = 1.0
    z[st.free] = w[0::2] + 1j * w[1::2]
    scale = np.exp(np.broadcast_to(np.asarray(log_scale, dtype=float), (st.n_components,)))
    comp = np.asarray(st.component)
    z = z * scale[comp] + 4.0 * scale.max() * comp
    x = np.column_stack([z.real, z.imag, np.zeros(st.n)]).reshape(-1)
    return on_manifold(system, x)
