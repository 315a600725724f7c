"""``cbopt linearize`` and ``cbopt lqr``.

Checks: the poles of a branch agent's block equal the closed form of the general
branch block (det = 2 sin^2(alpha_1 - tau), trace = -(sin(alpha_1 - tau) /
sin(alpha_b - tau)) (2 cos(alpha_b - 2 tau) - cos alpha_b)), recomputed here from
the alphas; the whole spectrum equals ``cbopt stability``'s; damping and natural
frequency follow from the poles; the LQR gain solves the Riccati equation
(scipy, independently of python-control) and the nonlinear check holds the station.
"""

import math

import numpy as np
import pytest
import scipy.linalg
from _cli_helpers import assert_bad, run, run_json

FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = "pi/3,pi/4,5*pi/12,pi/6"
PROP41 = "1>2,2>1,3>1"


def branch_closed_form(a_ref, a_b, tau):
    det = 2 * math.sin(a_ref - tau) ** 2
    trace = -(math.sin(a_ref - tau) / math.sin(a_b - tau)) * (
        2 * math.cos(a_b - 2 * tau) - math.cos(a_b)
    )
    disc = np.sqrt(complex(trace**2 / 4 - det))
    return np.array([trace / 2 + disc, trace / 2 - disc])


def as_complex(pairs):
    return np.array([complex(re, im) for re, im in pairs])


def same_set(a, b, tol=1e-9):
    a, b = np.sort_complex(np.asarray(a)), np.sort_complex(np.asarray(b))
    return a.shape == b.shape and np.allclose(a, b, atol=tol, rtol=0)


@pytest.mark.parametrize(
    ("alpha", "k"), [((1.0, 2.0, 0.4), 1), ((0.7, 1.9, 2.5), 1), ((1.2, 1.6, 0.9), 1)]
)
def test_pure_shape_poles_equal_the_branch_closed_form(capsys, alpha, k):
    text = ",".join(map(repr, alpha))
    out = run_json(capsys, "linearize", "--graph", PROP41, "--alpha", text,
                   "--equilibrium", f"pure_shape:{k}")  # fmt: skip
    assert out["states"] == ["theta[3]", "rho_tilde[3]"] and out["time"] == "tau"
    tau = (alpha[0] + alpha[1] - k * math.pi) / 2  # Prop 3.2 on the 2-cycle
    assert same_set(as_complex(out["poles"]), branch_closed_form(alpha[0], alpha[2], tau))
    a = np.array(out["A"])
    assert np.isclose(np.linalg.det(a), 2 * math.sin(alpha[0] - tau) ** 2, atol=1e-12)


def test_fig2b_spectrum_equals_the_stability_report(capsys):
    lin = run_json(capsys, "linearize", "--graph", FIG2, "--alpha", FIG2B)
    stab = run_json(capsys, "stability", "--graph", FIG2, "--alpha", FIG2B)
    circ = next(e for e in stab["equilibria"] if e["kind"] == "circling")
    poles = as_complex(lin["poles"])
    assert same_set(poles, as_complex(circ["eigenvalues_tau"]))
    own = branch_closed_form(math.pi / 3, math.pi / 6, 0.0)  # circling: tau = 0
    assert all(np.min(np.abs(poles - z)) < 1e-9 for z in own)
    wn = np.abs(poles)  # control.damp: wn = |p|, zeta = -Re p / |p|
    assert np.allclose(lin["natural_frequency"], wn) and np.allclose(
        lin["damping"], -poles.real / wn
    )
    assert lin["states"] == ["w_x[3]", "w_y[3]", "theta[4]", "rho_tilde[4]"]
    assert lin["controllable"] is False  # alpha_4 cannot move the cycle's two modes


def test_real_time_and_save(capsys, tmp_path):
    path = tmp_path / "lin.npz"
    tau = run_json(capsys, "linearize", "--graph", FIG2, "--alpha", FIG2B, "--agent", "4")
    real = run_json(capsys, "linearize", "--graph", FIG2, "--alpha", FIG2B, "--agent", "4",
                    "--time", "t", "--rho-ref", "2", "--save", path)  # fmt: skip
    assert real["time"] == "t"
    assert same_set(as_complex(real["poles"]), as_complex(tau["poles"]) / 2)
    with np.load(path) as data:
        assert np.array_equal(data["A"], np.array(real["A"]))
        assert list(data["states"]) == real["states"]
        assert same_set(data["poles"], as_complex(real["poles"]))
    code, text, _ = run(capsys, "linearize", "--graph", FIG2, "--alpha", FIG2B)
    assert code == 0 and "poles (tau)" in text and "controllable" in text


