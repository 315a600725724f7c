"""`run_scenarios`: the Fig 2 runs classified together give each run's own outcome."""

from __future__ import annotations

import numpy as np

from cbopt.demo import FIG2, run_scenario, run_scenarios


def test_run_scenarios_match_run_scenario():
    runs = [(sc, seed) for sc in FIG2 for seed in (0, 1)]
    together = run_scenarios(runs, t_final=60.0)
    alone = [run_scenario(sc, seed=seed, t_final=60.0) for sc, seed in runs]
    assert [r.outcome.kind for r in together] == [r.outcome.kind for r in alone]
    for a, b in zip(together, alone, strict=True):
        assert (a.scenario, a.seed) == (b.scenario, b.seed)
        # the engines differ (heyoka when installed), the runs agree to tolerance
        np.testing.assert_allclose(a.trajectory.states, b.trajectory.states, atol=1e-4)
