"""Phase-portrait data of eq. halfPiDynamics (`cbopt.periodic`).

Private module: import `phase_portrait` from `cbopt.periodic`, whose docstring holds
the conventions. `phase_portrait` gathers the vector field, E, nullclines, separatrix,
centre and a set of orbits for paper Figs 3 and 4 (drawn by `cbopt.plotting`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..errors import ParameterError
from ..graph import Label
from ..system import CBSystem
from ._dynamics import BranchSetup, branch_dynamics_2d, branch_setup, centre, conserved_quantity
from ._orbits import orbit_through


def _default_starts(st: BranchSetup, k: int, rho_range: tuple[float, float]):
    """k starting points on the fixed line theta = sign pi/2 (levels of E)."""
    line, sigma = st.sign * math.pi / 2, st.sigma
    if sigma > 0:
        e_c = 1.0 / sigma
        n_rot = k // 2
        n_lib = k - n_rot
        lib = [e_c * (i + 1) / (n_lib + 1) for i in range(n_lib)]
        rot = [-0.5 * e_c * (i + 1) for i in range(n_rot)]
        rhos = [(1 - math.sqrt(1 - sigma * e)) / sigma for e in lib]
        rhos += [(1 + math.sqrt(1 - sigma * e)) / sigma for e in rot]
    else:
        lo, hi = rho_range
        rhos = [lo + (hi - lo) * (i + 1) / (k + 1) for i in range(k)]
    return [(line, r) for r in rhos]


def phase_portrait(
    system: CBSystem,
    label: Label,
    theta_range: tuple[float, float] = (-math.pi, math.pi),
    rho_range: tuple[float, float] = (0.05, 3.0),
    n: int = 25,
    orbits: int | Sequence[tuple[float, float]] = 5,
    samples: int = 401,
) -> dict:
    """Data for the phase portrait of eq. halfPiDynamics (paper Figs 3 and 4).

    Parameters
    ----------
    system : CBSystem
        The system; agent `label`'s cycle must be circling.
    label : Label
        A branch agent with ``alpha = +-pi/2``.
    theta_range : (float, float)
        Theta axis limits (radians).
    rho_range : (float, float)
        rho_tilde axis limits (> 0).
    n : int
        Grid points per axis for the vector field.
    orbits : int or sequence of (theta0, rho_tilde0)
        Starting points of the orbits to integrate, or how many to place on the line
        ``theta = sign pi/2`` (levels of E: librations and rotations when a centre
        exists, otherwise rotations spread over `rho_range`).
    samples : int
        Samples per orbit.

    Returns
    -------
    dict
        ``theta`` (n,), ``rho_tilde`` (n,): the axes; ``dtheta``, ``drho``,
        ``energy`` (n, n): the vector field (tau) and E on the grid, indexed
        ``[rho, theta]`` (meshgrid order); ``nullclines``: ``theta_dot_zero`` as
        ``{"theta", "rho_tilde"}`` (``rho_tilde = (1 + sign sin theta)/(2 sign sin
        alpha_ref)``, nan where not positive; paper Fig 4) and ``rho_dot_zero``
        (the theta values ``+-pi/2`` in range); ``separatrix``: the E = 0 curve
        ``{"theta", "rho_tilde"}`` or None; ``centre``: `Centre` or None;
        ``orbits``: tuple of `Orbit`; and ``alpha_ref``, ``sign``, ``label``.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, math.pi / 2])
    >>> pp = phase_portrait(s, 3, n=5, orbits=1)
    >>> pp["dtheta"].shape, pp["orbits"][0].kind
    ((5, 5), 'libration')
    """
    st = branch_setup(system, label)
    if n < 2 or not (0 < rho_range[0] < rho_range[1]) or not theta_range[0] < theta_range[1]:
        raise ParameterError("need n >= 2, 0 < rho_min < rho_max and theta_min < theta_max")
    th = np.linspace(*theta_range, n)
    rt = np.linspace(*rho_range, n)
    tt, rr = np.meshgrid(th, rt)
    f = branch_dynamics_2d(system, label).map(tt.size)
    zdot = np.asarray(f(np.vstack([tt.ravel(), rr.ravel()])))
    s = st.sign
    dense = np.linspace(*theta_range, 721)
    null = (1 + s * np.sin(dense)) / (2 * st.sigma)
    null = np.where(null > 0, null, np.nan)
    sep = None
    if st.sigma > 0:
        sep = {"theta": dense, "rho_tilde": (1 + s * np.sin(dense)) / st.sigma}
    lines = [x for x in (-math.pi / 2, math.pi / 2) if theta_range[0] <= x <= theta_range[1]]
    starts = _default_starts(st, orbits, rho_range) if isinstance(orbits, int) else orbits
    return {
        "label": label,
        "alpha_ref": st.alpha_ref,
        "sign": st.sign,
        "theta": th,
        "rho_tilde": rt,
        "dtheta": zdot[0].reshape(tt.shape),
        "drho": zdot[1].reshape(tt.shape),
        "energy": conserved_quantity(tt, rr, st.alpha_ref, st.sign),
        "nullclines": {
            "theta_dot_zero": {"theta": dense, "rho_tilde": null},
            "rho_dot_zero": tuple(lines),
        },
        "separatrix": sep,
        "centre": centre(st.alpha_ref, st.sign),
        "orbits": tuple(orbit_through(system, label, a, r, samples=samples) for a, r in starts),
    }
