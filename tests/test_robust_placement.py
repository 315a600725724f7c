"""Robust placement: worst-case margins checked on fine grids, turn rates on the circle."""

import json
import math

import numpy as np
import pytest

from cbopt import cb_system
from cbopt.cli import main
from cbopt.equilibria import circling
from cbopt.errors import ParameterError
from cbopt.models import model_for
from cbopt.placement import place_agent
from cbopt.placement.robust import place_robust, steady_turn_rate
from cbopt.stability import stability

ALPHA = [math.pi / 3, math.pi / 4, 5 * math.pi / 12]
CCW = cb_system("1>2,2>3,3>1", ALPHA)
CW = cb_system("1>2,2>3,3>1", [-a for a in ALPHA])
SYS = ["--graph", "1>2,2>3,3>1", "--alpha", "pi/3,pi/4,5*pi/12"]
DEG = math.pi / 180


def grid_margin(alpha, alpha_ref):
    """Margin from the eigenvalues of the branch block (trace, det closed forms), per alpha."""
    alpha = np.atleast_1d(alpha)
    trace = -np.sin(alpha_ref) * np.cos(alpha) / np.sin(alpha)
    companion = np.zeros((alpha.size, 2, 2))
    companion[:, 0, 1] = 1.0
    companion[:, 1, 0] = -2 * np.sin(alpha_ref) ** 2  # -det
    companion[:, 1, 1] = trace
    return -np.linalg.eigvals(companion).real.max(axis=1)


def model_margin(system, label, parent, alpha):
    """Margin of the new agent's own block from cbopt's exact model Jacobian."""
    report = stability(circling(system.with_agent(label, parent, alpha)))
    return -max(report.agents[label].eigenvalues_tau.real)


def worst_on_grid(alpha, d, alpha_ref, points=2001):
    return grid_margin(alpha + d * np.linspace(-1, 1, points), alpha_ref).min()


CASES = [  # system, lag, D, lag tolerance
    (CCW, 200 * DEG, 5 * DEG, 0.0),
    (CCW, 200 * DEG, 5 * DEG, 20 * DEG),
    (CCW, 260 * DEG, 5 * DEG, 0.0),
    (CCW, 120 * DEG, 12 * DEG, 30 * DEG),
    (CW, 200 * DEG, 8 * DEG, 10 * DEG),
]


@pytest.mark.parametrize(("system", "lag", "d", "tol"), CASES)
def test_worst_case_is_the_minimum_over_a_fine_grid(system, lag, d, tol):
    r = place_robust(system, 4, lag, alpha_error=d, lag_tolerance=tol)
    ar = system.alpha[0]
    a = r.placement.alpha
    # the margin's minimum over the interval sits at an end: 9 samples are exact
    assert r.worst_margin == pytest.approx(worst_on_grid(a, d, ar), abs=1e-9)
    assert r.nominal_margin == pytest.approx(grid_margin(a, ar)[0], abs=1e-12)
    assert r.placement.error <= tol + 1e-7
    # and the closed-form block is the model's: its ends from the exact Jacobian
    for end in (a - d, a + d):
        assert model_margin(system, 4, r.placement.pursues, end) == pytest.approx(
            grid_margin(end, ar)[0], abs=1e-8
        )


@pytest.mark.parametrize(("system", "lag", "d", "tol"), CASES)
def test_no_bearing_in_the_window_has_a_better_worst_case(system, lag, d, tol):
    r = place_robust(system, 4, lag, alpha_error=d, lag_tolerance=tol)
    ar = system.alpha[0]
    nominal = place_agent(system, 4, lag)
    for c in r.candidates:
        exact = next(n.exact_alpha for n in nominal.candidates if n.parent == c.parent)
        lo, hi = (exact - tol / 2, exact + tol / 2) if tol else (exact, exact)
        lo, hi = (
            (max(lo, d), min(hi, math.pi - d)) if ar > 0 else (max(lo, -math.pi + d), min(hi, -d))
        )
        if lo > hi:
            assert c.alpha is None
            continue
        starts = np.linspace(lo, hi, 201)[:, None] + d * np.linspace(-1, 1, 201)
        brute = grid_margin(starts.ravel(), ar).reshape(starts.shape).min(axis=1).max()
        assert c.worst_margin >= brute - 1e-6
        assert c.worst_margin <= worst_on_grid(c.alpha, d, ar) + 1e-9
        assert r.worst_margin >= c.worst_margin - 1e-12


@pytest.mark.parametrize(("system", "lag", "d", "tol"), CASES)
def test_the_nominal_optimum_never_beats_the_robust_one(system, lag, d, tol):
    r = place_robust(system, 4, lag, alpha_error=d, lag_tolerance=tol)
    nominal = place_agent(system, 4, lag)
    nominal_worst = worst_on_grid(nominal.alpha, d, system.alpha[0])
    assert r.worst_margin >= nominal_worst - 1e-9
    assert r.nominal["worst_margin"] == pytest.approx(nominal_worst, abs=1e-9)


