"""The command line's contract for bad input, for every verb.

Bad input exits 2 with at most 3 lines on stderr naming what to change, no
traceback, no hang, and is refused *before any work*: the tests replace the
functions that do the work (simulation, sweeps, placement, spectra, study runs)
by ones that fail if called, and check that no output file appears. Most cases
run in-process through `cbopt.cli.main`; a few run the real entry point in a
subprocess (no traceback there either). Known bad input must be a `CBoptError`:
anything else reaching `main` is reported as a one-line internal error, exit 1.
"""

import math
import os
import subprocess
import sys

import numpy as np
import pytest

import cbopt.cli.common as cli_common
from cbopt import cb_system
from cbopt.cli import main
from cbopt.continuation import BISECT_STEPS, _bisect
from cbopt.errors import CBoptError, GraphError, SimulationError
from cbopt.graph import PursuitGraph, parse_label
from cbopt.simulate import RK4_STABILITY, STIFF_LIMIT, check_method, simulate

FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = "pi/3,pi/4,5*pi/12,pi/6"
SYS = ["--graph", FIG2, "--alpha", FIG2B]
SIM = ["simulate", *SYS, "--t-final", "5"]
WORK = [  # (module, name): every function that starts real work
    ("cbopt.schedule", "simulate_schedule"),
    ("cbopt.simulate", "simulate"),
    ("cbopt.continuation", "sweep_alpha"),
    ("cbopt.stability", "stability_all"),
    ("cbopt.equilibria", "equilibria"),
    ("cbopt.placement", "cover"),
    ("cbopt.placement", "place_agent"),
    ("cbopt.placement", "place_agents"),
    ("cbopt.periodic", "phase_portrait"),
    ("cbopt.paper", "periodic_figures"),
    ("cbopt.demo", "run_scenario"),
    ("cbopt.study", "run_study"),
    ("cbopt.study", "export_study"),
    ("cbopt.study", "write_report"),
]


@pytest.fixture
def no_work(monkeypatch):
    """Make every work function fail: an error must come before any of them."""
    import importlib

    def started(*args, **kwargs):
        raise AssertionError("work started before the input was checked")

    for module, name in WORK:
        monkeypatch.setattr(importlib.import_module(module), name, started)


def run(capsys, argv):
    """``cbopt argv`` in-process: (exit code, stdout, stderr)."""
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:  # argparse
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_refused(capsys, argv, fragment, folder=None):
    """Exit 2, at most 3 short lines naming the problem, nothing written to `folder`."""
    code, _, err = run(capsys, argv)
    assert code == 2, (code, err)
    assert "Traceback" not in err and "internal error" not in err, err
    lines = err.strip().splitlines()
    assert 1 <= len(lines) <= 3 and all(len(line) <= 400 for line in lines), err
    assert lines[0].startswith("cbopt: error:"), err
    assert fragment.lower() in err.lower(), err
    if folder is not None:
        assert not any(folder.iterdir()), list(folder.iterdir())
    return err


# --- output paths: checked first, by one helper -------------------------------------------

OUTPUTS = {
    "plot suffix": (["--plot", "{dir}/out.xyz"], ".xyz"),
    "animation suffix": (["--animate", "{dir}/out.mp4"], ".mp4"),
    "empty plot name": (["--plot", ""], "--plot"),
    "plot is a folder": (["--plot", "{dir}"], "folder"),
    "plot under a file": (["--plot", "{file}/x.png"], "not a folder"),
}


@pytest.mark.parametrize(("extra", "fragment"), OUTPUTS.values(), ids=OUTPUTS)
def test_simulate_outputs_are_checked_before_the_run(capsys, tmp_path, no_work, extra, fragment):
    out, blocker = tmp_path / "out", tmp_path / "afile"
    out.mkdir()
    blocker.write_text("")
    extra = [e.format(dir=out, file=blocker) for e in extra]
    assert_refused(capsys, [*SIM, *extra], fragment, out)


VERB_OUTPUTS = {
    "stability report folder": (["stability", *SYS, "--report", "{dir}"], "folder"),
    "stability report suffix": (["stability", *SYS, "--report", "{dir}/r.txt"], ".md"),
    "locus plot suffix": (["locus", *SYS, "--agent", "4", "--plot", "{dir}/l.jpg"], ".jpg"),
    "portrait folder": (["periodic", "--portrait", "{dir}"], "folder"),
    "figures on a file": (["periodic", "--figures", "{file}"], "is a file"),
    "demo out on a file": (["demo", "--out", "{file}"], "is a file"),
    "bench json folder": (["bench", "--json", "{dir}"], "folder"),
    "study results on a file": (["study", "status", "{study}", "--results", "{file}"], "file"),
    "study run results on a file": (["study", "run", "{study}", "--results", "{file}"], "file"),
}


