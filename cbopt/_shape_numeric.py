"""Numpy twins of the symbolic shape and control functions.

Private module; the public API is `cbopt.models`, which re-exports every name.

The CasADi Functions of `cbopt.models.CBModel` evaluate one state at a time;
these functions compute the same quantities in numpy for many samples at once,
for post-processing trajectories and classifying outcomes. Conventions (state
layout, angles in (-pi, pi], similarity coordinates) are those of `cbopt.models`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # annotation only: cbopt.models imports this module
    from .models import GraphStructure


def shape_numeric(states: np.ndarray, targets: np.ndarray):
    """Numeric twin of `CBModel.shape` for many samples at once (numpy).

    ``states`` has shape (..., n, 3); returns kappa, theta, rho of shape (..., n).
    Used to post-process trajectories, where evaluating the CasADi Function
    sample by sample would dominate the run time. Tests hold the two equal.
    """
    pos, phi = states[..., :2], states[..., 2]
    d = pos[..., targets, :] - pos
    los = np.arctan2(d[..., 1], d[..., 0])
    kappa = _wrap_np(los - phi)
    theta = _wrap_np(los + np.pi - phi[..., targets])
    return kappa, theta, np.hypot(d[..., 0], d[..., 1])


def shape_controls_numeric(states: np.ndarray, targets: np.ndarray, alpha, mu):
    """`shape_numeric` and `controls_numeric` together, with 4 angles per arc.

    Works with unit vectors (sines and cosines of kappa and theta from cross and
    dot products), so it needs only cos/sin of the headings and two arctan2 per
    arc: ~2.5x faster than the two functions, and equal to them to rounding.

    Returns
    -------
    kappa, theta, rho, u : ndarray, shape (..., n)
    """
    px, py, phi = states[..., 0], states[..., 1], states[..., 2]
    dx, dy = px[..., targets] - px, py[..., targets] - py
    rho = np.hypot(dx, dy)
    ex, ey = dx / rho, dy / rho
    hx, hy = np.cos(phi), np.sin(phi)
    hxt, hyt = hx[..., targets], hy[..., targets]
    sk, ck = hx * ey - hy * ex, hx * ex + hy * ey
    st, ct = hyt * ex - hxt * ey, -(hxt * ex + hyt * ey)
    alpha, mu = np.asarray(alpha, dtype=float), np.asarray(mu, dtype=float)
    u = mu * (sk * np.cos(alpha) - ck * np.sin(alpha)) + (sk + st) / rho
    return np.arctan2(sk, ck), np.arctan2(st, ct), rho, u


def controls_numeric(kappa, theta, rho, alpha, mu) -> np.ndarray:
    """Numeric twin of `CBModel.controls` from shape variables (paper eq. 6)."""
    return mu * np.sin(kappa - alpha) + (np.sin(kappa) + np.sin(theta)) / rho


def _similarity_arcs(w: np.ndarray, structure: GraphStructure) -> np.ndarray:
    """Arc vectors ``z_target - z`` (K, n), complex, of similarity states w (K, 2 nfree)."""
    st = structure
    big = np.zeros((w.shape[0], st.n), dtype=complex)
    big[:, [st.targets[r] for r in st.references]] = 1.0
    big[:, st.free] = w[:, 0::2] + 1j * w[:, 1::2]
    return big[:, list(st.targets)] - big


def similarity_lengths(w: np.ndarray, structure: GraphStructure) -> np.ndarray:
    """rho_tilde (K, n) of similarity states w (K, 2 nfree), without theta or velocities."""
    return np.abs(_similarity_arcs(w, structure))


def similarity_features(w: np.ndarray, structure: GraphStructure, alpha: np.ndarray):
    """cos theta, sin theta, rho_tilde (each (K, n)) and the unit velocities (K, n).

    The same quantities as `similarity_shape_numeric` with ``cos theta`` and
    ``sin theta`` taken directly from the complex ratio whose angle is theta
    (no arctan, cos or sin: equal to rounding).
    """
    z, r, v = _theta_ratio(w, structure, alpha)
    z /= np.abs(z)
    return z.real, z.imag, r, v


def similarity_shape_numeric(w: np.ndarray, structure: GraphStructure, alpha: np.ndarray):
    """Numeric twin of `CBModel.similarity_shape` for many samples (numpy).

    ``w`` has shape (K, 2 nfree) (each row a column-major vec of the 2 x nfree
    array). Returns theta (K, n), rho_tilde (K, n) and the unit velocities as
    complex numbers (K, n), all in the similarity frame.
    """
    z, r, v = _theta_ratio(w, structure, alpha)
    return np.angle(z), r, v


def _theta_ratio(w: np.ndarray, structure: GraphStructure, alpha: np.ndarray):
    """The complex ratio whose angle is theta, rho_tilde and the unit velocities (K, n)."""
    d = _similarity_arcs(w, structure)
    r = np.abs(d)
    v = np.exp(-1j * np.asarray(alpha)) * d / r
    return -d / v[:, list(structure.targets)], r, v


def _wrap_np(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))
