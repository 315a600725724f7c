"""Tests for the ``cbopt`` command line, called in-process through `cbopt.cli.main`.

The flags and the JSON keys checked here are the CLI's public contract. Values are
compared, best first, with the corrected closed forms (docs: theory), recomputed here from the
alphas alone (circling: theta_i = pi - alpha_i, rho_tilde_i = sin alpha_i / sin alpha_ref,
lag 2 |alpha_i|; pure shape: tau_k, theta_i = pi - alpha_i + 2 tau_k, rho_tilde from
sin(alpha_i - tau_k); rectilinear: theta_i = pi + alpha_i and cycle closure; the general
branch block's det and trace; the mutual-pursuit collision time rho'= -(cos a1 + cos a2)
on the CB manifold), then with invariants (the choice of reference arc only rescales
tau; the same seed gives the same run). Bad input must exit 2 with one line on stderr.
"""

import json
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from _cli_helpers import run
from hypothesis import HealthCheck, assume, event, given, settings
from hypothesis import strategies as st
from PIL import Image

from cbopt import cb_system, manifold_state

PI = math.pi
FIG2 = "1>2,2>3,3>1,4>1"
FIG2A = "1=pi/3,2=4*pi/3,3=pi/3,4=pi/6"
FIG2B = "1=pi/3,2=pi/4,3=5*pi/12,4=30deg"  # the 30deg form on purpose
FIG2B_ALPHA = {1: PI / 3, 2: PI / 4, 3: 5 * PI / 12, 4: PI / 6}
TOL = 1e-9  # closed forms vs cbopt's numbers: round-off only
SHAPE_TOL = 1e-6  # long-run shape checks (absolute coordinates: ~1e-8 round-off by t ~ 300)
HYPO = settings(
    max_examples=100,
    deadline=None,
    database=None,  # tests write only to tmp_path
    suppress_health_check=[
        HealthCheck.function_scoped_fixture,  # capsys is read after every call
        HealthCheck.filter_too_much,
        HealthCheck.too_slow,
    ],
)


# --- helpers -----------------------------------------------------------------------------


def run_json(capsys, *argv):
    """Run a ``--json`` command and return its one JSON object."""
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    obj = json.loads(out)  # exactly one JSON document on stdout
    assert isinstance(obj, dict)
    return obj


def assert_bad_input(capsys, argv, fragment):
    """Exit code 2, nothing on stdout, one line on stderr naming the problem."""
    code, out, err = run(capsys, *argv)
    assert code == 2, (code, err)
    assert out == ""
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("cbopt: error:"), err
    assert fragment.lower() in lines[0].lower(), err


def wrap(x):
    """Angle in (-pi, pi]."""
    return PI - (PI - x) % (2 * PI)


def same_angle(a, b, tol=TOL):
    return abs(wrap(a - b)) <= tol


def branch_eigenvalues(a_ref, a_b, tau=0.0):
    """General branch block: roots of l^2 - tr l + det."""
    det = 2 * math.sin(a_ref - tau) ** 2
    tr = -(math.sin(a_ref - tau) / math.sin(a_b - tau)) * (
        2 * math.cos(a_b - 2 * tau) - math.cos(a_b)
    )
    return np.roots([1.0, -tr, det])


def as_complex(pairs):
    assert all(len(p) == 2 for p in pairs)  # JSON eigenvalues are [re, im] pairs
    return [complex(re, im) for re, im in pairs]


def assert_spectrum(pairs, expected, tol=1e-9):
    """The [re, im] pairs equal `expected` as a multiset.

    The characteristic polynomials must agree to `tol` (well conditioned even for
    repeated eigenvalues); the eigenvalues themselves, matched nearest first, to
    1e-5, the sqrt(eps)-level conditioning of a nearly repeated eigenvalue.
    """
    got = np.array(as_complex(pairs), dtype=complex)
    want = np.atleast_1d(np.asarray(expected, dtype=complex))
    assert got.shape == want.shape, (got, want)
    scale = 1.0 + np.max(np.abs(want), initial=0.0)
    np.testing.assert_allclose(
        np.poly(got / scale), np.poly(want / scale), rtol=0, atol=tol * 2 ** len(want)
    )
    left = list(got)
    for w in want:
        j = min(range(len(left)), key=lambda i: abs(left[i] - w))
        assert abs(left[j] - w) <= 1e-5 * scale, (got, want)
        left.pop(j)


def entry(equilibria, kind, k=None):
    """The one JSON equilibrium of `kind` (and `k`)."""
    found = [e for e in equilibria if e["kind"] == kind and (k is None or e["k"] == k)]
    assert len(found) == 1, [(e["kind"], e["k"]) for e in equilibria]
    return found[0]


@pytest.fixture
def few_frames(monkeypatch):
    """Make the CLI's GIFs 3 frames long; return the keywords of each animation call.

    Drawing a frame costs ~0.1 s: the CLI tests check that a GIF is written, the
    frames themselves are tested in test_plotting.py.
    """
    import cbopt.plotting

    real, calls = cbopt.plotting.animate_trajectory, []

    def animate(traj, path, **kw):
        calls.append(kw)
        return real(traj, path, **{**kw, "frames": 3})

    monkeypatch.setattr(cbopt.plotting, "animate_trajectory", animate)
    return calls


def is_png(path):
    with Image.open(path) as im:
        return im.format == "PNG" and im.size[0] > 0