@pytest.mark.parametrize(("argv", "fragment"), VERB_OUTPUTS.values(), ids=VERB_OUTPUTS)
def test_every_verb_checks_its_outputs_first(capsys, tmp_path, no_work, argv, fragment):
    out = tmp_path / "out"
    out.mkdir()
    blocker = tmp_path / "afile"
    blocker.write_text("x")
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\ntask = "equilibria"\n[fixed]\ngraph = "1>2,2>1"\nalpha = 1\n')
    argv = [a.format(dir=out, file=blocker, study=study) for a in argv]
    assert_refused(capsys, argv, fragment, out)
    assert blocker.read_text() == "x"


def test_suffixes_match_the_figure_writers():
    from cbopt.plotting._style import FIGURE_SUFFIXES

    assert cli_common.FIGURE_SUFFIXES == FIGURE_SUFFIXES


# --- sizes: estimated up front -------------------------------------------------------------

SIZES = {
    "samples": ([*SIM, "--samples", "1000000000000"], "TiB"),
    "coverage": (["place", *SYS, "--coverage", "100000"], "at most 10000"),
    "locus points": (["locus", *SYS, "--agent", "4", "--points", "1000000000"], "--points"),
    "locus range": (["locus", *SYS, "--agent", "4", "--range=-1e7,1e7"], "2 pi-periodic"),
    "locus two turns": (["locus", *SYS, "--agent", "4", "--range=-2*pi,2*pi"], "one turn"),
    "workers": (["study", "run", "{study}", "--workers", "100000"], "--workers"),
    "stability of 300 agents": (
        ["stability", "--graph", "{cycle300}", "--alpha", "{alpha300}"],
        "302 spectra of 300 agents",
    ),
    "locus of 300 agents": (
        ["locus", "--graph", "{cycle300}", "--alpha", "{alpha300}", "--agent", "1"],
        "361 spectra",
    ),
}


@pytest.mark.parametrize(("argv", "fragment"), SIZES.values(), ids=SIZES)
def test_requests_too_large_are_refused_with_the_estimate(
    capsys, tmp_path, no_work, argv, fragment
):
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\ntask = "equilibria"\n[fixed]\ngraph = "1>2,2>1"\nalpha = 1\n')
    cycle300 = ",".join(f"{i}>{i % 300 + 1}" for i in range(1, 301))
    alpha300 = ",".join(["1.5"] * 300)
    argv = [a.format(study=study, cycle300=cycle300, alpha300=alpha300) for a in argv]
    if argv[0] == "study":
        argv = [*argv, "--results", tmp_path / "r"]
    assert_refused(capsys, argv, fragment)
    assert not (tmp_path / "r").exists()


def test_memory_estimate_is_in_the_message(capsys, no_work):
    err = assert_refused(capsys, [*SIM, "--samples", "1000000000000"], "memory")
    # 1e12 samples of 4 agents' (x, y, phi) in float64 alone are 96e12 bytes = 87 TiB
    shown = float(err.split("about ")[1].split(" TiB")[0])
    assert shown >= 96e12 / 2**40


def test_bisection_is_bounded_on_any_bracket():
    calls = []

    def left_of(a):
        calls.append(a)
        return a < 1e7 + 0.25

    edge = _bisect(left_of, 1e7, 1e7 + 1.0, 1e-10)  # 1e-10 is below the spacing at 1e7
    assert abs(edge - (1e7 + 0.25)) <= 4 * np.spacing(1e7)
    assert len(calls) <= BISECT_STEPS
    assert _bisect(lambda a: True, -1e300, 1e300, 0.0) > 0  # never loops on a zero tolerance


# --- nonsense that used to pass as success -------------------------------------------------

