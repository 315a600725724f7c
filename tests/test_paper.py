"""The paper reproduction: every claim is recomputed; the report links existing figures."""

import re

import pytest

from cbopt.paper import all_claims, claim_fig2c_bad_branch, claim_pitfall, write_paper_report

NEW_FINDINGS = {"fig2c-bad-branch", "pitfall-example", "collinear-rectilinear"}  # beyond the paper


@pytest.fixture(scope="module")
def claims():
    return all_claims(quick=True)


def test_every_corrected_statement_holds(claims):
    assert NEW_FINDINGS <= {c.key for c in claims}
    assert [c.key for c in claims if not c.holds] == []


def test_new_findings_are_backed_by_numbers():
    bad = claim_fig2c_bad_branch()
    # rho_41 ~ t^-p with p = tan(pi/5) omega / lambda' (an independent asymptotic estimate)
    assert bad.holds and bad.numbers["confirmed_by_fit"] and bad.numbers["no_equilibrium"]
    assert abs(bad.numbers["slope"] - bad.numbers["predicted"]) < 5e-3
    pit = claim_pitfall()
    assert pit.holds
    assert pit.numbers["1>2,2>1,3>1"] == {
        "physical": "-0.4329 +- 0.5332j",
        "unconstrained": "0.8014 +- 0.5489j",
    }
    assert pit.numbers["1>2,2>3,3>1"]["physical"] == "-1.7262, -0.3469"


def test_report_links_only_files_that_exist(tmp_path, claims):
    path = write_paper_report(tmp_path, claims)
    text = path.read_text()
    for c in claims:
        assert f"## {c.key}" in text
    for name in re.findall(r"!\[[^]]*\]\(([^)]+)\)", text):
        assert (tmp_path / name).exists(), name
    for name in ("fig2.png", "fig2a.png", "fig3a.png", "fig3b.png", "fig4.png"):
        assert (tmp_path / name).stat().st_size > 10_000
