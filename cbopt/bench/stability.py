"""Stability-map benchmarks as `BenchResult` rows.

Both rows time `cbopt.stability_map.stability_map` (compiled exact kernel,
warm: built and compiled before timing; the first call's time is in the note)
on a grid of the Prop 4.1 plane: ``alpha_1 + alpha_2`` in [0, 2 pi] by
``alpha_3`` in [-pi, pi], ``alpha_1 - alpha_2 = pi/6`` (the paper study's
plane), 1000 x 1000 points (quick: 250 x 400). ``n`` is the number of points.

Benchmarks
----------
``stability_map``
    Against `numpy_closed_form`: vectorised numpy of the general branch block's
    closed forms (docs: theory, 'The general branch block') of the same quantities
    (both eigenvalues, largest real part, verdict codes, NaN where no equilibrium
    exists). Target ratio 1 (at least as fast); the note gives both rates in
    points per second.
``stability_map_loop``
    Against `loop_eigvals`: a plain Python loop that builds agent 3's 2x2 block
    from its closed-form matrix (the general branch block) and calls
    `numpy.linalg.eigvals` per point, timed on `LOOP_POINTS` points spread over
    the grid and scaled linearly to n (the note says so). Target ratio 150.

Before timing, cbopt must agree with both baselines (`BenchmarkError`
otherwise): eigenvalues to 1e-9 relative, except within a few sqrt(eps) of a
double eigenvalue, where the eigenvalues themselves are conditioned only to
sqrt(eps) (`eig_tolerance`); identical verdicts and existence except within
that tolerance of the verdict threshold or of the existence boundary.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping

import numpy as np

from ..equilibria import TOL
from ..stability_map import VERDICTS, stability_map
from .core import BenchmarkError, BenchResult, log_result, summarise, time_alternating

__all__ = [
    "ALPHA_DIFF",
    "GRID",
    "GRID_QUICK",
    "LOOP_POINTS",
    "LOOP_POINTS_QUICK",
    "TARGETS",
    "check_closed_form",
    "check_loop",
    "eig_tolerance",
    "grid",
    "loop_eigvals",
    "numpy_closed_form",
    "suite",
]

ALPHA_DIFF = math.pi / 6
"""``alpha_1 - alpha_2`` of the benchmark plane (studies/paper.toml)."""

GRID = (1000, 1000)
GRID_QUICK = (250, 400)
LOOP_POINTS = 20_000
LOOP_POINTS_QUICK = 2_000
TARGETS = {"stability_map": 1.0, "stability_map_loop": 150.0}
"""Default minimum ratios (the performance issue); `suite`'s `targets` override them."""


def grid(shape: tuple[int, int] = GRID) -> tuple[np.ndarray, np.ndarray]:
    """Flat ``(alpha_sum, alpha_3)`` arrays of a ``(n_sum, n_3)`` grid (radians)."""
    s, a3 = np.meshgrid(np.linspace(0.0, 2 * np.pi, shape[0]), np.linspace(-np.pi, np.pi, shape[1]))
    return s.reshape(-1).copy(), a3.reshape(-1).copy()


def numpy_closed_form(
    alpha_sum: np.ndarray, alpha_branch: np.ndarray, alpha_diff: float = ALPHA_DIFF, tol=1e-8
):
    """The general branch block's closed forms in vectorised numpy (the baseline).

    With ``tau = (alpha_sum - pi)/2`` (k = 1) and ``sin(alpha_1 - tau) =
    cos(alpha_diff/2)`` (the same at every point): ``det = 2 sin^2(alpha_1 -
    tau)``, ``trace = -(sin(alpha_1 - tau)/sin(alpha_3 - tau)) (2 cos(alpha_3 -
    2 tau) - cos alpha_3)``; a real pair as ``trace/2 + sign sqrt(disc)`` and
    ``det`` over it (no cancellation), as cbopt does. Returns ``(real, imag, verdict)`` laid out as
    `cbopt.stability_map.StabilityMap`'s fields (flat), NaN where absent.
    """
    tau = 0.5 * (alpha_sum - np.pi)
    s_ref = math.cos(0.5 * alpha_diff)
    s_b = np.sin(alpha_branch - tau)
    with np.errstate(divide="ignore", invalid="ignore"):
        trace = -(s_ref / s_b) * (2.0 * np.cos(alpha_branch - 2.0 * tau) - np.cos(alpha_branch))
        half = 0.5 * trace
        det = 2.0 * s_ref**2
        disc = half * half - det
        root = np.sqrt(np.abs(disc))
        complex_pair = disc < 0.0
        big = half + np.copysign(root, half)  # real pair: no cancellation
        small = det / big
        exists = (s_b * s_ref > 0.0) & (np.abs(s_b) > TOL)
        nan = np.where(exists, 0.0, np.nan)
        real = np.stack(
            [
                np.where(complex_pair, half, np.maximum(big, small)) + nan,
                np.where(complex_pair, half, np.minimum(big, small)) + nan,
            ]
        )
        im = np.where(complex_pair, root, 0.0) + nan
    imag = np.stack([im, -im])
    code = np.where(real[0] < -tol, 0, np.where(real[0] > tol, 1, 2)).astype(np.int8)
    code[~exists] = VERDICTS.index("absent")
    return real, imag, code


