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

from . import _law as law
from ._law import NUMPY

__all__ = [
    "CHEAP_SUB",
    "CHEAP_VALUES",
    "OUTPUT_BUDGET",
    "ROW_WISE_AGENTS",
    "arc_lengths",
    "arc_lengths_squared",
    "refine_grid",
    "safe_steps",
    "subdivision",
    "vouched",
]

OUTPUT_BUDGET = 25_000_000
"""Most values (samples x 3n) held in one integrator call's oversampled output."""
CHEAP_VALUES = 200_000
"""Output this small (values per chunk) costs CVODES nothing measurable."""
CHEAP_SUB = 8
"""Sub-intervals per output interval used whenever the output stays that small."""
ROW_WISE_AGENTS = 5000
"""From this many agents on, arcs are gathered row by row (the gathers stay in cache)."""


class KeptSamples:
    """The states at the user's output times, copied into one array as a run goes.

    A chunk's oversampled output (`refine_grid`) is dropped as soon as its
    samples at the user's times are copied out, so a run holds the requested
    samples plus one chunk, however long it is.

    Parameters
    ----------
    x0 : ndarray, shape (3n,)
        The state at ``t[0]``.
    t : ndarray, shape (K,)
        The user's output times (at most K samples are kept).

    Examples
    --------
    >>> kept = KeptSamples(np.zeros(3), np.array([0.0, 1.0, 2.0]))
    >>> kept.extend([np.ones(3)], [1.0])
    >>> states, times = kept.result()
    >>> states.shape, times.tolist(), kept.last.tolist()
    ((2, 3), [0.0, 1.0], [1.0, 1.0, 1.0])
    """

    def __init__(self, x0: np.ndarray, t: np.ndarray) -> None:
        self._states = np.empty((len(t), x0.size))
        self._times = np.empty(len(t))
        self._states[0], self._times[0] = x0, t[0]
        self._count = 1

    @property
    def last(self) -> np.ndarray:
        """The latest kept state (a read-only view)."""
        row = self._states[self._count - 1]
        row.flags.writeable = False
        return row

    def extend(self, rows, times) -> None:
        """Append states `rows` (sequence of (3n,) arrays) at `times` (copied)."""
        m = len(rows)
        if self._count + m > len(self._states):
            raise ValueError(f"more than the {len(self._states)} samples asked for")
        for i, row in enumerate(rows):  # row by row: no temporary of the whole chunk
            self._states[self._count + i] = row
        self._times[self._count : self._count + m] = times
        self._count += m

    def result(self) -> tuple[np.ndarray, np.ndarray]:
        """(states (k, 3n), times (k,)) kept so far; trimmed copies if fewer than asked."""
        if self._count == len(self._states):
            return self._states, self._times
        return self._states[: self._count].copy(), self._times[: self._count].copy()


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