# --- --help ------------------------------------------------------------------------------

FLAGS = {
    "simulate": [
        "--graph",
        "--alpha",
        "--mu",
        "--t-final",
        "--samples",
        "--seed",
        "--start",
        "--method",
        "--rtol",
        "--atol",
        "--collision-distance",
        "--event",
        "--plot",
        "--animate",
        "--json",
    ],
    "demo": ["--out", "--seed", "--t-final", "--plot-time", "--no-animation", "--json"],
    "equilibria": ["--graph", "--alpha", "--mu", "--verify", "--json"],
    "stability": ["--graph", "--alpha", "--mu", "--tol", "--rho-ref", "--report", "--json"],
    "bench": ["--quick", "--json", "--out"],
}


def mentions(text, word):
    return re.search(rf"(?<![\w-]){re.escape(word)}(?![\w-])", text) is not None


def test_top_level_help_lists_every_command(capsys):
    code, out, _ = run(capsys, "--help")
    assert code == 0
    for command in FLAGS:
        assert mentions(out, command), command


@pytest.mark.parametrize("command", FLAGS)
def test_command_help_mentions_every_flag(capsys, command):
    code, out, _ = run(capsys, command, "--help")
    assert code == 0
    missing = [flag for flag in ["--help", *FLAGS[command]] if not mentions(out, flag)]
    assert not missing


def test_installed_console_script_prints_help():
    bindir = str(Path(sys.executable).parent)
    exe = shutil.which("cbopt", path=os.pathsep.join([bindir, os.environ.get("PATH", "")]))
    assert exe, "the cbopt console script is not installed (pip install -e .)"
    proc = subprocess.run([exe, "--help"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert all(mentions(proc.stdout, command) for command in FLAGS)


# --- simulate ----------------------------------------------------------------------------


def test_simulate_fig2a_is_rectilinear(capsys):
    out = run_json(capsys, "simulate", "--graph", FIG2, "--alpha", FIG2A, "--json")
    assert {"outcome", "status", "t_final", "collision"} <= out.keys()
    assert out["outcome"] == "rectilinear"
    assert out["status"] == "success"
    assert out["t_final"] == 200.0
    assert out["collision"] is None
    alpha = {1: PI / 3, 2: 4 * PI / 3, 3: PI / 3, 4: PI / 6}
    shape = out["shape"]
    for lab, a in alpha.items():  # corrected Prop 3.1(1): theta_i = pi + alpha_i on every arc
        assert same_angle(shape[str(lab)]["theta"], PI + a, SHAPE_TOL)
        assert same_angle(shape[str(lab)]["kappa"], a, SHAPE_TOL)  # on the CB manifold
    closure = sum(shape[str(i)]["rho"] * np.exp(1j * alpha[i]) for i in (1, 2, 3))
    assert abs(closure) <= SHAPE_TOL * sum(shape[str(i)]["rho"] for i in (1, 2, 3))
    headings = [s[2] for s in out["final_state"].values()]
    assert all(same_angle(h, headings[0], SHAPE_TOL) for h in headings)


def circumcentre(a, b, c):
    d = 2 * ((a[0] - c[0]) * (b[1] - c[1]) - (a[1] - c[1]) * (b[0] - c[0]))
    u, v = a - c, b - c
    return c + np.array([u @ u * v[1] - v @ v * u[1], v @ v * u[0] - u @ u * v[0]]) / d


def test_simulate_fig2b_is_circling(capsys):
    out = run_json(capsys, "simulate", "--graph", FIG2, "--alpha", FIG2B, "--json")
    assert out["outcome"] == "circling"
    assert out["status"] == "success"
    assert out["collision"] is None
    assert out["alpha"]["4"] == pytest.approx(PI / 6, rel=1e-15)  # "30deg"
    shape = out["shape"]
    rho_1 = shape["1"]["rho"]
    for lab, a in FIG2B_ALPHA.items():  # corrected Prop 3.1(2)
        assert same_angle(shape[str(lab)]["theta"], PI - a, SHAPE_TOL)
        rt = shape[str(lab)]["rho"] / rho_1
        assert rt == pytest.approx(math.sin(a) / math.sin(PI / 3), rel=SHAPE_TOL)
    # every agent, branch included, on one circle of radius rho_12 / (2 sin alpha_1)
    pos = np.array([out["final_state"][str(i)][:2] for i in (1, 2, 3, 4)])
    centre = circumcentre(*pos[:3])
    radius = np.hypot(*(pos - centre).T)
    assert radius == pytest.approx(rho_1 / (2 * math.sin(PI / 3)), rel=SHAPE_TOL)


def test_simulate_options_are_used_and_echoed(capsys):
    base = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "20", "--json"]
    out = run_json(capsys, *base, "--mu", "1=0.5,2=1,3=2,4=1.5", "--seed", "3")
    assert out["mu"] == {"1": 0.5, "2": 1.0, "3": 2.0, "4": 1.5}
    assert out["seed"] == 3
    assert out["t_final"] == 20.0
    assert out["status"] == "success"
    uniform = run_json(capsys, *base, "--mu", "0.5", "--seed", "3")
    assert uniform["mu"] == dict.fromkeys(("1", "2", "3", "4"), 0.5)
    assert uniform["final_state"] != out["final_state"]  # the gain changes the transient


def test_simulate_same_seed_same_json(capsys):
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "30", "--json"]
    first = run_json(capsys, *argv, "--seed", "7")
    again = run_json(capsys, *argv, "--seed", "7")
    other = run_json(capsys, *argv, "--seed", "8")
    for out in (first, again, other):
        assert isinstance(out.pop("elapsed_s"), float)
    assert first == again
    assert other["final_state"] != first["final_state"]


