"""`cbopt periodic` (paper Figs 3, 4) and `cbopt locus` (root locus in alpha)."""

import json
import math

import pytest
from PIL import Image

from cbopt.cli import main


def run_json(capsys, argv):
    assert main([*argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_periodic_centre_and_orbit_match_the_closed_forms(capsys):
    out = run_json(capsys, ["periodic", "--theta0", "pi/2+0.01"])
    a1 = math.pi / 3
    c = out["centre"]
    assert c["theta"] == pytest.approx(math.pi / 2)
    assert c["rho_tilde"] == pytest.approx(1 / math.sin(a1))
    # eigenvalues +-j sqrt(2) |sin alpha_1| (the paper omits the absolute value)
    assert sorted(v[1] for v in c["eigenvalues_tau"]) == pytest.approx(
        [-math.sqrt(2) * math.sin(a1), math.sqrt(2) * math.sin(a1)]
    )
    orbit = out["orbit"]
    assert orbit["kind"] == "libration"
    # near the centre the period is the small-amplitude one, 2 pi / (sqrt 2 sin a1)
    assert orbit["period_tau"] == pytest.approx(
        2 * math.pi / (math.sqrt(2) * math.sin(a1)), rel=1e-3
    )
    rho0 = 1 / math.sin(a1)
    theta0 = math.pi / 2 + 0.01
    energy = rho0 * (1 + math.sin(theta0)) - rho0**2 * math.sin(a1)
    assert orbit["energy"] == pytest.approx(energy, rel=1e-12)
    assert orbit["energy_drift"] < 1e-8


def test_periodic_negative_alpha1_has_only_rotations(capsys):
    out = run_json(capsys, ["periodic", "--alpha=-pi/3,-2*pi/3,pi/2", "--rho0", "1.0"])
    assert out["centre"] is None
    assert out["orbit"]["kind"] == "rotation"


def test_periodic_paper_figures(tmp_path, capsys):
    out = run_json(capsys, ["periodic", "--figures", str(tmp_path)])
    names = sorted(p.split("/")[-1] for p in out["files"])
    assert names == ["fig3a.png", "fig3b.png", "fig4.png"]
    for name in names:
        with Image.open(tmp_path / name) as im:
            assert im.format == "PNG" and im.size[0] > 500


def test_periodic_rejects_a_branch_without_half_pi(capsys):
    assert main(["periodic", "--alpha", "pi/3,2*pi/3,0.4"]) == 2
    assert "pi/2" in capsys.readouterr().err


def test_locus_finds_cos_alpha_zero_on_a_circling_cycle(tmp_path, capsys):
    png = tmp_path / "locus.png"
    out = run_json(
        capsys,
        [
            "locus",
            "--graph",
            "1>2,2>3,3>1,4>1",
            "--alpha",
            "pi/3,pi/4,5*pi/12,pi/6",
            "--agent",
            "4",
            "--range",
            "0.05,3.1",
            "--points",
            "60",
            "--plot",
            str(png),
        ],
    )
    events = [e for e in out["locus"]["events"] if e["kind"] == "stability_change"]
    # general branch block: a branch on a circling cycle is stable iff cos(alpha_b) > 0
    assert [e["alpha"] for e in events] == pytest.approx([math.pi / 2], abs=1e-8)
    assert png.exists()


def test_locus_bad_range_is_exit_2(capsys):
    argv = ["locus", "--graph", "1>2,2>1,3>1", "--alpha", "1,2,0.3", "--agent", "3"]
    assert main([*argv, "--range", "1"]) == 2
    assert main([*argv, "--range", "2,1"]) == 2
    assert main([*argv, "--kind", "pure_shape"]) == 2