def safe_steps(
    states: np.ndarray, targets: np.ndarray, alpha: np.ndarray, mu: np.ndarray, d_c: float
) -> np.ndarray:
    """The longest step from each state that provably keeps every arc above `d_c`.

    With the CB law ``u_i = mu_i sin(kappa_i - alpha_i) + w_i`` (``w_i = v_i / rho_i``
    the line-of-sight rate, ``v_i = sin kappa_i + sin theta_i``), an arc obeys
    ``rho' = -cos kappa - cos theta``, ``kappa' = -mu sin(kappa - alpha)`` and
    ``theta_i' = w_i - u_j``, so ``|rho_i''| <= K_i + |w_i| + U_j`` with
    ``K_i = mu_i |sin(kappa_i - alpha_i)|`` (``|kappa - alpha|`` only shrinks; ``K = mu``
    beyond 90 deg) and ``U_j = K_j + 2 / f_j`` while every arc k stays above a
    floor ``f_k``. Then ``rho_i(t + h) >= rho_i + rho_i' h - M_i h^2 / 2``, and a step
    for which every such bound stays above its floor keeps every arc there (the
    first arc to reach its floor would contradict its own bound).

    ``|w_i|`` is bounded two ways, and the longer step taken: ``|w_i| <= 2 / f_i``;
    or, where ``a = 2 cos theta_i + cos kappa_i < 0`` (a pursuer closing in from
    behind, as in a tail chase), from ``w_i' = (a w_i - cos theta_i u_j + cos kappa_i
    kappa_i') / rho_i``: while ``a <= a_0 / 2 = -c``, ``|w_i|`` never exceeds
    ``max(|w_i(0)|, (U_j + K_i) / c)``; with twice that bound ``W``, ``a`` stays
    below ``-c`` for ``h <= c / (2 (W + U_j) + K_i)`` (``|a'| <= 2 |theta'| +
    |kappa'|``), which closes the argument. Each arc also has the first-order
    step ``room / 2`` (``|rho'| <= 2``). Two choices of floor are tried, ``f = d_c``
    for every arc (room ``gap``) and ``f_k = d_c + gap_k / 2`` (room ``gap / 2``),
    and the longer step is returned.

    Parameters
    ----------
    states : ndarray, shape (K, 3n)
        Flat states (layout of `cbopt.models`), every arc longer than `d_c`.
    targets : ndarray of int, shape (n,)
    alpha, mu : ndarray, shape (n,)
        Bearing angles (rad) and gains (1 / time).
    d_c : float
        Collision distance.

    Returns
    -------
    ndarray, shape (K,)
        Steps in time units (0 where a state is not above `d_c`).

    Examples
    --------
    >>> x = np.array([[0.0, 0.0, 0.0, 1.0, 0.0, np.pi]])  # head on, 1 apart, closing at 2
    >>> h = safe_steps(x, np.array([1, 0]), np.zeros(2), np.ones(2), 1e-3)
    >>> bool(0.4995 <= h[0] <= 0.4996)  # (1 - 1e-3) / 2: the head-on limit
    True
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        arcs = law.arcs(NUMPY, states[:, 0::3], states[:, 1::3], states[:, 2::3], targets)
        rho, sk, ck = arcs.rho, arcs.sin_kappa, arcs.cos_kappa
        st, ct = arcs.sin_theta, arcs.cos_theta
        ca, sa = np.cos(alpha), np.sin(alpha)
        big_k = mu * np.where(ck * ca + sk * sa >= 0.0, np.abs(sk * ca - ck * sa), 1.0)
        w = law.line_of_sight_rate(sk, st, arcs.inv_rho)
        rate, a = -ck - ct, 2.0 * ct + ck
        gap = rho - d_c
        best = np.zeros(states.shape[0])
        for floor, room in ((np.full_like(gap, d_c), gap), (d_c + 0.5 * gap, 0.5 * gap)):
            u_j = (big_k + 2.0 / floor)[:, targets]
            crude = np.maximum(0.5 * room, _quadratic(rate, big_k + 2.0 / floor + u_j, room))
            c = -0.5 * a
            w_bar = 2.0 * np.maximum(np.abs(w), (u_j + big_k) / c)
            sharp = np.minimum(
                c / (2.0 * (w_bar + u_j) + big_k), _quadratic(rate, big_k + w_bar + u_j, room)
            )
            step = np.maximum(crude, np.where(a < 0.0, sharp, 0.0))
            best = np.maximum(best, np.min(np.where(gap > 0.0, step, 0.0), axis=1))
    return np.nan_to_num(best, nan=0.0, posinf=0.0)


def _quadratic(rate: np.ndarray, big_m: np.ndarray, room: np.ndarray) -> np.ndarray:
    """Largest h with ``rate h - big_m h^2 / 2 >= -room`` (stable form of the root)."""
    return 2.0 * room / (np.sqrt(rate * rate + 2.0 * big_m * room) - rate)
