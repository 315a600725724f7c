"""Numpy twins of the symbolic shape and control functions.

Private module; the public API is `cbopt.models`, which re-exports every name.

The CasADi Functions of `cbopt.models.CBModel` evaluate one state at a time;
these functions compute the same quantities in numpy for many samples at once,
for post-processing trajectories and classifying outcomes. Both are built from
the one statement of the law in `cbopt._law` (here with its numpy ops).
Conventions (state layout, angles in (-pi, pi], similarity coordinates) are
those of `cbopt.models`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import _law as law
from ._law import NUMPY

if TYPE_CHECKING:  # annotation only: cbopt.models imports this module
    from ._structure import GraphStructure


def _arcs(states: np.ndarray, targets: np.ndarray) -> law.Arcs:
    return law.arcs(NUMPY, states[..., 0], states[..., 1], states[..., 2], targets)


def shape_numeric(states: np.ndarray, targets: np.ndarray):
    """Numeric twin of `CBModel.shape` for many samples at once (numpy).

    ``states`` has shape (..., n, 3); returns kappa, theta, rho of shape (..., n).
    Used to post-process trajectories, where evaluating the CasADi Function
    sample by sample would dominate the run time. Tests hold the two equal.
    """
    a = _arcs(states, targets)
    return np.arctan2(a.sin_kappa, a.cos_kappa), np.arctan2(a.sin_theta, a.cos_theta), a.rho


def shape_controls_numeric(states: np.ndarray, targets: np.ndarray, alpha, mu):
    """`shape_numeric` and the CB steering of the same states, together.

    Works with unit vectors (sines and cosines of kappa and theta from cross and
    dot products), so it needs only cos/sin of the headings and two arctan2 per
    arc.

    Returns
    -------
    kappa, theta, rho, u : ndarray, shape (..., n)
    """
    a = _arcs(states, targets)
    alpha, mu = np.asarray(alpha, dtype=float), np.asarray(mu, dtype=float)
    u = law.steering(
        a.sin_kappa, a.cos_kappa, a.sin_theta, a.inv_rho, np.cos(alpha), np.sin(alpha), mu
    )
    kappa, theta = np.arctan2(a.sin_kappa, a.cos_kappa), np.arctan2(a.sin_theta, a.cos_theta)
    return kappa, theta, a.rho, u


def controls_numeric(kappa, theta, rho, alpha, mu) -> np.ndarray:
    """Numeric twin of `CBModel.controls` from shape variables (paper eq. 6)."""
    kappa, alpha = np.asarray(kappa, dtype=float), np.asarray(alpha, dtype=float)
    return law.steering(
        np.sin(kappa),
        np.cos(kappa),
        np.sin(theta),
        1.0 / np.asarray(rho, dtype=float),
        np.cos(alpha),
        np.sin(alpha),
        np.asarray(mu, dtype=float),
    )


def _similarity_positions(w: np.ndarray, structure: GraphStructure) -> tuple[np.ndarray, ...]:
    """x and y (K, n) of every agent from the free similarity coordinates w (K, 2 nfree)."""
    st = structure
    wx, wy = np.zeros((w.shape[0], st.n)), np.zeros((w.shape[0], st.n))
    wx[:, [st.targets[r] for r in st.references]] = 1.0
    wx[:, st.free], wy[:, st.free] = w[:, 0::2], w[:, 1::2]
    return wx, wy


def similarity_lengths(w: np.ndarray, structure: GraphStructure) -> np.ndarray:
    """rho_tilde (K, n) of similarity states w (K, 2 nfree), without theta or velocities."""
    wx, wy = _similarity_positions(w, structure)
    dx, dy = law.arc_vectors(NUMPY, wx, wy, structure.targets)
    return np.hypot(dx, dy)


def similarity_features(w: np.ndarray, structure: GraphStructure, alpha: np.ndarray):
    """cos theta, sin theta, rho_tilde (each (K, n)) and the unit velocities (K, n).

    The same quantities as `similarity_shape_numeric`, with ``cos theta`` and
    ``sin theta`` as computed (no arctan): the velocities are complex numbers
    ``vx + 1j vy`` in the similarity frame.
    """
    wx, wy = _similarity_positions(w, structure)
    alpha = np.asarray(alpha, dtype=float)
    sin_t, cos_t, r, vx, vy = law.similarity_shape(
        NUMPY, wx, wy, np.cos(alpha), np.sin(alpha), structure.targets
    )
    return cos_t, sin_t, r, vx + 1j * vy


def similarity_shape_numeric(w: np.ndarray, structure: GraphStructure, alpha: np.ndarray):
    """Numeric twin of `CBModel.similarity_shape` for many samples (numpy).

    ``w`` has shape (K, 2 nfree) (each row a column-major vec of the 2 x nfree
    array). Returns theta (K, n), rho_tilde (K, n) and the unit velocities as
    complex numbers (K, n), all in the similarity frame.
    """
    cos_t, sin_t, r, v = similarity_features(w, structure, alpha)
    return np.arctan2(sin_t, cos_t), r, v
