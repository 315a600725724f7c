"""Study inputs meet the command line's contract: refused at load or planning.

Every bad value of a study file (non-finite, out of range, a sweep too large to
build, nesting too deep, a file that is no regular file) exits 2 with one line
naming the file and the key path, before any case runs or any store is created;
`study export` / `study report` of a study without results say so instead of
writing empty files. The FIFO and ``/dev/zero`` cases run in a subprocess with a
timeout (a regression there would hang, not fail).
"""

import os
import subprocess
import sys

import pytest

from cbopt.cli import main
from cbopt.study import StudyError, load_study, plan_study

HEAD = 'name = "s"\ntask = "simulate"\n'
FIXED = '[fixed]\ngraph = "1>2,2>1"\nalpha = [1.0, 2.5]\nt_final = 2\n'


@pytest.fixture
def no_run(monkeypatch):
    """A study that reaches the runner fails the test (errors must come first)."""

    def started(*args, **kwargs):
        raise AssertionError("the study started before its values were checked")

    monkeypatch.setattr("cbopt.study.run_study", started)


def run(capsys, argv):
    try:
        code = main([str(a) for a in argv])
    except SystemExit as exc:
        code = exc.code
    out, err = capsys.readouterr()
    return code, out, err


def assert_refused(capsys, argv, fragment):
    code, _, err = run(capsys, argv)
    assert code == 2, (code, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("cbopt: error:"), err
    assert "Traceback" not in err and len(lines[0]) <= 400, err
    assert fragment in err, err
    return err


BAD_VALUES = {
    "alpha nan": ("[fixed]\ngraph = '1>2,2>1'\nalpha = [1.0, nan]\n", "fixed.alpha: entry 1"),
    "alpha inf table": ("[fixed]\ngraph = '1>2,2>1'\nalpha = {1 = 1.0, 2 = inf}\n", "agent 2"),
    "mu inf": (FIXED + "mu = inf\n", "fixed.mu: expected a finite number"),
    "mu per agent zero": (FIXED + '"mu.2" = 0.0\n', "fixed.mu.2: mu must be > 0"),
    "t_final inf": (FIXED.replace("t_final = 2", "t_final = inf"), "fixed.t_final"),
    "t_final huge": (FIXED.replace("t_final = 2", "t_final = 1e9"), "t_final must be <= 1e+06"),
    "samples negative": (FIXED + "samples = -5\n", "fixed.samples: samples must be >= 2"),
    "seed negative": (FIXED + "seed = -1\n", "fixed.seed: seed must be >= 0"),
    "collision distance inf": (FIXED + "collision_distance = inf\n", "fixed.collision_distance"),
    "rtol huge": (FIXED + "rtol = 1e10\n", "fixed.rtol: rtol must be <= 0.01"),
    "rtol expression": (FIXED + 'rtol = "1e300*1e300"\n', "fixed.rtol"),
    "variable overflow": (FIXED + '"var.s" = "1e308*10"\n', "fixed.var.s"),
    "tiny override": (FIXED + "[tiny.fixed]\nt_final = inf\n", "tiny.fixed.t_final"),
    "sweep value": (FIXED + "[sweep.grid]\nseed = [0, -1]\n", "sweep.grid.seed[1]"),
    "sweep range": (FIXED + '[sweep.grid]\nseed = "range(0, 1000000000)"\n', "1000000000 values"),
    "sweep linspace": (
        FIXED + '[sweep.grid]\n"mu.1" = "linspace(1, 2, 1000000000)"\n',
        "sweep.grid.mu.1: linspace count must be in 1..5000000",
    ),
    "random seeds": (
        FIXED + '[sweep.random]\nn = 3\nseed = "integers(-5, 0)"\n',
        "sweep.random.seed: seed must be >= 0",
    ),
    "case value": (FIXED + "[[sweep.cases]]\nseed = -2\n", "sweep.cases[0].seed"),
    "stiff": (FIXED.replace("t_final = 2", "t_final = 200") + "mu = 1e6\n", "too stiff"),
    "rk unstable": (FIXED + 'method = "rk"\nmu = 1e4\n', "RK4"),
    "non-ascii integer": (
        FIXED + '[sweep.grid]\nseed = "range(0, ٤)"\n',
        "unexpected character '٤'",
    ),
}


@pytest.mark.parametrize(("body", "fragment"), BAD_VALUES.values(), ids=BAD_VALUES)
def test_bad_values_are_refused_before_anything_runs(capsys, tmp_path, no_run, body, fragment):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + body)
    results = tmp_path / "r"
    err = assert_refused(capsys, ["study", "run", path, "--results", results], fragment)
    assert err.startswith(f"cbopt: error: {path}: "), err
    assert not results.exists()  # no store, no manifest