def test_linearize_bad_input(capsys):
    base = ["linearize", "--graph", FIG2, "--alpha", FIG2B]
    assert_bad(capsys, [*base, "--equilibrium", "spiral"], "pure_shape:K")
    assert_bad(capsys, [*base, "--equilibrium", "rectilinear"], "does not exist")
    assert_bad(capsys, [*base, "--equilibrium", "pure_shape:7"], "0..2")
    assert_bad(capsys, [*base, "--agent", "9"], "9")
    assert_bad(capsys, ["linearize", "--graph", "1>2,2>1", "--alpha", "1,pi-1"], "2-cycle")


def test_lqr_gain_solves_the_riccati_equation_and_holds(capsys):
    out = run_json(capsys, "lqr", "--graph", FIG2, "--alpha", FIG2B, "--agent", "4",
                   "--lag", "200deg", "--t-final", "80", "--r", "2")  # fmt: skip
    lqr = out["lqr"]
    a, b = np.array(lqr["a_b"]), np.array(lqr["b_b"])[:, None]
    s = scipy.linalg.solve_continuous_are(a, b, np.eye(2), np.array([[2.0]]))
    gain = -(b.T @ s) / 2.0  # alpha_b = alpha* + gain . e with gain = -K = -R^-1 B^T S
    assert np.allclose(lqr["gain"], gain.ravel(), atol=1e-9)
    closed = np.linalg.eigvals(a + b @ gain)
    assert same_set(as_complex(lqr["closed_loop_poles"]), closed)
    assert lqr["station"]["alpha"] == pytest.approx(math.radians(100))  # alpha* = lag / 2
    # the station is unstable at constant alpha (cos alpha* < 0), held in closed loop
    assert np.max(np.linalg.eigvals(a).real) > 0
    assert lqr["success"] and lqr["final_error"] < 1e-3 < lqr["open_final_error"]


def test_lqr_bad_input(capsys):
    base = ["lqr", "--graph", FIG2, "--alpha", FIG2B]
    assert_bad(capsys, [*base, "--agent", "1"], "cycle")
    assert_bad(capsys, [*base, "--agent", "4", "--q", "1,2,3"], "2 numbers")
    assert_bad(capsys, [*base, "--agent", "4", "--lag", "400deg"], "lag")


def test_help_lists_the_flags(capsys):
    for verb, flags in {
        "linearize": ["--equilibrium", "--agent", "--time", "--rho-ref", "--save", "--json"],
        "lqr": ["--agent", "--lag", "--design", "--q", "--r", "--t-final", "--perturbation"],
    }.items():
        code, out, _ = run(capsys, verb, "--help")
        assert code == 0 and all(f in out for f in flags)
    code, out, _ = run(capsys, "--help")
    assert "linearize" in out and "lqr" in out


def test_rectilinear_branch_poles_equal_the_closed_form(capsys):
    fig2a = "pi/3,4*pi/3,pi/3,pi/6"
    lin = run_json(capsys, "linearize", "--graph", FIG2, "--alpha", fig2a,
                   "--equilibrium", "rectilinear")  # fmt: skip
    eqs = run_json(capsys, "equilibria", "--graph", FIG2, "--alpha", fig2a)
    rect = next(e for e in eqs["equilibria"] if e["kind"] == "rectilinear")
    rho4 = rect["agents"]["4"]["rho_tilde"]
    poles = as_complex(lin["poles"])
    # the branch block: -cos(alpha_4) / rho_tilde_4 and 0 (the free distance)
    assert np.min(np.abs(poles + math.cos(math.pi / 6) / rho4)) < 1e-9
    assert np.sum(np.abs(poles) < 1e-9) == 2  # the free distance and the cycle's side ratio