def test_simulate_writes_png_and_gif(capsys, tmp_path, few_frames):
    png, gif = tmp_path / "out.png", tmp_path / "out.gif"
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "5"]
    code, _, err = run(capsys, *argv, "--plot", png, "--animate", gif)
    assert code == 0, err
    assert is_png(png)
    assert len(few_frames) == 1
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames == 3


def test_simulate_join_and_loss_events(capsys):
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--json"]
    events = ["--event", "40:join 5>4 alpha=pi/6", "--event", "60:lose 2 retarget=target"]
    out = run_json(capsys, *argv, *events)
    assert len(out["events"]) == 2
    # 5 joins behind 4; 2 is lost and its pursuer 1 takes over 2's target 3
    assert out["graph"] == "1>3,3>1,4>1,5>4"
    assert out["alpha"]["5"] == pytest.approx(PI / 6)
    assert "2" not in out["alpha"]
    # Prop 4.1: the 2-cycle left has cos(pi/3) + cos(5pi/12) > 0, so it contracts
    # and 1 and 3 collide
    assert out["outcome"] == "collision"
    assert out["collision"]["time"] > 60
    assert sorted(out["collision"]["agents"]) == [1, 3]
    assert out["t_final"] == pytest.approx(out["collision"]["time"])


def test_simulate_join_makes_a_stable_chain(capsys):
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--json"]
    out = run_json(capsys, *argv, "--event", "40:join 5>4 alpha=pi/6")
    assert out["graph"] == "1>2,2>3,3>1,4>1,5>4"
    # general branch block: on a circling cycle a chain agent is stable iff
    # cos(alpha) > 0; it then holds theta = pi - alpha, rho_tilde = sin(alpha)/sin(alpha_1)
    assert out["outcome"] == "circling"
    five = out["shape"]["5"]
    assert same_angle(five["theta"], PI - PI / 6, SHAPE_TOL)
    assert five["rho"] / out["shape"]["1"]["rho"] == pytest.approx(
        math.sin(PI / 6) / math.sin(PI / 3), rel=SHAPE_TOL
    )


@pytest.mark.parametrize("start", ["random", "manifold"])
def test_simulate_reports_a_collision(capsys, start):
    a1, a2 = 0.2, 0.3
    argv = ["simulate", "--graph", "1>2,2>1", "--alpha", f"{a1},{a2}", "--json"]
    out = run_json(capsys, *argv, "--seed", "0", "--start", start)
    assert out["outcome"] == "collision"
    assert out["status"] == "collision"
    hit = out["collision"]
    assert {"time", "agents"} <= hit.keys()
    assert sorted(hit["agents"]) == [1, 2]
    assert out["t_final"] == pytest.approx(hit["time"])
    if start == "manifold":  # on the CB manifold rho' = -(cos a1 + cos a2) exactly
        x0 = np.reshape(manifold_state(cb_system("1>2,2>1", [a1, a2]), seed=0), (2, 3))
        rho0 = math.hypot(*(x0[1, :2] - x0[0, :2]))
        expected = (rho0 - 1e-3) / (math.cos(a1) + math.cos(a2))  # default distance 1e-3
        assert hit["time"] == pytest.approx(expected, rel=1e-6)


# --- angles ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("graph", "text", "expected"),
    [
        ("1>2,2>1", "1=0.5,2=-1.25", {"1": 0.5, "2": -1.25}),
        ("1>2,2>1", "1=1e-1,2=.5", {"1": 0.1, "2": 0.5}),
        ("1>2,2>1", "1=pi/3,2=-(pi/4)", {"1": PI / 3, "2": -PI / 4}),
        ("1>2,2>1", "1=(pi+pi/2)/3-pi/6,2=2*pi/3+0.1", {"1": PI / 3, "2": 2 * PI / 3 + 0.1}),
        ("1>2,2>1", "1=30deg,2=-45 deg", {"1": PI / 6, "2": -PI / 4}),
        ("1>2,2>1", "1=π/3,2=90°", {"1": PI / 3, "2": PI / 2}),
        ("1>2,2>1", "2=1,1=2", {"1": 2.0, "2": 1.0}),  # assignments in any order
        ("2>1,1>2", "0.5,pi/3", {"2": 0.5, "1": PI / 3}),  # plain list: graph's agent order
        ("1>2,2>1", "60deg, 2*pi/3", {"1": PI / 3, "2": 2 * PI / 3}),
    ],
)
def test_angle_forms(capsys, graph, text, expected):
    out = run_json(capsys, "equilibria", "--graph", graph, f"--alpha={text}", "--json")
    assert list(out["alpha"]) == list(expected)
    assert out["alpha"] == pytest.approx(expected, rel=1e-15, abs=1e-15)


# --- bad input ---------------------------------------------------------------------------

