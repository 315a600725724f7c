"""The exported C controller: compiled with gcc, loaded by ctypes, against the Python model."""

import ctypes
import json
import math
import shutil
import subprocess

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt import cb_system
from cbopt.cli import main
from cbopt.export import CFLAGS, ERROR_CODES, agent_law, export_controller
from cbopt.initial import random_state
from cbopt.models import model_for

FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = "pi/3,pi/4,5*pi/12,pi/6"
SYSTEM = cb_system(FIG2, [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6], mu=1.0)
GCC = shutil.which("gcc")
needs_gcc = pytest.mark.skipif(GCC is None, reason="gcc is not installed")
P3 = ctypes.POINTER(ctypes.c_double)
BATCH = r"""
#include "cb_controller.h"
/* test driver: every agent of `count` full states x[count][CB_N_AGENTS][3] */
int cb_batch(int count, const double *x, double *u) {
    int k, i, code;
    for (k = 0; k < count; ++k)
        for (i = 0; i < CB_N_AGENTS; ++i) {
            const double *s = x + 3 * CB_N_AGENTS * k;
            code = cb_turn_rate(i, s + 3 * i, s + 3 * cb_target_index(i), u + CB_N_AGENTS * k + i);
            if (code != CB_OK) return code;
        }
    return CB_OK;
}
/* test driver: cb_turn_rate_params on `count` rows */
int cb_batch_params(int count, const double *own, const double *target, const double *alpha,
                    const double *mu, double *u) {
    int k, code;
    for (k = 0; k < count; ++k) {
        code = cb_turn_rate_params(own + 3 * k, target + 3 * k, alpha[k], mu[k], u + k);
        if (code != CB_OK) return code;
    }
    return CB_OK;
}
"""


def _system(mu=(0.7, 1.0, 1.3, 2.0)):
    return cb_system(FIG2, list(SYSTEM.alpha), mu=list(mu))


@pytest.fixture(scope="module")
def lib(tmp_path_factory):
    """The exported controller of `_system()`, compiled as a shared library."""
    if GCC is None:
        pytest.skip("gcc is not installed")
    folder = tmp_path_factory.mktemp("ctrl")
    export_controller(_system(), folder)
    so = folder / "libcb.so"
    (folder / "batch.c").write_text(BATCH)
    sources = [str(folder / "cb_controller.c"), str(folder / "batch.c")]
    cmd = [GCC, *CFLAGS, "-fPIC", "-shared", *sources, "-lm", "-o", str(so)]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    c = ctypes.CDLL(str(so))
    c.cb_turn_rate.argtypes = [ctypes.c_int, P3, P3, P3]
    c.cb_turn_rate_params.argtypes = [P3, P3, ctypes.c_double, ctypes.c_double, P3]
    c.cb_target_index.argtypes = [ctypes.c_int]
    c.cb_agent_label.argtypes = [ctypes.c_int]
    c.cb_agent_label.restype = ctypes.c_char_p
    c.cb_batch.argtypes = [ctypes.c_int, P3, P3]
    c.cb_batch_params.argtypes = [ctypes.c_int, P3, P3, P3, P3, P3]
    return c


def _ptr(a):
    return a.ctypes.data_as(P3)


def _c_turn_rate(c, agent, own, target):
    u = np.array([np.nan])
    code = c.cb_turn_rate(agent, _ptr(own), _ptr(target), _ptr(u))
    assert code == 0
    return u[0]


@needs_gcc
def test_compiles_cleanly_and_the_example_runs(tmp_path):
    export_controller(SYSTEM, tmp_path)
    exe = tmp_path / "example"
    cmd = [GCC, *CFLAGS, "example.c", "cb_controller.c", "-lm", "-o", str(exe)]
    build = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    out = subprocess.run([str(exe)], capture_output=True, text=True, check=True).stdout
    lines = out.strip().splitlines()
    # the example's state: agent i at (i, 0.5 (i mod 2)), heading 0.3 i
    x = np.array([[i, 0.5 * (i % 2), 0.3 * i] for i in range(4)]).ravel()
    u = np.asarray(model_for(SYSTEM.graph).controls(x, [*SYSTEM.alpha, *SYSTEM.mu])).ravel()
    for i, line in enumerate(lines[:4]):
        label, value = line.split(": u = ")
        assert label == f"agent {i + 1}"
        assert float(value) == pytest.approx(u[i], rel=1e-13, abs=1e-13)
    assert lines[4] == "bad index: error 1"