def test_robust_choice_can_change_the_parent():
    r = place_robust(CCW, 4, 260 * DEG, alpha_error=5 * DEG)
    nominal = place_agent(CCW, 4, 260 * DEG)
    assert (nominal.pursues, r.placement.pursues) == (2, 3)
    assert nominal.margin > r.nominal_margin  # nominally better ...
    assert r.worst_margin > worst_on_grid(nominal.alpha, 5 * DEG, CCW.alpha[0]) + 0.05


def circle_state(system, rho_ref):
    """Every agent on the circling equilibrium's circle, reference arc of length rho_ref."""
    eq = circling(system)
    sense = 1.0 if eq.details["sense"] == "ccw" else -1.0
    radius = rho_ref / (2 * abs(math.sin(system.alpha[0])))
    rows = []
    for label in system.graph.labels:
        psi = -sense * eq.stations[label].lag_ref
        rows.append([radius * math.cos(psi), radius * math.sin(psi), psi + sense * math.pi / 2])
    return np.array(rows).ravel()


@pytest.mark.parametrize("system", [CCW, CW])
@pytest.mark.parametrize("rho_ref", [1.0, 2.5])
def test_u_max_holds_for_the_steady_turn_rate_on_the_circle(system, rho_ref):
    rate = steady_turn_rate(system, rho_ref)
    r = place_robust(system, 4, 200 * DEG, alpha_error=4 * DEG, u_max=rate * 1.001, rho_ref=rho_ref)
    s = r.system
    x = circle_state(s, rho_ref)
    kappa, _, rho = (np.asarray(v).ravel() for v in model_for(s.graph).shape(x))
    assert np.allclose(np.cos(kappa - np.array(s.alpha)), 1.0, atol=1e-12)  # on the CB manifold
    assert rho[0] == pytest.approx(rho_ref, rel=1e-12)
    u = np.asarray(model_for(s.graph).controls(x, [*s.alpha, *s.mu])).ravel()
    assert np.allclose(np.abs(u), r.steady_turn_rate, rtol=1e-12)
    assert np.abs(u[-1]) <= r.u_max
    with pytest.raises(ParameterError, match="steady turn rate"):
        place_robust(system, 4, 200 * DEG, alpha_error=4 * DEG, u_max=rate * 0.999, rho_ref=rho_ref)


def run(capsys, argv):
    try:
        code = main(argv)
    except SystemExit as exc:
        code = exc.code
    return (code, *capsys.readouterr())


def test_cli_reports_nominal_and_worst_case(capsys):
    argv = ["place", *SYS, "--add", "4:lag=260deg", "--alpha-error", "5deg"]
    code, out, _ = run(capsys, [*argv, "--json"])
    got = json.loads(out)
    assert code == 0 and got["success"]
    entry = got["agents"]["4"]
    assert {"pursues", "alpha", "lag", "margin", "nominal_margin", "worst_margin"} <= set(entry)
    robust = got["robust"]
    assert robust["worst_margin"] == pytest.approx(0.25, abs=1e-9)
    assert robust["nominal_optimum"]["pursues"] == 2 and entry["pursues"] == 3
    code, out, _ = run(capsys, argv)
    assert code == 0 and "worst-case margin +0.2500" in out and "nominal optimum" in out


@pytest.mark.parametrize(
    ("extra", "fragment"),
    [
        (["--alpha-error", "95deg"], "must be in [0, 90 deg)"),
        (["--alpha-error", "80deg"], "too large"),
        (["--alpha-error", "5deg", "--u-max", "1.7"], "steady turn rate 1.73205"),
        (["--alpha-error", "5deg", "--lag-tolerance", "200deg"], "lag tolerance"),
        (["--alpha-error", "5deg", "--add", "5:lag=100deg"], "exactly one --add"),
        (["--u-max", "0"], "--u-max"),
    ],
)
def test_infeasible_requests_exit_2(capsys, extra, fragment):
    code, _, err = run(capsys, ["place", *SYS, "--add", "4:lag=200deg", *extra])
    assert code == 2 and fragment in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) <= 3


def test_margin_shortfall_is_infeasible_with_what_would_work(capsys):
    argv = ["place", *SYS, "--add", "4:lag=200deg", "--alpha-error", "14deg"]
    code, out, _ = run(capsys, [*argv, "--min-margin", "0.5"])
    assert code == 1 and out.startswith("infeasible:") and "at most 11.1" in out
    r = place_robust(CCW, 4, 200 * DEG, alpha_error=11.1 * DEG, min_margin=0.5)
    assert r.success and r.worst_margin >= 0.5
