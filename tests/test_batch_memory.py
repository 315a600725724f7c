"""simulate_batch refuses, before any work, a batch whose states cannot fit in memory."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt import _limits as limits
from cbopt import cb_system
from cbopt.batch import batch_bytes, simulate_batch
from cbopt.errors import TooLargeError


def test_batch_estimate_covers_the_states_it_returns():
    cases, samples, n = 300, 51, 4
    assert batch_bytes(cases, samples, n, 250) >= cases * samples * n * 3 * 8


def test_a_batch_beyond_the_budget_is_refused_up_front(monkeypatch):
    monkeypatch.setattr(limits, "memory_budget", lambda: 2**16)
    s = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    x0 = np.array([[0, 0, 0, 2, 0, 1.0]] * 50)
    with pytest.raises(TooLargeError, match="50 cases of 1001 samples of 2 agents"):
        simulate_batch(s, x0, np.linspace(0, 5, 1001))