def test_no_allocation_and_only_libm(tmp_path):
    export_controller(SYSTEM, tmp_path)
    text = (tmp_path / "cb_controller.c").read_text()
    includes = {line.split()[1] for line in text.splitlines() if line.startswith("#include")}
    assert includes == {'"cb_controller.h"', "<math.h>"}
    for word in ("malloc", "calloc", "realloc", "free(", "alloca"):
        assert word not in text


def test_ten_thousand_random_states_match_the_model(lib):
    rng = np.random.default_rng(7)
    system, n, count = _system(), 4, 10_000
    xs = (
        np.column_stack(
            [
                rng.uniform(-5, 5, (count, n)),
                rng.uniform(-5, 5, (count, n)),
                rng.uniform(-7, 7, (count, n)),
            ]
        )
        .reshape(count, 3, n)
        .transpose(0, 2, 1)
        .reshape(count, 3 * n)
    )
    p = np.tile(np.r_[system.alpha, system.mu], (count, 1))
    u_py = np.asarray(model_for(system.graph).controls.map(count)(xs.T, p.T))  # (n, count)
    u_c = np.empty((count, n))
    assert lib.cb_batch(count, _ptr(np.ascontiguousarray(xs)), _ptr(u_c)) == 0
    u_c = u_c.T
    assert np.all(np.abs(u_c - u_py) <= 1e-12 * np.maximum(1.0, np.abs(u_py)))


def test_parameters_passed_at_run_time_match_the_law(lib):
    rng = np.random.default_rng(3)
    count = 10_000
    own, target = rng.uniform(-3, 3, (count, 3)), rng.uniform(-3, 3, (count, 3))
    alpha, mu = rng.uniform(-math.pi, math.pi, count), rng.uniform(0.01, 5, count)
    u_py = np.asarray(agent_law().map(count)(own.T, target.T, alpha, mu)).ravel()
    u_c = np.empty(count)
    args = [_ptr(np.ascontiguousarray(a)) for a in (own, target, alpha, mu)]
    assert lib.cb_batch_params(count, *args, _ptr(u_c)) == 0
    assert np.all(np.abs(u_c - u_py) <= 1e-12 * np.maximum(1.0, np.abs(u_py)))


def test_error_codes_leave_u_untouched(lib):
    code = {name: value for value, name in ERROR_CODES.items()}
    own, target, u = np.array([0.0, 0.0, 0.1]), np.array([1.0, 2.0, 0.3]), np.array([42.0])
    assert lib.cb_turn_rate(-1, _ptr(own), _ptr(target), _ptr(u)) == code["CB_ERR_AGENT"]
    assert lib.cb_turn_rate(4, _ptr(own), _ptr(target), _ptr(u)) == code["CB_ERR_AGENT"]
    same = np.array([0.0, 0.0, 2.0])
    assert lib.cb_turn_rate(0, _ptr(own), _ptr(same), _ptr(u)) == code["CB_ERR_COINCIDENT"]
    bad = np.array([np.nan, 0.0, 0.0])
    assert lib.cb_turn_rate(0, _ptr(bad), _ptr(target), _ptr(u)) == code["CB_ERR_NOT_FINITE"]
    assert lib.cb_turn_rate(0, None, _ptr(target), _ptr(u)) == code["CB_ERR_NULL"]
    assert u[0] == 42.0
    assert [lib.cb_target_index(i) for i in (-1, 0, 1, 2, 3, 4)] == [-1, 1, 2, 0, 0, -1]
    assert [lib.cb_agent_label(i) for i in (0, 3, 4)] == [b"1", b"4", None]


