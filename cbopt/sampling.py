"""Sampled output for collision screening: how finely, and what it proves.

An arc's length changes no faster than 2 (``|rho'| = |cos kappa + cos theta|
<= 2``, unit speeds), so between samples ``t_k < t_k+1`` it stays above
``rho_k - 2 (t_k+1 - t_k)``. Only an interval's start may vouch for it: a state
computed past an undetected collision is no solution. `cbopt.simulate` and
`cbopt.batch` sample each output interval finely enough (`subdivision`) that
this bound usually clears the collision distance on the first pass, and
re-integrate only the intervals it does not vouch for (`unvouched`).

States are flat rows in the layout of `cbopt.models` (agent i at columns
``3i, 3i+1, 3i+2`` = x, y, heading); ``targets[i]`` is the index of agent i's
target. Lengths are in the model's unit (unit speed: lengths and times agree).
"""

from __future__ import annotations

import math

import numpy as np

OUTPUT_BUDGET = 25_000_000
"""Most values (samples x 3n) held in one integrator call's oversampled output."""
CHEAP_VALUES = 200_000
"""Output this small (values per chunk) costs CVODES nothing measurable."""
CHEAP_SUB = 8
"""Sub-intervals per output interval used whenever the output stays that small."""
ROW_WISE_AGENTS = 5000
"""From this many agents on, arcs are gathered row by row (the gathers stay in cache)."""


def subdivision(t: np.ndarray, rho_min: float, max_sub: int = 1024) -> int:
    """Sub-intervals per output interval so that sub-steps are <= rho_min / 3.

    Then an interval's start vouches for it whenever ``rho_min / 3 > d_c``
    (the bound ``rho - 2 dt``), without more output than that needs.

    Examples
    --------
    >>> subdivision(np.array([0.0, 1.0, 2.0]), rho_min=0.5)
    6
    """
    dt = float(np.max(np.diff(t)))
    return int(min(max_sub, max(1, math.ceil(3.0 * dt / rho_min))))


def refine_grid(t: np.ndarray, sub: int) -> np.ndarray:
    """`t` with every interval split into `sub` equal parts (t is every sub-th point).

    Examples
    --------
    >>> refine_grid(np.array([0.0, 1.0, 3.0]), 2).tolist()
    [0.0, 0.5, 1.0, 2.0, 3.0]
    """
    if sub == 1:
        return t
    frac = np.arange(sub) / sub
    inner = t[:-1, None] + frac[None, :] * np.diff(t)[:, None]
    return np.append(inner.reshape(-1), t[-1])


def arc_lengths_squared(xs: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Squared arc lengths of flat states (K, 3n) -> (K, n).

    Large rows are done one by one (their gathers stay in cache: 2-4x faster
    than gathering whole columns of a large (K, 3n) array at once).

    Examples
    --------
    >>> arc_lengths_squared(np.array([[0.0, 0, 0, 3, 4, 0]]), np.array([1, 0])).tolist()
    [[25.0, 25.0]]
    """
    targets = np.asarray(targets)
    if targets.size < ROW_WISE_AGENTS:  # small rows: whole columns, less Python overhead
        dx = np.take(xs, 3 * targets, axis=1)
        dx -= xs[:, 0::3]
        dy = np.take(xs, 3 * targets + 1, axis=1)
        dy -= xs[:, 1::3]
        dx *= dx
        dx += dy * dy
        return dx
    out = np.empty((xs.shape[0], targets.size))
    for row, res in zip(xs, out, strict=True):
        px, py = row[0::3], row[1::3]
        dx, dy = px[targets] - px, py[targets] - py
        np.multiply(dx, dx, out=res)
        res += dy * dy
    return out


def arc_lengths(states: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Arc lengths for states of shape (..., n, 3) -> (..., n)."""
    px, py = states[..., 0], states[..., 1]
    return np.hypot(px[..., targets] - px, py[..., targets] - py)


def vouched(rho2_start: np.ndarray, fine: np.ndarray, d_c: float) -> np.ndarray:
    """Whether each sampled interval's start proves it collision-free.

    Parameters
    ----------
    rho2_start : ndarray, shape (..., K - 1)
        Smallest squared arc length at each interval's start.
    fine : ndarray, shape (K,)
        Sample times.
    d_c : float
        Collision distance.

    Returns
    -------
    ndarray of bool, shape (..., K - 1)
        ``min rho_k - 2 dt_k > d_c`` (compared squared; NaN is never vouched for).

    Examples
    --------
    >>> vouched(np.array([1.0, 0.04]), np.array([0.0, 0.1, 0.2]), 1e-3).tolist()
    [True, False]
    """
    return rho2_start > (d_c + 2.0 * np.diff(fine)) ** 2