def loop_eigvals(
    alpha_sum: np.ndarray, alpha_branch: np.ndarray, alpha_diff: float = ALPHA_DIFF
) -> np.ndarray:
    """Per point: the closed-form 2x2 branch block, then `numpy.linalg.eigvals` (the baseline).

    The block is ``[[cos(theta)/rho, -(sin alpha_3 + sin theta)/rho^2], [sin theta, L]]``
    at ``theta = pi - alpha_3 + 2 tau``, ``rho = sin(alpha_3 - tau)/sin(alpha_1 - tau)``,
    ``L = -2 sin(tau) sin(alpha_1 - tau)``. Returns complex ``(n, 2)``, NaN where
    ``rho = 0``.
    """
    out = np.full((len(alpha_sum), 2), np.nan, dtype=complex)
    for k, (s, a3) in enumerate(zip(alpha_sum.tolist(), alpha_branch.tolist(), strict=True)):
        tau = 0.5 * (s - math.pi)
        s_ref = math.sin(0.5 * (s + alpha_diff) - tau)
        rho = math.sin(a3 - tau) / s_ref
        if rho == 0.0:
            continue
        theta = math.pi - a3 + 2.0 * tau
        block = np.array(
            [
                [math.cos(theta) / rho, -(math.sin(a3) + math.sin(theta)) / rho**2],
                [math.sin(theta), -2.0 * math.sin(tau) * s_ref],
            ]
        )
        out[k] = np.linalg.eigvals(block)
    return out


def eig_tolerance(
    lam1: np.ndarray, lam2: np.ndarray, rel: float = 1e-9, noise: float = 64 * 2.0**-52
) -> np.ndarray:
    """Allowed eigenvalue error of a 2x2 closed form, per point.

    `rel` times the scale, plus the relative error `noise` of the matrix
    entries propagated through the discriminant's square root: ``noise S /
    max(r, sqrt(noise S))`` with ``S`` the squared scale and ``r`` half the
    eigenvalue gap (so only sqrt(noise)-conditioned at a double eigenvalue).
    """
    scale2 = np.maximum(1.0, np.maximum(np.abs(lam1), np.abs(lam2))) ** 2
    noise = noise * scale2
    r = 0.5 * np.abs(lam1 - lam2)
    return rel * np.sqrt(scale2) + noise / np.maximum(r, np.sqrt(noise))


def check_closed_form(m, real, imag, code) -> str:
    """Raise `BenchmarkError` unless `m` matches `numpy_closed_form`; return a note."""
    exists_ref = code != VERDICTS.index("absent")
    s_b = np.sin(m.alpha_branch.reshape(-1) - 0.5 * (m.alpha_sum.reshape(-1) - np.pi))
    near_edge = np.abs(s_b) <= 2 * TOL
    if np.any((m.exists.reshape(-1) != exists_ref) & ~near_edge):
        raise BenchmarkError("stability_map: existence differs from the closed form")
    both = m.exists.reshape(-1) & exists_ref
    cb = m.eigenvalues.reshape(2, -1)[:, both]
    ref = (real + 1j * imag)[:, both]
    err = np.max(np.abs(cb - ref), axis=0)
    allowed = eig_tolerance(ref[0], ref[1])
    if np.any(~(err <= allowed)):
        k = int(np.argmax(err / allowed))
        raise BenchmarkError(
            f"stability_map: eigenvalues differ from the closed form by {err[k]:.3g} "
            f"(allowed {allowed[k]:.3g}) at {ref[:, k]}"
        )
    threshold = np.abs(np.abs(ref[0].real) - m.tol) <= allowed
    differ = (m.verdict.reshape(-1)[both] != code[both]) & ~threshold
    if np.any(differ):
        raise BenchmarkError(f"stability_map: {int(differ.sum())} verdicts differ")
    rel = float(np.max(err / np.maximum(1.0, np.abs(ref).max(axis=0)))) if err.size else 0.0
    return f"max eigenvalue error {rel:.1e} (relative), verdicts identical"