def _rhs_from_c(c, n, targets):
    """The closed loop with every u from the compiled controller."""

    def rhs(_t, x):
        s = np.ascontiguousarray(x.reshape(n, 3))
        u = np.array([_c_turn_rate(c, i, s[i], s[targets[i]]) for i in range(n)])
        return np.column_stack([np.cos(s[:, 2]), np.sin(s[:, 2]), u]).ravel()

    return rhs


@needs_gcc
def test_closed_loop_from_c_matches_cbopt_simulate(lib, capsys):
    system, t_final = _system(), 5.0
    x0 = random_state(system.graph, seed=0)
    tight = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-12}
    from_c = solve_ivp(_rhs_from_c(lib, 4, system.graph.targets), (0, t_final), x0, **tight)
    dyn, p = model_for(system.graph).dynamics, np.r_[system.alpha, system.mu]
    from_model = solve_ivp(lambda _t, x: np.asarray(dyn(x, p)).ravel(), (0, t_final), x0, **tight)
    # same integrator, RHS differing only by rounding: the runs agree far below 1e-9
    assert np.max(np.abs(from_c.y[:, -1] - from_model.y[:, -1])) < 1e-11
    argv = [
        "simulate", "--graph", FIG2, "--alpha", FIG2B, "--mu", "1=0.7,2=1,3=1.3,4=2",
        "--t-final", "5", "--seed", "0", "--rtol", "1e-12", "--atol", "1e-12", "--json",
    ]  # fmt: skip
    assert main(argv) == 0
    final = json.loads(capsys.readouterr().out)["final_state"]
    sim = np.array([final[str(lab)] for lab in system.graph.labels]).ravel()
    assert np.max(np.abs(from_c.y[:, -1] - sim)) < 1e-9


def _run(argv):
    """``cbopt argv`` in-process: the exit code (argparse errors included)."""
    try:
        return main(argv)
    except SystemExit as exc:
        return exc.code


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--graph", "1>2,2>3", "--alpha", "1,1"], "no target"),
        (["--graph", "1>2,2>1", "--alpha", "1,1", "--lang", "rust"], "invalid choice"),
        (["--graph", "1>2,2>1", "--alpha", "1,1", "--mu", "-1"], "mu"),
    ],
)
def test_bad_input_exits_2(tmp_path, capsys, argv, fragment):
    out = tmp_path / "ctrl"
    code = _run(["export-controller", *argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and "Traceback" not in err, err
    assert len(err.strip().splitlines()) <= 3 and not out.exists()


def test_unwritable_out_exits_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code = _run(["export-controller", "--graph", FIG2, "--alpha", FIG2B, "--out", str(blocker)])
    assert code == 2 and "is a file" in capsys.readouterr().err


def test_json_names_the_files_and_the_readme_tables_every_agent(tmp_path, capsys):
    out = tmp_path / "ctrl"
    argv = ["export-controller", "--graph", FIG2, "--alpha", FIG2B, "--mu", "2", "--out", str(out)]
    assert _run([*argv, "--json"]) == 0
    got = json.loads(capsys.readouterr().out)
    assert [p.rsplit("/", 1)[-1] for p in got["files"]] == [
        "cb_controller.h", "cb_controller.c", "README.md", "example.c",
    ]  # fmt: skip
    assert got["agents"] == {"1": 0, "2": 1, "3": 2, "4": 3} and got["lang"] == "c"
    rows = [r for r in (out / "README.md").read_text().splitlines() if r.startswith("| ")][1:]
    for i, row in enumerate(rows):
        cells = [c.strip() for c in row.strip("|").split("|")]
        t = SYSTEM.graph.targets[i]
        assert cells[:3] == [str(i), str(i + 1), f"{t} ({SYSTEM.graph.label(t)})"]
        assert float(cells[3].split()[0]) == SYSTEM.alpha[i] and float(cells[4]) == 2.0
