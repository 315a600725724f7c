"""Data, settings and generators shared by the equilibrium and stability tests.

The test modules import them as ``from _helpers import ...`` (pytest puts the
``tests`` folder on the import path).
"""

import math

import numpy as np
from hypothesis import HealthCheck, assume, settings
from hypothesis import strategies as st

from cbopt import cb_system, random_graph

PI = math.pi
FIG2_GRAPH = "1>2,2>3,3>1,4>1"
FIG2 = {
    "a": (PI / 3, 4 * PI / 3, PI / 3, PI / 6),
    "b": (PI / 3, PI / 4, 5 * PI / 12, PI / 6),
    "c": (2 * PI / 3, 2 * PI / 3, 2 * PI / 3, 2 * PI / 5),
    "d": (PI / 3, 7 * PI / 12, PI / 12, PI / 2),
}
DELTA = 0.2  # keeps every sin(alpha - tau) at least sin(0.2): rho_tilde in [0.2, 5]


def hypothesis_settings(max_examples: int) -> settings:
    """Hypothesis settings of these tests: no deadline, no example database."""
    return settings(
        max_examples=max_examples,
        deadline=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
        database=None,  # tests write only to tmp_path
    )


def angle_diff(a, b):
    """a - b wrapped to (-pi, pi] (numpy only, not cbopt.angles)."""
    return np.angle(np.exp(1j * (np.asarray(a, dtype=float) - np.asarray(b, dtype=float))))


@st.composite
def pure_shape_systems(draw, circling_only: bool = False, min_branches: int = 0):
    """A random graph (chains up to tier 3) with alphas built so an equilibrium exists.

    Choose tau and u_i in (DELTA, pi - DELTA), alpha_i = tau + s u_i (+ 2 pi shifts):
    then every sin(alpha_i - tau) = s sin(u_i) has the sign s. The last cycle u is
    u_m = K pi - sum_{i<m} u_i with K = ceil(sum/pi), so sum_cycle alpha = m tau + s K pi
    (+ 2 pi J from the shifts), hence tau_k = tau (mod pi) for k = s K + 2 J (mod m):
    the equilibrium with this tau exists. The graph has at least `min_branches`
    branch agents; ``circling_only`` fixes tau = 0.
    Returns (system, tau, sign, K).
    """
    m = draw(st.integers(2, 4))
    n = m + draw(st.integers(min_branches, 4))
    seed = draw(st.integers(0, 2**32 - 1))
    graph = random_graph(n, m, np.random.default_rng(seed), max_tier=3)
    u = draw(st.lists(st.floats(DELTA, PI - DELTA), min_size=n, max_size=n))
    head = sum(u[: m - 1])
    big_k = max(1, math.ceil(head / PI))
    u[m - 1] = big_k * PI - head
    assume(DELTA <= u[m - 1] <= PI - DELTA)
    sign = draw(st.sampled_from([1.0, -1.0]))
    tau = 0.0 if circling_only else draw(st.floats(-PI / 2, PI / 2))
    shifts = draw(st.lists(st.integers(-1, 1), min_size=n, max_size=n))
    alpha = [tau + sign * ui + 2 * PI * s for ui, s in zip(u, shifts, strict=True)]
    return cb_system(graph, alpha), tau, sign, big_k
