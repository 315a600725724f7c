"""`branch_sweep_shapes` against `circling` / `pure_shape` called point by point."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from cbopt import cb_system
from cbopt.continuation import equilibrium_at
from cbopt.equilibria import ANGLE_TOL, branch_sweep_shapes

TWO_TIER = "1>2,2>3,3>1,4>1,5>2,6>4"
CIRCLING = [math.pi / 3, math.pi / 4, 5 * math.pi / 12, 0.4, -0.3, 2.0]

angles = st.floats(-3.5, 3.5, allow_nan=False)


def _check(system, label, alphas, kind, k):
    ok, theta, rho, alpha = branch_sweep_shapes(system, label, np.asarray(alphas), kind, k)
    for i, a in enumerate(alphas):
        e = equilibrium_at(system, label, a, kind, k)
        assert bool(ok[i]) == e.exists, (a, e.reason)
        assert tuple(alpha[i]) == e.system.alpha
        if e.exists:
            np.testing.assert_allclose(theta[i], e.theta, rtol=0, atol=1e-15)
            np.testing.assert_allclose(rho[i], e.rho_tilde, rtol=1e-15, atol=0)


@settings(max_examples=40, deadline=None)
@given(alphas=st.lists(angles, min_size=1, max_size=6), label=st.sampled_from([4, 5, 6]))
def test_circling_shapes_equal_circling_at_each_point(alphas, label):
    _check(cb_system(TWO_TIER, CIRCLING), label, alphas, "circling", None)


@settings(max_examples=40, deadline=None)
@given(
    alphas=st.lists(angles, min_size=1, max_size=6),
    label=st.sampled_from([4, 5, 6]),
    k=st.integers(0, 2),
    cycle=st.tuples(angles, angles, angles),
)
def test_pure_shape_shapes_equal_pure_shape_at_each_point(alphas, label, k, cycle):
    system = cb_system(TWO_TIER, [*cycle, 0.4, -0.3, 2.0])
    _check(system, label, alphas, "pure_shape", k)


def test_the_boundaries_and_the_other_agents_decide_like_the_equilibria():
    system = cb_system(TWO_TIER, CIRCLING)
    tau = 0.0
    # on the degeneracy tolerance, either side, and on the other branch of the sine
    edge = [tau, tau + ANGLE_TOL, tau + 2 * ANGLE_TOL, tau - 2 * ANGLE_TOL, math.pi, -math.pi]
    _check(system, 4, edge, "circling", None)
    # another branch agent with the wrong sign makes every point absent
    bad = system.with_alpha({5: -2.0})
    assert not branch_sweep_shapes(bad, 4, np.linspace(-3, 3, 7), "circling")[0].any()
    _check(bad, 4, list(np.linspace(-3, 3, 7)), "circling", None)
    # a cycle whose alphas do not sum to k pi has no circling point at all
    off = system.with_alpha({1: 1.0})
    _check(off, 6, list(np.linspace(-3, 3, 7)), "circling", None)


def test_a_cycle_agent_is_refused():
    with pytest.raises(ValueError, match="on the cycle"):
        branch_sweep_shapes(cb_system(TWO_TIER, CIRCLING), 2, np.array([0.1]), "circling")
