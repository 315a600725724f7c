"""The demo result and the Prop 4.1 map speak the result vocabulary."""

from __future__ import annotations

import numpy as np
import pytest

from cbopt.demo import FIG2, DemoResult
from cbopt.stability_map import stability_map


def test_stability_map_counts_are_read_only_and_sum_to_the_grid():
    smap = stability_map(np.linspace(0.2, 3.0, 7)[None, :], np.linspace(-3.0, 3.0, 9)[:, None])
    assert sum(smap.counts.values()) == 7 * 9
    with pytest.raises(TypeError):
        smap.counts["stable"] = 0


class _Outcome:
    def __init__(self, kind):
        self.kind, self.message, self.stats = kind, f"looks {kind}", {"x": 1.0}


@pytest.mark.parametrize("kind", ["circling", "rectilinear"])
def test_demo_result_succeeds_only_on_the_expected_outcome(kind):
    scenario = next(s for s in FIG2 if s.expected == "circling")
    result = DemoResult(scenario, 0, None, _Outcome(kind))
    assert result.success == (kind == "circling")
    assert result.stats == {"x": 1.0}
    if result.success:
        assert result.message == "looks circling"
    else:
        assert result.message.startswith("expected circling, got rectilinear")


def test_run_summary_speaks_the_vocabulary(tmp_path):
    from cbopt.study import load_study, run_study

    study = tmp_path / "s.toml"
    study.write_text(
        'name = "s"\ntask = "equilibria"\n[fixed]\ngraph = "1>2,2>1"\n'
        "[sweep.grid]\nalpha = [[1.0, 2.0], [1.2, 2.2]]\n"
    )
    summary = run_study(load_study(study), results=tmp_path, executor="serial", progress=False)
    assert summary.success and summary.message.startswith(f"{summary.planned}/")
    assert summary.stats["done"] == summary.done
    with pytest.raises(TypeError):
        summary.stats["done"] = 0


def test_alpha_locus_arrays_are_read_only():
    from cbopt import cb_system
    from cbopt.continuation import sweep_alpha

    locus = sweep_alpha(
        cb_system("1>2,2>3,3>1,4>1", [1.0, 0.8, 1.3, 0.5]), 4, np.linspace(0.1, 1, 5)
    )
    assert not locus.max_real.flags.writeable and not locus.alphas.flags.writeable
