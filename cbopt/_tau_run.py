"""The rescaled-time continuation of `cbopt.classify`, summarised chunk by chunk.

Private module. A run on the CB manifold is continued in similarity
coordinates (``y = [vec(w); lambda]``, ``lambda = ln rho_ref`` per component) in
`CHUNKS` integrator calls, and each chunk is reduced at once to what the
classifier decides on: the shape features ``(cos theta, sin theta, rho_tilde)``
of the first and last samples and their column-wise extremes over the last
quarter and the last half. A feature's largest deviation from its final value
over a window, ``max(max - last, last - min)``, is then exactly what the whole
sample array would give. The periodicity test reads the last half once more,
from memory when its features fit in `KEEP_BYTES`, otherwise by integrating its
chunks again from the stored chunk starts (the same calls, so the same
numbers). Memory is thus one chunk plus the chunk starts, whatever the size of
the formation.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from ._shape_numeric import similarity_features, similarity_lengths
from .models import GraphStructure, model_for
from .simulate import IntegratorMethod, Trajectory, call_integrator, integrator_for

CHUNKS = 40
"""Integrator calls per continuation horizon."""
FEATURE_VALUES = 250_000
"""Agents x samples whose features are computed at once (their temporaries: ~30 MB)."""
RT_FLOOR = 1e-5
"""Smallest arc relative to its reference (``rho_tilde``) before the continuation stops."""
KEEP_BYTES = 128 * 2**20
"""Most bytes of last-half features kept in memory for the periodicity test."""

HalfChunks = Callable[[], Iterator[tuple[np.ndarray, np.ndarray]]]


@dataclass(frozen=True)
class Run:
    """One continuation horizon, reduced (see the module docstring).

    ``w`` holds the last state only, as one row; ``first`` / ``last`` are the
    features of the first and last samples; ``quarter`` and ``half`` are the
    column-wise (min, max) of the features over the last quarter and last half
    of the samples; ``half_chunks()`` yields (tau, features) of the last half.
    """

    w: np.ndarray
    first: np.ndarray
    last: np.ndarray
    quarter: tuple[np.ndarray, np.ndarray]
    half: tuple[np.ndarray, np.ndarray]
    half_chunks: HalfChunks
    lambda_dot: float
    omega: float
    heading_spread: float
    collided: bool = False
    tau_collision: float = 0.0
    agents: tuple = ()
    real_collision: bool = True

    def drift(self, cols: np.ndarray | slice = slice(None)) -> float:
        """Largest change of the features `cols` over the last quarter, to their final value."""
        lo, hi = self.quarter
        last = self.last[cols]
        return float(np.max(np.maximum(hi[cols] - last, last - lo[cols])))


class _Window:
    """Column-wise min and max of the feature rows from global row `start` on."""

    def __init__(self, start: int) -> None:
        self.start, self.lo, self.hi = start, None, None

    def add(self, row0: int, f: np.ndarray) -> None:
        part = f[max(0, self.start - row0) :]
        if not part.size:
            return
        lo, hi = part.min(axis=0), part.max(axis=0)
        self.lo = lo if self.lo is None else np.minimum(self.lo, lo)
        self.hi = hi if self.hi is None else np.maximum(self.hi, hi)


class Continuation:
    """Rescaled-time continuation of a run in similarity coordinates."""

    def __init__(self, traj: Trajectory, method: IntegratorMethod, kappa_rho_end) -> None:
        self.system = traj.system
        self.structure = GraphStructure.of(traj.graph)
        self.model = model_for(traj.graph)
        n = self.system.n
        self.samples = int(min(20_000, max(2_000, 2e6 / n)))
        self.method = method
        self.nf = self.structure.free.size
        w0 = np.asarray(self.model.similarity_from_full(traj.final_state))
        refs = list(self.structure.references)
        lam0 = np.log(kappa_rho_end[1][refs])
        self.start = np.concatenate([w0.reshape(-1, order="F"), lam0])
        self.alpha = np.asarray(self.system.alpha)
        self.log_dc = float(np.log(traj.stats.get("collision_distance", 1e-3)))
        self.candidates: dict = {}  # the classifier's equilibrium look-ups, kept between horizons

    def _integrate(self, y0: np.ndarray, horizon: float, k: int) -> np.ndarray:
        grid = tuple(np.linspace(0.0, 1.0, k + 1)[1:].tolist())
        f = integrator_for(self.structure, "similarity", self.method, grid)
        seg = np.empty((k + 1, y0.size))  # the start, then the k outputs written in place
        seg[0] = y0
        call_integrator(f, y0, np.append(self.alpha, horizon), k, out=seg[1:])
        return seg

    def features(self, y: np.ndarray) -> np.ndarray:
        """Shape features ``[cos theta, sin theta, rho_tilde]`` (K, 3n) of states `y`.

        Computed `FEATURE_VALUES` values at a time, so their temporaries stay small.
        """
        n = self.system.n
        out = np.empty((y.shape[0], 3 * n))
        rows = max(1, FEATURE_VALUES // n)
        for i in range(0, y.shape[0], rows):
            w = y[i : i + rows, : 2 * self.nf]
            cos_t, sin_t, rt, _ = similarity_features(w, self.structure, self.alpha)
            out[i : i + rows, :n], out[i : i + rows, n : 2 * n] = cos_t, sin_t
            out[i : i + rows, 2 * n :] = rt
        return out

    def run(self, y0: np.ndarray, horizon: float, chunks: int = CHUNKS) -> Run:
        """Integrate `horizon` of tau in chunks, watching for collisions ahead.

        The state carries ``lambda = ln rho_ref``, so real arc lengths
        ``rho_tilde * rho_ref`` are known: an arc reaching the run's collision
        distance is a collision ahead. An arc that only shrinks relative to a
        growing reference (rho_tilde -> 0 at a safe real distance) stops the
        continuation as undetermined.
        """
        k = max(1, self.samples // chunks)
        total = k * chunks + 1
        quarter, half = _Window(int(0.75 * total)), _Window(total // 2)
        starts, kept, y = [y0], [], y0
        keep = (total - total // 2) * 3 * self.system.n * 8 <= KEEP_BYTES
        tau = np.linspace(0.0, horizon, total)
        rt, _ = self.lengths(y0[None, :])
        closest = (float(rt.min()), int(np.argmin(rt[0])))  # smallest rho_tilde so far, its arc
        for c in range(chunks):
            try:
                seg = self._integrate(y, horizon / chunks, k)
                failed = not np.all(np.isfinite(seg))
            except RuntimeError:
                failed = True
            if failed:  # the 1/rho_tilde singularity: judge by the last good state
                _, log_rho = self.lengths(y[None, :])
                real = bool(log_rho.min() <= self.log_dc + np.log(100.0))
                return self._collision(y, closest[1], horizon / chunks * c, horizon / chunks, real)
            rt, log_rho = self.lengths(seg)
            arc = int(np.unravel_index(np.argmin(rt), rt.shape)[1])
            rt_min, log_min = float(rt.min()), float(log_rho.min())
            del rt, log_rho  # a chunk's worth of arcs: not kept while its features are made
            if log_min <= self.log_dc or rt_min < RT_FLOOR:
                real = log_min <= self.log_dc
                return self._collision(seg[-1], arc, horizon / chunks * c, horizon / chunks, real)
            closest = min(closest, (rt_min, arc), key=lambda x: x[0])
            f = self.features(seg[1:])
            row0 = c * k + 1
            quarter.add(row0, f)
            half.add(row0, f)
            off = max(0, total // 2 - row0)
            if keep and off < k:
                kept.append((tau[row0 + off : row0 + k], f[off:]))
            y = seg[-1].copy()  # not a view: it would keep the whole chunk
            starts.append(y)
        first = self.features(y0[None, :])[0]
        half_chunks = self._half(starts, k, tau) if not keep else lambda: iter(kept)
        return self._summarise(y, first, f[-1], (quarter, half), half_chunks)

    def _half(self, starts, k, tau) -> HalfChunks:
        """The last half's (tau, features), integrated again from the chunk starts."""
        chunks, total = len(starts) - 1, len(tau)
        step = float(tau[-1]) / chunks

        def again() -> Iterator[tuple[np.ndarray, np.ndarray]]:
            for c in range((total // 2 - 1) // k, chunks):
                f = self.features(self._integrate(starts[c], step, k)[1:])
                row0 = c * k + 1
                off = max(0, total // 2 - row0)
                yield tau[row0 + off : row0 + k], f[off:]

        return again

    def lengths(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """rho_tilde and ln(real arc length) of states ``y = [vec(w); lambda]``."""
        rt = similarity_lengths(y[:, : 2 * self.nf], self.structure)
        comp = np.asarray(self.structure.component)
        return rt, np.log(np.maximum(rt, 1e-300)) + y[:, 2 * self.nf :][:, comp]

    def _summarise(self, y_end, first, last, windows, half_chunks) -> Run:
        w = y_end[None, : 2 * self.nf]
        _, _, _, heading = similarity_features(w, self.structure, self.alpha)
        nf = self.structure.free.size
        _, lam, om = self.model.similarity_dynamics(w[-1].reshape(2, nf, order="F"), self.alpha)
        refs = list(self.structure.references)
        comp = np.asarray(self.structure.component)
        v = heading[-1]
        spread = float(np.max(np.abs(v - v[refs][comp])))
        lam_arr, om_arr = np.asarray(lam).ravel(), np.asarray(om).ravel()
        quarter, half = windows
        return Run(
            y_end[None, :],
            first,
            last,
            (quarter.lo, quarter.hi),
            (half.lo, half.hi),
            half_chunks,
            float(np.max(np.abs(lam_arr)) * np.sign(lam_arr[0])),
            float(om_arr[0]),
            spread,
        )

    def _collision(self, y: np.ndarray, arc: int, tau0: float, chunk: float, real: bool) -> Run:
        """Something ends the continuation within (tau0, tau0 + chunk] on `arc`.

        A real collision if the arc's real length reaches the collision distance
        (or the integrator fails on the singularity); otherwise the arc only
        vanishes relative to the reference (``real = False``).
        """
        g = self.system.graph
        agents = (g.label(arc), g.label(g.targets[arc]))
        tau = tau0 + 0.5 * chunk
        none = np.zeros(1)
        return Run(
            y[None, :], none, none, (none, none), (none, none), lambda: iter(()),
            0.0, 0.0, 0.0, True, tau, agents, real,
        )  # fmt: skip