SIM = ["simulate", "--graph", FIG2]
BAD_INPUT = {
    "unknown agent": ([*SIM, "--alpha", "1=1,2=1,3=1,5=1"], "unknown agent '5'"),
    "missing alpha": ([*SIM, "--alpha", "1=1,2=1,3=1"], "agent 4"),
    "short list": ([*SIM, "--alpha", "1,2,3"], "4 angles needed"),
    "agent twice": ([*SIM, "--alpha", "1=1,1=2,3=1,4=1"], "given twice"),
    "self pursuit": (["simulate", "--graph", "1>2,2>2", "--alpha", "1,2"], "pursues itself"),
    "not an arc": (["simulate", "--graph", "1-2", "--alpha", "1,2"], "'1-2'"),
    "empty graph": (["simulate", "--graph", "", "--alpha", "1,2"], "empty"),
    "no target": (["equilibria", "--graph", "1>2", "--alpha", "1,2"], "no target"),
    "two targets": (["equilibria", "--graph", "1>2,1>3,2>1", "--alpha", "1,1,1"], "targets"),
    "overflow": (["simulate", "--graph", "1>2,2>1", "--alpha", "1e400,1"], "not finite"),
    "overflow product": (["simulate", "--graph", "1>2,2>1", "--alpha", "1e308*10,1"], "finite"),
    "nan": (["simulate", "--graph", "1>2,2>1", "--alpha", "nan,1"], "'nan'"),
    "eval": (["simulate", "--graph", "1>2,2>1", "--alpha", "__import__('os'),1"], "agent 1"),
    "power": (["equilibria", "--graph", "1>2,2>1", "--alpha", "pi**2,1"], "'**'"),
    "bad mu": (["simulate", "--graph", "1>2,2>1", "--alpha", "1,1", "--mu", "-1"], "mu"),
    "negative t-final": ([*SIM, "--alpha", FIG2B, "--t-final", "-5"], "--t-final"),
    "zero t-final": ([*SIM, "--alpha", FIG2B, "--t-final", "0"], "--t-final"),
    "infinite t-final": ([*SIM, "--alpha", FIG2B, "--t-final", "inf"], "--t-final"),
    "t-final not a number": ([*SIM, "--alpha", FIG2B, "--t-final", "abc"], "--t-final"),
    "event syntax": ([*SIM, "--alpha", FIG2B, "--event", "garbage"], "bad event 'garbage'"),
    "event kind": ([*SIM, "--alpha", FIG2B, "--event", "40:teleport 2"], "bad event"),
    "join without alpha": ([*SIM, "--alpha", FIG2B, "--event", "40:join 5>4"], "alpha"),
    "event option": ([*SIM, "--alpha", FIG2B, "--event", "40:lose 4 when=now"], "'when'"),
    "event agent": ([*SIM, "--alpha", FIG2B, "--event", "40:lose 9"], "unknown agent 9"),
    "event late": ([*SIM, "--alpha", FIG2B, "--event", "500:lose 4"], "outside"),
    "retarget rule": ([*SIM, "--alpha", FIG2B, "--event", "40:lose 2 retarget=x"], "retarget"),
    "bad tol": (["stability", "--graph", FIG2, "--alpha", FIG2B, "--tol", "0"], "--tol"),
    "no command": ([], "command"),
    "unknown flag": ([*SIM, "--alpha", FIG2B, "--colour", "red"], "--colour"),
}


@pytest.mark.parametrize(("argv", "fragment"), BAD_INPUT.values(), ids=BAD_INPUT)
def test_bad_input_exits_2_with_one_line(capsys, argv, fragment):
    assert_bad_input(capsys, argv, fragment)


def test_alpha_is_never_evaluated(capsys, tmp_path):
    sentinel = tmp_path / "pwned"
    text = f"1=__import__('os').system('touch {sentinel}'),2=1"
    assert_bad_input(capsys, ["equilibria", "--graph", "1>2,2>1", "--alpha", text], "agent 1")
    assert not sentinel.exists()


# Bad input that currently escapes as a traceback (exit 1) or is silently accepted.
BAD_INPUT_BUGS = {
    "negative seed": ([*SIM, "--alpha", FIG2B, "--seed", "-1"], "seed"),
    "demo negative seed": (["demo", "--seed", "-1", "--no-animation", "--json"], "seed"),
    "demo negative t-final": (["demo", "--t-final", "-1", "--no-animation"], "--t-final"),
    "demo infinite t-final": (["demo", "--t-final", "inf", "--no-animation"], "--t-final"),
    "infinite tol": (["stability", "--graph", FIG2, "--alpha", FIG2B, "--tol", "inf"], "--tol"),
}


@pytest.mark.parametrize(("argv", "fragment"), BAD_INPUT_BUGS.values(), ids=BAD_INPUT_BUGS)
def test_bad_numbers_outside_the_angle_parser_exit_2(capsys, tmp_path, argv, fragment):
    if argv[0] == "demo":
        argv = [*argv, "--out", tmp_path]
    assert_bad_input(capsys, argv, fragment)


def test_unwritable_plot_path_exits_2(capsys, tmp_path):
    blocker = tmp_path / "afile"
    blocker.write_text("not a folder")
    argv = [*SIM, "--alpha", FIG2B, "--t-final", "1", "--plot", blocker / "x.png"]
    assert_bad_input(capsys, argv, "afile")


# --- equilibria and stability ------------------------------------------------------------


