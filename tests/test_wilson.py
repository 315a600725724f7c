"""95 % Wilson intervals on Monte-Carlo fractions: `cbopt.stats`, study status and reports.

Checks: the interval against a hand computation of the Wilson formula (z typed
in), textbook values at 0 and n, the exact coverage of the interval under the
binomial law, and the counts a tiny study reports against the closed form of its
cases (circling exists iff sin(alpha_3) > 0 and is stable iff cos(alpha_3) > 0).
"""

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from cbopt.cli import main
from cbopt.errors import ParameterError
from cbopt.stats import fraction, wilson_interval

Z95 = 1.959963984540054  # the standard normal 97.5 % quantile


def hand_wilson(k, n, z=Z95):
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


@pytest.mark.parametrize(("k", "n"), [(178, 200), (1, 3), (50, 100), (7, 1000), (999, 1000)])
def test_against_a_hand_computation(k, n):
    assert wilson_interval(k, n) == pytest.approx(hand_wilson(k, n), abs=1e-12)


def test_textbook_values_at_the_ends():
    # 0 of 10: [0, z^2 / (n + z^2)] = [0, 0.2775]; 10 of 10 the mirror image
    assert wilson_interval(0, 10) == (0.0, pytest.approx(Z95**2 / (10 + Z95**2)))
    assert wilson_interval(10, 10) == (pytest.approx(10 / (10 + Z95**2)), 1.0)
    lo, hi = wilson_interval(5, 10, confidence=0.9)
    assert hand_wilson(5, 10, z=1.6448536269514722) == pytest.approx((lo, hi))


@settings(max_examples=200, deadline=None, database=None)
@given(st.integers(1, 5000).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_interval_contains_the_fraction_and_mirrors(kn):
    k, n = kn
    lo, hi = wilson_interval(k, n)
    assert 0.0 <= lo <= k / n <= hi <= 1.0
    lo2, hi2 = wilson_interval(n - k, n)
    assert lo2 == pytest.approx(1 - hi, abs=1e-12) and hi2 == pytest.approx(1 - lo, abs=1e-12)


@pytest.mark.parametrize(("p", "n"), [(0.3, 50), (0.89, 200), (0.05, 400)])
def test_exact_binomial_coverage_is_near_95_percent(p, n):
    k = np.arange(n + 1)
    log_pmf = (
        np.array([math.lgamma(n + 1) - math.lgamma(i + 1) - math.lgamma(n - i + 1) for i in k])
        + k * math.log(p)
        + (n - k) * math.log(1 - p)
    )
    covered = np.array([lo <= p <= hi for lo, hi in (wilson_interval(int(i), n) for i in k)])
    coverage = float(np.exp(log_pmf)[covered].sum())
    assert 0.92 <= coverage <= 0.975


def test_bad_counts_are_refused():
    for k, n in ((3, 2), (-1, 5), (0, 0), (1.5, 3)):
        with pytest.raises(ParameterError):
            wilson_interval(k, n)
    with pytest.raises(ParameterError):
        wilson_interval(1, 2, confidence=1.0)
    assert fraction(178, 200).as_dict()["wilson_95"] == list(wilson_interval(178, 200))


STUDY = """
name = "wilson"
[parts.stab]
task = "stability"
metrics = ["circling.verdict"]
plots = [{ kind = "histogram", metric = "circling.verdict" }]
[parts.stab.fixed]
graph = "1>2,2>1,3>1"
alpha = { 1 = 1.6, 2 = "pi - 1.6" }
[parts.stab.sweep.grid]
alpha.3 = "linspace(-pi, pi, 17)"
"""


def test_study_status_and_report_carry_the_intervals(tmp_path, capsys):
    path = tmp_path / "wilson.toml"
    path.write_text(STUDY)
    args = [str(path), "--results", str(tmp_path / "r")]
    assert main(["study", "run", *args, "--executor", "serial", "--json"]) == 0
    capsys.readouterr()
    assert main(["study", "status", *args, "--json"]) == 0
    outcomes = json.loads(capsys.readouterr().out)["parts"][0]["outcomes"]["circling.verdict"]
    a3 = np.linspace(-math.pi, math.pi, 17)
    exists = np.sin(a3) > 1e-9  # circling: every sin(alpha_i) of one sign
    expect = {
        "absent": int(np.sum(~exists)),
        "stable": int(np.sum(exists & (np.cos(a3) > 1e-8))),
        "unstable": int(np.sum(exists & (np.cos(a3) < -1e-8))),
        "marginal": int(np.sum(exists & (np.abs(np.cos(a3)) <= 1e-8))),
    }
    assert {v: f["count"] for v, f in outcomes.items()} == {k: c for k, c in expect.items() if c}
    for f in outcomes.values():
        assert f["n"] == 17 and f["fraction"] == f["count"] / 17
        assert f["wilson_95"] == pytest.approx(
            [0.0 if f["count"] == 0 else hand_wilson(f["count"], 17)[0],
             1.0 if f["count"] == 17 else hand_wilson(f["count"], 17)[1]], abs=1e-12
        )  # fmt: skip
    report = (tmp_path / "r" / "wilson" / "report.md").read_text()
    lo, hi = hand_wilson(expect["absent"], 17)
    assert (
        f"| absent | {expect['absent']} | {expect['absent'] / 17:.1%} | {lo:.1%} - {hi:.1%} |"
        in report
    )
    assert Image.open(tmp_path / "r" / "wilson" / "figures" / "stab_histogram.png").size[0] > 100
    assert main(["study", "status", *args]) == 0
    assert "circling.verdict: absent" in capsys.readouterr().out