def test_cases_too_large_for_memory_are_refused(capsys, tmp_path, no_run, monkeypatch):
    monkeypatch.setattr("cbopt._limits.memory_budget", lambda: 2**20)  # 1 MiB here
    path = tmp_path / "s.toml"
    path.write_text(HEAD + FIXED + "[sweep.grid]\nsamples = [100, 10000]\n")
    # 10000 samples of 2 agents: 10000 * (12 * 24 * 2 + 200) bytes = 7.4 MiB > 1 MiB
    argv = ["study", "run", path, "--results", tmp_path / "r"]
    assert_refused(capsys, argv, "10000 samples needs about 7.4 MiB of memory")
    assert not (tmp_path / "r").exists()


def test_tiny_overrides_are_checked(capsys, tmp_path, no_run):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + FIXED + "[tiny.fixed]\nt_final = 1e9\n")
    for tiny in ([], ["--tiny"]):  # a literal: refused whenever the file is read
        argv = ["study", "run", path, *tiny, "--results", tmp_path / "r"]
        assert_refused(capsys, argv, "tiny.fixed.t_final: t_final must be <= 1e+06")
    path.write_text(HEAD + FIXED + '[tiny.fixed]\nt_final = "1e9"\n')
    assert plan_study(load_study(path)).cases  # an expression: the full study is fine
    argv = ["study", "run", path, "--tiny", "--results", tmp_path / "r"]
    assert_refused(capsys, argv, "tiny.fixed.t_final: t_final must be <= 1e+06")
    assert not (tmp_path / "r").exists()


def test_nan_and_inf_never_reach_a_case_id(tmp_path):
    for value in ("nan", "inf", "-inf"):
        path = tmp_path / f"{value}.toml"
        path.write_text(HEAD + FIXED + f'[sweep.grid]\n"alpha.1" = [{value}]\n')
        with pytest.raises(StudyError, match=r"sweep\.grid\.alpha\.1"):
            plan_study(load_study(path))


def test_deep_nesting_is_refused(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + "x = " + "[" * 5000 + "]" * 5000 + "\n")
    assert_refused(capsys, ["study", "status", path, "--results", tmp_path / "r"], "nested")
    path.write_text(HEAD + "[" + ".".join(["a"] * 100) + "]\n")
    assert_refused(capsys, ["study", "status", path, "--results", tmp_path / "r"], "nested")


def test_oversized_file_is_refused_unread(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + "# " + "x" * 2_000_000 + "\n")
    assert_refused(capsys, ["study", "status", path], "at most 1000000 bytes")


def test_a_folder_is_not_a_study(capsys, tmp_path):
    assert_refused(capsys, ["study", "status", tmp_path], "a folder")


# --- no results yet --------------------------------------------------------------------


@pytest.mark.parametrize("verb", [["export", "--format", "csv"], ["report"]])
def test_export_and_report_without_results_say_so(capsys, tmp_path, verb):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + FIXED)
    results = tmp_path / "r"
    err = assert_refused(
        capsys, ["study", verb[0], path, *verb[1:], "--results", results], "no results at"
    )
    assert str(results / "s" / "store.sqlite") in err and "cbopt study run" in err
    assert not results.exists()


def test_export_points_at_the_tiny_results(capsys, tmp_path):
    path = tmp_path / "s.toml"
    path.write_text(HEAD + FIXED)
    results = tmp_path / "r"
    code, _, err = run(
        capsys, ["study", "run", path, "--tiny", "--executor", "serial", "--results", results]
    )
    assert code == 0, err
    err = assert_refused(
        capsys,
        ["study", "export", path, "--format", "csv", "--results", results],
        "with --tiny are at",
    )
    assert not (results / "s").exists()


# --- files that would hang ---------------------------------------------------------------


def _cbopt(*argv):
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        [sys.executable, "-m", "cbopt.cli", *map(str, argv)],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )


@pytest.mark.skipif(not hasattr(os, "mkfifo"), reason="needs FIFOs")
def test_fifo_and_dev_zero_are_refused_without_reading(tmp_path):
    fifo = tmp_path / "study.toml"
    os.mkfifo(fifo)
    for argv in (["study", "status", fifo], ["study", "run", "/dev/zero"]):
        proc = _cbopt(*argv, "--results", tmp_path / "r")
        assert proc.returncode == 2, proc.stderr
        assert "not a regular file" in proc.stderr and len(proc.stderr.splitlines()) == 1
        assert "Traceback" not in proc.stderr
    assert not (tmp_path / "r").exists()