def test_fig2b_equilibria_values(capsys):
    out = run_json(capsys, "equilibria", "--graph", FIG2, "--alpha", FIG2B, "--json")
    eqs = out["equilibria"]
    assert (eqs[0]["kind"], eqs[0]["k"]) == ("rectilinear", None)
    for e in eqs:
        assert {"kind", "k", "exists", "reason", "agents"} <= e.keys()
        assert e["kind"] in ("rectilinear", "circling", "pure_shape")
        assert e["k"] is None or isinstance(e["k"], int)
        assert bool(e["reason"]) != e["exists"]
    rect = entry(eqs, "rectilinear")
    assert not rect["exists"]
    assert rect["agents"] == {}
    circ = entry(eqs, "circling")
    assert circ["exists"]
    assert circ["k"] == 1  # alphas sum to pi
    agents = circ["agents"]
    assert list(agents) == ["1", "2", "3", "4"]
    for lab, a in FIG2B_ALPHA.items():
        st_ = agents[str(lab)]
        assert {"pursues", "theta", "rho_tilde", "lag"} <= st_.keys()
        assert st_["pursues"] == {1: 2, 2: 3, 3: 1, 4: 1}[lab]
        assert same_angle(st_["theta"], PI - a)
        assert st_["rho_tilde"] == pytest.approx(math.sin(a) / math.sin(PI / 3), rel=TOL)
        assert same_angle(st_["lag"], 2 * a)
    four = agents["4"]  # station: agent 4 trails agent 1 by 60 deg
    assert four["lag"] == pytest.approx(PI / 3, rel=TOL)
    assert four["theta"] == pytest.approx(5 * PI / 6, rel=TOL)
    assert four["rho_tilde"] == pytest.approx(1 / math.sqrt(3), rel=TOL)
    for e in eqs:  # lag only on circling equilibria
        if e["kind"] != "circling":
            assert all("lag" not in a for a in e["agents"].values())
    spiral = entry(eqs, "pure_shape", 2)  # Prop 3.2, tau_2 = (pi - 2 pi)/3
    tau = -PI / 3
    assert spiral["exists"]
    assert spiral["tau"] == pytest.approx(tau, rel=TOL)
    assert spiral["lambda_dot"] == pytest.approx(2 * math.sin(tau) * math.sin(PI / 3 - tau))
    for lab, a in FIG2B_ALPHA.items():
        st_ = spiral["agents"][str(lab)]
        assert same_angle(st_["theta"], PI - a + 2 * tau)
        rt = math.sin(a - tau) / math.sin(PI / 3 - tau)
        assert st_["rho_tilde"] == pytest.approx(rt, rel=TOL)


def test_fig2b_stability(capsys):
    out = run_json(capsys, "stability", "--graph", FIG2, "--alpha", FIG2B, "--json")
    a1, a4 = PI / 3, PI / 6
    circ = entry(out["equilibria"], "circling")
    assert circ["verdict"] == "stable"
    assert circ["neutral_modes"] == 0
    four = circ["agents"]["4"]
    # det = 2 sin^2 a1 = 3/2, tr = -(sin a1 / sin a4) cos a4 = -3/2
    expected = np.roots([1.0, 1.5, 1.5])
    assert_spectrum(four["eigenvalues_tau"], branch_eigenvalues(a1, a4))
    assert_spectrum(four["eigenvalues_tau"], expected)
    cycle = as_complex(circ["agents"]["1"]["eigenvalues_tau"])
    assert len(cycle) == 2
    assert_spectrum(circ["eigenvalues_tau"], [*cycle, *expected])
    for lab in ("2", "3"):
        assert circ["agents"][lab]["eigenvalues_tau"] == circ["agents"]["1"]["eigenvalues_tau"]
    spiral = entry(out["equilibria"], "pure_shape", 2)
    assert spiral["verdict"] == "unstable"
    assert_spectrum(spiral["agents"]["4"]["eigenvalues_tau"], branch_eigenvalues(a1, a4, -PI / 3))
    for e in out["equilibria"]:
        if not e["exists"]:
            assert "verdict" not in e


def test_rho_ref_scales_real_time_eigenvalues(capsys):
    argv = ["stability", "--graph", FIG2, "--alpha", FIG2B, "--json", "--rho-ref", "2"]
    circ = entry(run_json(capsys, *argv)["equilibria"], "circling")
    tau = as_complex(circ["eigenvalues_tau"])
    assert_spectrum(circ["eigenvalues_t"], [v / 2 for v in tau], tol=TOL)


def test_fig2a_rectilinear_stability(capsys):
    out = run_json(capsys, "stability", "--graph", FIG2, "--alpha", FIG2A, "--json")
    rect = entry(out["equilibria"], "rectilinear")
    assert rect["exists"]
    assert rect["verdict"] == "stable"
    assert rect["neutral_modes"] == 2  # one free cycle ratio (collinear), one branch distance
    alpha = {1: PI / 3, 2: 4 * PI / 3, 3: PI / 3, 4: PI / 6}
    agents = rect["agents"]
    rt = {lab: agents[str(lab)]["rho_tilde"] for lab in alpha}
    assert rt[1] == 1.0
    assert all(v > 0 for v in rt.values())
    assert abs(sum(rt[i] * np.exp(1j * alpha[i]) for i in (1, 2, 3))) <= TOL
    for lab, a in alpha.items():
        assert same_angle(agents[str(lab)]["theta"], PI + a)
    # collinear 3-cycle: transverse eigenvalue -sum cos(alpha_i)/rho_tilde_i, 0 along the family
    transverse = -sum(math.cos(alpha[i]) / rt[i] for i in (1, 2, 3))
    assert_spectrum(agents["1"]["eigenvalues_tau"], [0.0, transverse])
    assert_spectrum(agents["4"]["eigenvalues_tau"], [0.0, -math.cos(alpha[4]) / rt[4]])