def check_loop(m, idx: np.ndarray, loop: np.ndarray) -> str:
    """Raise `BenchmarkError` unless `m` matches the eigvals loop on points `idx`."""
    ok = m.exists.reshape(-1)[idx]
    cb = np.sort_complex(m.eigenvalues.reshape(2, -1)[:, idx[ok]].T)
    ref = np.sort_complex(loop[ok])
    err = np.max(np.abs(cb - ref), axis=1)
    allowed = eig_tolerance(ref[:, 0], ref[:, 1])
    if np.any(~(err <= allowed)):
        k = int(np.argmax(err / allowed))
        raise BenchmarkError(
            f"stability_map_loop: eigenvalues differ from eigvals by {err[k]:.3g} "
            f"(allowed {allowed[k]:.3g}) at {ref[k]}"
        )
    rel = float(np.max(err / np.maximum(1.0, np.abs(ref).max(axis=1)))) if err.size else 0.0
    return f"agree to {rel:.1e} relative on {int(ok.sum())} points with an equilibrium"


def _rate(points: int, seconds: float) -> str:
    return f"{points / seconds:.3g} points/s"


def suite(quick: bool, targets: Mapping[str, float], progress: bool) -> list[BenchResult]:
    """The stability-map benchmarks of `cbopt.bench.run_benchmarks`.

    Rows ``stability_map`` (against `numpy_closed_form`) and
    ``stability_map_loop`` (against `loop_eigvals`, scaled); see the module doc.
    """
    shape = GRID_QUICK if quick else GRID
    repeats = 3 if quick else 7
    s, a3 = grid(shape)
    n = s.size
    t0 = time.perf_counter()
    m = stability_map(s, a3, alpha_diff=ALPHA_DIFF)
    first = time.perf_counter() - t0
    how = "compiled" if m.compiled else "interpreted (no compiler)"
    how += f", {m.threads} thread{'s' if m.threads > 1 else ''}"
    agree = check_closed_form(m, *numpy_closed_form(s, a3))
    times = time_alternating(
        [lambda: stability_map(s, a3, alpha_diff=ALPHA_DIFF), lambda: numpy_closed_form(s, a3)],
        repeats,
    )
    cb_s = float(np.median(times[0]))
    note = (
        f"{_rate(n, cb_s)} ({how}) vs numpy {_rate(n, float(np.median(times[1])))}; {agree}; "
        f"first call {first:.2g} s (kernel build, compile or disk-cache load)"
    )
    name = "stability_map"
    rows = [
        summarise(
            name,
            "numpy closed form",
            n,
            times[0],
            times[1],
            targets.get(name, TARGETS[name]),
            note,
        )
    ]
    log_result(progress, rows[-1])
    k = min(n, LOOP_POINTS_QUICK if quick else LOOP_POINTS)
    idx = np.unique(np.linspace(0, n - 1, k).astype(np.int64))
    sub_s, sub_a3 = s[idx], a3[idx]
    agree = check_loop(m, idx, loop_eigvals(sub_s, sub_a3))
    times = time_alternating(
        [lambda: stability_map(s, a3, alpha_diff=ALPHA_DIFF), lambda: loop_eigvals(sub_s, sub_a3)],
        repeats,
    )
    scale = n / idx.size
    loop_s = float(np.median(times[1]))
    note = (
        f"loop timed on {idx.size} points spread over the grid, scaled linearly x{scale:.4g} "
        f"to n: {_rate(idx.size, loop_s)}; cbopt {_rate(n, float(np.median(times[0])))}; {agree}"
    )
    name = "stability_map_loop"
    rows.append(
        summarise(
            name,
            "Python loop of numpy.linalg.eigvals",
            n,
            times[0],
            [t * scale for t in times[1]],
            targets.get(name, TARGETS[name]),
            note,
        )
    )
    log_result(progress, rows[-1])
    return rows
