"""Numbers the documentation's theory pages state that no other test checks.

``docs/theory/numerics.md`` (the unconstrained-closure pitfall on two graphs) and
``docs/theory/stability.md`` (the collinear transverse formula fails beyond 3-cycles).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from cbopt import cb_system, model_for
from cbopt.equilibria import equilibria, rectilinear
from cbopt.stability import stability

PITFALL = (-0.4631, 1.6642, -0.8383)


def _close(values, expected, tol=1e-4):
    """Same multiset of complex numbers to `tol` (the printed digits)."""
    left = list(np.asarray(values, dtype=complex))
    if len(left) != len(expected):
        return False
    for v in expected:
        k = int(np.argmin(np.abs(np.asarray(left) - v)))
        if abs(left.pop(k) - v) > tol:
            return False
    return True


@pytest.mark.parametrize(
    ("graph", "tau", "physical", "spurious"),
    [
        ("1>2,2>1,3>1", -0.9702, [-0.4329 + 0.5332j, -0.4329 - 0.5332j], 0.8014 + 0.5489j),
        ("1>2,2>3,3>1", -0.9263, [-0.3469, -1.7262], 0.7143 + 0.5369j),
    ],
)
def test_pitfall_spectra_on_both_graphs(graph, tau, physical, spurious):
    system = cb_system(graph, PITFALL)
    found = [e for e in equilibria(system) if e.exists]
    assert [(e.kind, e.k) for e in found] == [("pure_shape", 1)]
    eq = found[0]
    assert eq.tau == pytest.approx(tau, abs=5e-5)
    rep = stability(eq)
    assert rep.verdict == "stable"
    assert _close(rep.eigenvalues_tau, physical)
    jac = model_for(system.graph).pure_shape_jacobian(eq.theta, eq.rho_tilde, system.alpha)[0]
    unconstrained = np.linalg.eigvals(np.asarray(jac))
    # the physical spectrum is in the unconstrained one, plus unstable spurious modes
    for ev in physical:
        assert np.min(np.abs(unconstrained - ev)) < 1e-4
    expected_extra = [spurious, spurious.conjugate(), spurious.real, 0.0]
    rest = [v for v in unconstrained if np.min(np.abs(np.asarray(physical) - v)) > 1e-4]
    assert _close(rest, expected_extra)


@pytest.mark.parametrize(
    ("alpha", "eigenvalue"),
    [
        ((0.4, 0.4 + math.pi, 0.4, 0.4 + math.pi), 1.30258),
        ((0.3, 0.3, 0.3 + math.pi, 0.3, 0.3 + math.pi), 0.87672),
    ],
)
def test_collinear_formula_is_for_three_cycles_only(alpha, eigenvalue):
    m = len(alpha)
    system = cb_system(",".join(f"{i}>{i % m + 1}" for i in range(1, m + 1)), alpha)
    eq = rectilinear(system)
    assert eq.exists and eq.details["collinear"]
    rep = stability(eq)
    formula = -np.sum(np.cos(alpha) / np.asarray(eq.rho_tilde))
    largest = max(rep.cycle_eigenvalues_tau, key=lambda v: v.real)
    assert largest.real == pytest.approx(eigenvalue, abs=1e-5)
    assert rep.verdict == "unstable" and formula < largest.real - 0.5