@pytest.mark.parametrize(
    ("graph", "reference"),
    [("1>2,2>3,3>1,4>1", 1), ("2>3,3>1,1>2,4>1", 2), ("4>1,3>1,1>2,2>3", 3)],
)
def test_reference_arc_is_the_first_given_cycle_arc(capsys, graph, reference):
    alpha = ",".join(f"{lab}={a!r}" for lab, a in FIG2B_ALPHA.items())
    out = run_json(capsys, "stability", "--graph", graph, "--alpha", alpha, "--json")
    assert out["graph"] == graph
    circ = entry(out["equilibria"], "circling")
    a_ref = FIG2B_ALPHA[reference]
    for lab, a in FIG2B_ALPHA.items():
        st_ = circ["agents"][str(lab)]
        assert st_["rho_tilde"] == pytest.approx(math.sin(a) / math.sin(a_ref), rel=TOL)
    assert circ["agents"][str(reference)]["lag_ref"] == pytest.approx(0.0, abs=TOL)
    assert_spectrum(circ["agents"]["4"]["eigenvalues_tau"], branch_eigenvalues(a_ref, PI / 6))
    # tau = t / rho_ref, so every eigenvalue is the Fig 2b one (reference 1) times
    # rho_ref / rho_12 = sin(a_ref) / sin(a_1)
    fig2b = run_json(capsys, "stability", "--graph", FIG2, "--alpha", FIG2B, "--json")
    scale = math.sin(a_ref) / math.sin(PI / 3)
    base = as_complex(entry(fig2b["equilibria"], "circling")["eigenvalues_tau"])
    assert_spectrum(circ["eigenvalues_tau"], [scale * v for v in base])


@pytest.mark.parametrize(("alpha_c", "verdict"), [(0.4, "stable"), (2.0, "unstable")])
def test_named_labels_are_kept(capsys, alpha_c, verdict):
    alpha = f"a=pi/3,b=2*pi/3,c={alpha_c}"
    out = run_json(capsys, "stability", "--graph", "a>b,b>a,c>a", "--alpha", alpha, "--json")
    assert out["graph"] == "a>b,b>a,c>a"
    assert list(out["alpha"]) == ["a", "b", "c"]
    circ = entry(out["equilibria"], "circling")
    assert list(circ["agents"]) == ["a", "b", "c"]
    assert [circ["agents"][x]["pursues"] for x in "abc"] == ["b", "a", "a"]
    # Prop 4.1(a): circling stable iff cos(alpha_3) > 0
    assert circ["verdict"] == verdict
    assert_spectrum(circ["agents"]["c"]["eigenvalues_tau"], branch_eigenvalues(PI / 3, alpha_c))
    assert circ["agents"]["c"]["rho_tilde"] == pytest.approx(math.sin(alpha_c) / math.sin(PI / 3))


def test_verify_confirms_fig2b(capsys):
    argv = ["equilibria", "--graph", FIG2, "--alpha", FIG2B, "--verify", "--json"]
    eqs = run_json(capsys, *argv)["equilibria"]
    assert any(e["exists"] for e in eqs)
    for e in eqs:
        if e["exists"]:
            assert e["verification"]["ok"] is True
        else:
            assert "verification" not in e


# --- equilibria and stability on random graphs --------------------------------------------


def oracle(arcs, alpha):
    """The corrected existence rules and values for a connected graph, from scratch.

    Returns (reference agent, cycle, [(kind, k, exists, tau, values)]), where values maps
    label -> (theta, rho_tilde, lag or None), in cbopt's order of equilibria.
    """
    target = dict(arcs)
    seen, v = [], arcs[0][0]
    while v not in seen:
        seen.append(v)
        v = target[v]
    on_cycle = set(seen[seen.index(v) :])
    ref = next(p for p, _ in arcs if p in on_cycle)
    cycle = [ref]
    while target[cycle[-1]] != ref:
        cycle.append(target[cycle[-1]])
    a = {lab: wrap(x) for lab, x in alpha.items()}
    m, total = len(cycle), sum(a[i] for i in cycle)
    ang = sorted(a[i] % (2 * PI) for i in cycle)
    gap = max(np.diff([*ang, ang[0] + 2 * PI]))
    out = [("rectilinear", None, gap < PI, None, {})]
    s = {i: math.sin(a[i]) for i in a}
    k = round(total / PI)
    exists = all(s[i] * s[ref] > 0 for i in a) and abs(total - k * PI) < 1e-9
    values = {i: (PI - a[i], s[i] / (s[ref] or math.nan), 2 * abs(a[i])) for i in a}
    out.append(("circling", abs(k) if exists else None, exists, 0.0, values))
    for kk in range(m):
        tau = (total - kk * PI) / m
        s = {i: math.sin(a[i] - tau) for i in a}
        exists = all(s[i] * s[ref] > 0 for i in a)
        values = {i: (PI - a[i] + 2 * tau, s[i] / (s[ref] or math.nan), None) for i in a}
        out.append(("pure_shape", kk, exists, tau, values))
    return ref, cycle, out, gap