NONSENSE = {
    "rtol inf": ([*SIM, "--rtol", "inf"], "finite"),
    "rtol huge": ([*SIM, "--rtol", "1e10"], "rtol"),
    "atol inf": ([*SIM, "--atol", "inf"], "finite"),
    "atol huge": ([*SIM, "--atol", "1"], "atol"),
    "zero samples": ([*SIM, "--samples", "0"], "--samples"),
    "one sample": ([*SIM, "--samples", "1"], "--samples"),
    "negative seed": ([*SIM, "--seed", "-1"], "--seed"),
    "pure shape k beyond the cycle": (
        ["locus", *SYS, "--agent", "4", "--kind", "pure_shape", "--k", "3"],
        "k = 0..2",
    ),
    "k without pure shape": (["locus", *SYS, "--agent", "4", "--k", "1"], "--kind pure_shape"),
    "rk unstable": (["simulate", *SYS, "--method", "rk", "--mu", "1e3"], "RK4"),
    "stiff": (["simulate", *SYS, "--mu", "1e6"], "stiff"),
    "stiff join": ([*SIM, "--event", "2:join 5>4 alpha=1 mu=1e9"], "stiff"),
    "huge alpha": (["equilibria", "--graph", "1>2,2>1", "--alpha", "1e300,2"], "periodic"),
    "infinite tol": (["stability", *SYS, "--tol", "inf"], "--tol"),
    "negative rho0": (["periodic", "--rho0", "-1"], "--rho0"),
    "huge margin": (["place", *SYS, "--add", "5:lag=1", "--min-margin", "1e300"], "O(1)"),
    "huge lag": (["place", *SYS, "--add", "5:lag=1e300"], "periodic"),
}


@pytest.mark.parametrize(("argv", "fragment"), NONSENSE.values(), ids=NONSENSE)
def test_nonsense_is_refused_before_any_work(capsys, no_work, argv, fragment):
    assert_refused(capsys, argv, fragment)


def test_a_locus_that_exists_nowhere_is_an_error_not_an_empty_result(capsys):
    # Fig 2b's cycle sums to pi, so tau_0 = pi/3 = alpha_1: sin(alpha_1 - tau_0) = 0
    argv = ["locus", *SYS, "--agent", "4", "--kind", "pure_shape", "--k", "0", "--points", "5"]
    assert_refused(capsys, argv, "exists nowhere")


def test_huge_rho0_is_refused_not_a_nan_success(capsys):
    assert_refused(capsys, ["periodic", "--rho0", "1e308"], "too large")


def test_rk4_limit_lies_inside_its_stability_region():
    def amplification(z):  # RK4 on y' = lambda y, z = h lambda
        return abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24)

    assert amplification(-RK4_STABILITY) < 1 < amplification(-2.8)


def test_rk4_within_the_limit_agrees_with_cvodes():
    # h = 0.1 / 20 = 0.005: mu = 450 is h mu = 2.25, accepted, and still a solution
    s = cb_system(FIG2, [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6], mu=[450.0] * 4)
    from cbopt import random_state

    x0, t = random_state(s.graph, seed=0), np.linspace(0.0, 4.0, 41)
    rk = simulate(s, x0, t, method="rk")
    cv = simulate(s, x0, t, rtol=1e-10, atol=1e-12)
    assert rk.status == cv.status == "success"
    assert np.max(np.abs(rk.states[-1, :, :2] - cv.states[-1, :, :2])) < 1e-2
    with pytest.raises(SimulationError, match="RK4"):
        check_method([600.0], t, method="rk")  # h mu = 3


def test_stiffness_limit_is_on_mu_times_the_duration():
    check_method([STIFF_LIMIT / 100], [0.0, 100.0])
    with pytest.raises(SimulationError, match="stiff"):
        check_method([STIFF_LIMIT / 100], [0.0, 100.1])


# --- one label parser --------------------------------------------------------------------

LABELS = {
    "graph": (["equilibria", "--graph", "1>٤,٤>1", "--alpha", "1,2"], "٤"),
    "event": ([*SIM, "--event", "2:lose ٤"], "٤"),
    "event superscript": ([*SIM, "--event", "4:lose ²"], "²"),
    "alpha key": (["equilibria", *SYS[:2], "--alpha", "1=1,2=1,3=1,٤=1"], "٤"),
    "locus agent": (["locus", *SYS, "--agent", "٤"], "٤"),
    "periodic agent": (["periodic", "--agent", "٣"], "٣"),
    "place add": (["place", *SYS, "--add", "٥:lag=1"], "٥"),
    "place parent": (["place", *SYS, "--add", "5:lag=1", "--parent", "5>١"], "١"),
    "seed digits": ([*SIM, "--seed", "٤"], "--seed"),
    "duplicate add": (["place", *SYS, "--add", "5:lag=1", "--add", "05:lag=2"], "twice"),
    "duplicate alpha key": (["equilibria", *SYS[:2], "--alpha", "1=1,01=1,2=1,3=1"], "twice"),
}