def generic(ref, cycle, expected, gap, alpha):
    """Reject cases within 1e-3 of an existence boundary; return the oracle's answer."""
    for _, _, _, tau, _ in expected[1:]:
        assume(all(abs(math.sin(wrap(a) - tau)) > 1e-3 for a in alpha.values()))
    assume(abs(gap - PI) > 1e-3)
    total = sum(wrap(alpha[i]) for i in cycle)
    assume(expected[1][2] or abs(total - round(total / PI) * PI) > 1e-6)
    return ref, cycle, expected


@st.composite
def cases(draw):
    """A connected graph (cycle, branches, chains) in a random given order, and alphas."""
    m = draw(st.integers(2, 4))
    n = m + draw(st.integers(0, 2))
    names = draw(st.booleans())
    pool = ["a", "b", "x1", "node_2", "Q", "z"] if names else list(range(1, 7))
    labels = draw(st.permutations(pool))[:n]
    arcs = [(labels[i], labels[(i + 1) % m]) for i in range(m)]
    arcs += [(labels[j], draw(st.sampled_from(labels[:j]))) for j in range(m, n)]
    arcs = draw(st.permutations(arcs))
    alpha = {lab: draw(st.floats(-PI + 1e-3, PI)) for lab in labels}
    cycle = labels[:m]
    mode = draw(st.sampled_from(["random", "circling", "rectilinear"]))
    if mode == "circling":  # cycle alphas summing to k pi, all of one sign
        sign = draw(st.sampled_from([1.0, -1.0]))
        alpha = {lab: sign * draw(st.floats(0.05, PI - 0.05)) for lab in labels}
        k = draw(st.integers(1, m - 1))
        alpha[cycle[-1]] = sign * k * PI - sum(alpha[c] for c in cycle[:-1])
    elif mode == "rectilinear":  # bearings spread round the circle (no half-plane if m > 2)
        base = draw(st.floats(-PI, PI))
        for j, lab in enumerate(cycle):
            alpha[lab] = wrap(base + 2 * PI * j / m + draw(st.floats(-0.3, 0.3)))
    return arcs, alpha


@HYPO
@given(cases())
def test_random_graphs_match_the_corrected_conditions(capsys, case):
    arcs, alpha = case
    ref, cycle, expected = generic(*oracle(arcs, alpha), alpha)
    graph = ",".join(f"{p}>{t}" for p, t in arcs)
    text = ",".join(f"{lab}={a!r}" for lab, a in alpha.items())
    out = run_json(capsys, "stability", "--graph", graph, f"--alpha={text}", "--json")
    assert out["graph"] == graph
    assert out["alpha"] == {str(lab): a for lab, a in alpha.items()}  # exact round trip
    got = out["equilibria"]
    assert [(e["kind"], e["k"], e["exists"]) for e in got] == [x[:3] for x in expected]
    target, m = dict(arcs), len(cycle)
    branches = [p for p, _ in arcs if p not in cycle]
    for e, (kind, _, exists, tau, values) in zip(got, expected, strict=True):
        if not exists:
            assert e["reason"] and e["agents"] == {}
            continue
        event(f"{kind} exists, m = {m}, {len(branches)} branch agent(s)")
        assert list(e["agents"]) == [str(p) for p, _ in arcs]
        for lab, st_ in e["agents"].items():
            lab_ = next(p for p, _ in arcs if str(p) == lab)
            assert st_["pursues"] == target[lab_]
        spectrum = as_complex(e["eigenvalues_tau"])
        assert len(spectrum) == 2 * (m - 2) + 2 * len(branches)
        assert e["verdict"] in ("stable", "unstable", "marginal")
        if kind == "rectilinear":
            rt = {p: e["agents"][str(p)]["rho_tilde"] for p in target}
            assert e["neutral_modes"] == m - 3 + len(branches)  # non-collinear cone
            assert rt[ref] == 1.0 and all(v > 0 for v in rt.values())
            assert abs(sum(rt[i] * np.exp(1j * alpha[i]) for i in cycle)) <= TOL * m
            for p in target:
                assert same_angle(e["agents"][str(p)]["theta"], PI + alpha[p])
            for b in branches:
                block = e["agents"][str(b)]["eigenvalues_tau"]
                assert_spectrum(block, [0.0, -math.cos(alpha[b]) / rt[b]])
            continue
        assert e["neutral_modes"] == 0
        assert e["tau"] == pytest.approx(tau, abs=TOL)
        for p, (theta, rho_tilde, lag) in values.items():
            st_ = e["agents"][str(p)]
            assert same_angle(st_["theta"], theta)
            assert st_["rho_tilde"] == pytest.approx(rho_tilde, rel=TOL)
            assert lag is None or abs(wrap(st_["lag"] - lag)) <= TOL
        a_ref = wrap(alpha[ref])
        for b in branches:
            own = branch_eigenvalues(a_ref, wrap(alpha[b]), tau)
            assert_spectrum(e["agents"][str(b)]["eigenvalues_tau"], own)
        if kind == "circling" and m == 2 and branches:
            # a 2-cycle has no cycle modes; branch b is stable iff cos(alpha_b) > 0
            assume(all(abs(math.cos(alpha[b])) > 1e-3 for b in branches))
            stable = all(math.cos(alpha[b]) > 0 for b in branches)
            assert e["verdict"] == ("stable" if stable else "unstable")
        worst = max((v.real for v in spectrum), default=-math.inf)
        if spectrum and abs(worst) > 1e-6:
            assert e["verdict"] == ("stable" if worst < 0 else "unstable")


@settings(HYPO, max_examples=50)  # two CLI runs per example
@given(cases(), st.integers(1, 3))
def test_reference_choice_only_rescales_tau(capsys, case, shift):
    arcs, alpha = case
    ref, cycle, _ = generic(*oracle(arcs, alpha), alpha)
    new_ref = cycle[shift % len(cycle)]
    assume(new_ref != ref)
    reordered = sorted(arcs, key=lambda arc: arc[0] != new_ref)  # its arc given first
    text = ",".join(f"{lab}={a!r}" for lab, a in alpha.items())
    answers = [
        run_json(
            capsys,
            "stability",
            "--graph",
            ",".join(f"{p}>{t}" for p, t in g),
            f"--alpha={text}",
            "--json",
        )["equilibria"]
        for g in (arcs, reordered)
    ]
    for old, new in zip(*answers, strict=True):
        assert (old["kind"], old["k"], old["exists"]) == (new["kind"], new["k"], new["exists"])
        if not old["exists"] or old["kind"] == "rectilinear":
            continue
        event(f"{old['kind']} compared")
        # rho_tilde is relative to the reference arc, tau = t / rho_ref
        scale = old["agents"][str(new_ref)]["rho_tilde"]
        assert new["agents"][str(new_ref)]["rho_tilde"] == pytest.approx(1.0, rel=TOL)
        for lab, st_ in old["agents"].items():
            assert new["agents"][lab]["rho_tilde"] == pytest.approx(
                st_["rho_tilde"] / scale, rel=1e-8
            )
            assert same_angle(new["agents"][lab]["theta"], st_["theta"])
        assert_spectrum(
            new["eigenvalues_tau"], [scale * v for v in as_complex(old["eigenvalues_tau"])]
        )


# --- demo --------------------------------------------------------------------------------


def test_demo_runs_the_four_fig2_scenarios(capsys, tmp_path):
    out = run_json(capsys, "demo", "--out", tmp_path, "--json", "--no-animation")
    outcomes = {s["scenario"]: s["outcome"] for s in out["scenarios"]}
    assert outcomes == {
        "a": "rectilinear",
        "b": "circling",
        "c": "pure_shape",
        "d": "periodic",
    }
    names = ["fig2a.png", "fig2b.png", "fig2c.png", "fig2d.png", "fig2.png"]
    assert sorted(Path(f).name for f in out["files"]) == sorted(names)
    for name in names:
        assert is_png(tmp_path / name)
    assert not (tmp_path / "fig2d.gif").exists()


def test_demo_animates_fig2d(capsys, tmp_path, few_frames):
    argv = ["demo", "--out", tmp_path, "--json", "--t-final", "20", "--plot-time", "5"]
    out = run_json(capsys, *argv)
    gif = tmp_path / "fig2d.gif"
    assert str(gif) in out["files"]
    assert len(few_frames) == 1
    with Image.open(gif) as im:
        assert im.format == "GIF"
        assert im.n_frames == 3


# --- bench -------------------------------------------------------------------------------


def test_bench_quick_writes_its_json(capsys, tmp_path, monkeypatch):
    # The command's plumbing, on two cheap real rows (one with a target, one without):
    # the whole quick bench takes minutes, and its rows are tested in test_bench.py.
    import cbopt.bench
    from cbopt.bench import bench_model_build, bench_rhs_eval

    seen = []

    def section(quick, targets, progress):
        seen.append((quick, dict(targets)))
        return [
            *bench_model_build((60,), repeats=1, target=1e-9, progress=progress),
            *bench_rhs_eval((30,), repeats=1, calls=2, progress=progress),
        ]

    monkeypatch.setattr(cbopt.bench, "SUITES", (section,))
    results, folder = tmp_path / "sub" / "bench.json", tmp_path / "out"
    code, out, err = run(capsys, "bench", "--quick", "--json", results, "--out", folder)
    assert code == 0, err
    assert seen == [(True, cbopt.bench.TARGETS)]
    assert "ratio" in out
    rows = json.loads(results.read_text())
    assert [(row["name"], row["target"]) for row in rows] == [
        ("model_build_rhs", 1e-9),
        ("rhs_eval", None),
    ]
    for row in rows:  # the printed table lists every row
        assert f"| {row['name']} | {row['n']} |" in out, out
    keys = {"name", "baseline", "n", "cbopt_s", "baseline_s", "ratio", "target", "met"}
    for row in rows:
        assert keys <= row.keys()
        assert row["cbopt_s"] > 0 and row["baseline_s"] > 0
        assert row["ratio"] == pytest.approx(row["baseline_s"] / row["cbopt_s"], rel=1e-12)
        checks = []
        if row["target"] is not None:
            checks.append(row["ratio"] >= row["target"])
        if row.get("budget_s") is not None:
            checks.append(row["cbopt_s"] <= row["budget_s"])
        assert row["met"] == (all(checks) if checks else None)
    assert json.loads((folder / "bench.json").read_text()) == rows
    assert (folder / "bench.md").read_text().startswith("# cbopt bench")