@pytest.mark.parametrize(("argv", "fragment"), LABELS.values(), ids=LABELS)
def test_every_label_is_read_by_one_parser(capsys, no_work, argv, fragment):
    assert_refused(capsys, argv, fragment)


@pytest.mark.parametrize("text", ["٤", "²", "4.0", "-1", "", "4 5", "a b"])
def test_parse_label_refuses_what_graphs_refuse(text):
    with pytest.raises(GraphError):
        parse_label(text)
    with pytest.raises(GraphError):
        PursuitGraph.from_string(f"1>{text},{text}>1")


def test_parse_label_reads_what_graphs_read():
    g = PursuitGraph.from_string("04>b_1,b_1>04")
    assert [parse_label(t) for t in (" 4", "04", "b_1")] == [4, 4, "b_1"]
    assert g.labels == (4, "b_1")


# --- short messages -----------------------------------------------------------------------


def test_a_10000_agent_mismatch_is_one_short_line(capsys, no_work):
    n = 10_000
    graph = ",".join(f"{i}>{i % n + 1}" for i in range(1, n + 1))
    err = assert_refused(
        capsys, ["equilibria", "--graph", graph, "--alpha", ",".join(["1"] * (n - 1))], "10000"
    )
    assert len(err) < 400


def test_unknown_agent_among_10000_is_short(capsys, no_work):
    n = 10_000
    graph = ",".join(f"{i}>{i % n + 1}" for i in range(1, n + 1))
    alpha = ",".join(f"{i}=1" for i in range(2, n + 2))
    assert_refused(capsys, ["equilibria", "--graph", graph, "--alpha", alpha], "10000 agents")


def _failing(monkeypatch, exc):
    """Make `cbopt equilibria` raise `exc` where it reads its system."""

    def fail(args):
        raise exc

    monkeypatch.setattr("cbopt.cli.analysis.system_from_args", fail)


def test_main_shortens_any_message(capsys, monkeypatch):
    _failing(monkeypatch, CBoptError("x" * 60_000 + "\nsecond line\nthird\nfourth"))
    err = assert_refused(capsys, ["equilibria", *SYS], "xxx")
    assert len(err.strip().splitlines()) == 1


# --- unexpected errors: one line, exit 1 -------------------------------------------------


@pytest.mark.parametrize("exc", [ValueError("boom"), TypeError("boom"), KeyError("boom")])
def test_an_unexpected_exception_is_one_line_internal_error(capsys, monkeypatch, exc):
    monkeypatch.delenv("CBOPT_DEBUG", raising=False)
    _failing(monkeypatch, exc)
    code, _, err = run(capsys, ["equilibria", *SYS])
    assert code == 1
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "internal error" in lines[0] and "CBOPT_DEBUG=1" in lines[0]
    assert type(exc).__name__ in lines[0] and "Traceback" not in err


def test_cbopt_debug_shows_the_traceback(monkeypatch):
    monkeypatch.setenv("CBOPT_DEBUG", "1")
    _failing(monkeypatch, ValueError("boom"))
    with pytest.raises(ValueError, match="boom"):
        main(["equilibria", *SYS])


def test_memory_error_is_bad_input(capsys, monkeypatch):
    _failing(monkeypatch, MemoryError())
    assert_refused(capsys, ["equilibria", *SYS], "out of memory")


# --- study verbs --------------------------------------------------------------------------


def test_scheduler_address_is_checked_before_anything(capsys, tmp_path, no_work):
    study = tmp_path / "s.toml"
    study.write_text('name = "s"\ntask = "equilibria"\n[fixed]\ngraph = "1>2,2>1"\nalpha = 1\n')
    argv = ["study", "run", study, "--scheduler", "not a url", "--results", tmp_path / "r"]
    assert_refused(capsys, argv, "tcp://HOST:PORT")
    assert not (tmp_path / "r").exists()


# --- the real entry point ------------------------------------------------------------------


def _cbopt(*argv, timeout=60):
    env = dict(os.environ, MPLBACKEND="Agg")
    env.pop("CBOPT_DEBUG", None)
    return subprocess.run(
        [sys.executable, "-m", "cbopt.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=env,
    )


def test_entry_point_prints_no_traceback(tmp_path):
    proc = _cbopt(*SIM, "--plot", tmp_path / "out.xyz", "--event", "2:lose ²")
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr and len(proc.stderr.splitlines()) == 1
    assert not any(tmp_path.iterdir())
