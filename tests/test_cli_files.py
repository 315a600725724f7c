"""``--graph @FILE``, ``--alpha @FILE``, ``-`` for stdin and ``simulate --initial FILE``.

Checks: a file or stdin gives exactly the answer of the same text on the command
line (one arc per line allowed); ``--initial`` in every format reproduces a Python
`cbopt.simulate` run from the same state bit for bit; bad files exit 2 naming the agent.
"""

import io
import json
import math

import numpy as np
import pytest
from _cli_helpers import assert_bad, run, run_json

from cbopt import cb_system
from cbopt.simulate import simulate

FIG2 = "1>2,2>3,3>1,4>1"
FIG2B = "pi/3,pi/4,5*pi/12,pi/6"
X0 = {1: [0.0, 0.0, 0.3], 2: [1.0, 0.1, 1.2], 3: [0.2, 1.1, 2.5], 4: [-1.0, -0.7, 0.4]}


def test_graph_and_alpha_from_files_match_the_text(capsys, tmp_path):
    graph = tmp_path / "g.txt"
    graph.write_text("# Fig 2b\n1>2\n2>3,\n3>1\n\n4>1  # the branch\n")
    alpha = tmp_path / "a.txt"
    alpha.write_text("1=pi/3\n2=pi/4\n3=5*pi/12\n4=30deg\n")
    direct = run_json(capsys, "stability", "--graph", FIG2, "--alpha", FIG2B)
    from_files = run_json(capsys, "stability", "--graph", f"@{graph}", "--alpha", f"@{alpha}")
    assert from_files == direct


@pytest.mark.parametrize("flag", ["--graph", "--alpha", "--mu"])
def test_stdin_gives_one_value(capsys, monkeypatch, flag):
    values = {"--graph": FIG2, "--alpha": FIG2B, "--mu": "0.5"}
    direct = run_json(capsys, "equilibria", *[x for kv in values.items() for x in kv])
    text = values[flag].replace(",", "\n")
    monkeypatch.setattr("sys.stdin", io.StringIO(text))
    argv = [x for k, v in values.items() for x in (k, "-" if k == flag else v)]
    assert run_json(capsys, "equilibria", *argv) == direct


def test_a_large_graph_from_a_file(capsys, tmp_path):
    n = 3000  # a star on a 2-cycle: far beyond a comfortable command line as text
    graph = tmp_path / "big.txt"
    graph.write_text("1>2\n2>1\n" + "".join(f"{i}>1\n" for i in range(3, n + 1)))
    alpha = tmp_path / "alpha.txt"
    alpha.write_text("\n".join(["1.0", "pi-1", *["0.3"] * (n - 2)]))
    out = run_json(capsys, "equilibria", "--graph", f"@{graph}", "--alpha", f"@{alpha}")
    circ = next(e for e in out["equilibria"] if e["kind"] == "circling")
    assert len(circ["agents"]) == n
    # corrected Prop 3.1(2): rho_tilde_i = sin(alpha_i) / sin(alpha_ref)
    assert circ["agents"][str(n)]["rho_tilde"] == pytest.approx(math.sin(0.3) / math.sin(1.0))


def test_bad_file_arguments_exit_2(capsys, tmp_path, monkeypatch):
    sys_args = ["--alpha", FIG2B]
    assert_bad(capsys, ["stability", "--graph", f"@{tmp_path / 'nope.txt'}", *sys_args], "nope")
    assert_bad(capsys, ["stability", "--graph", "@", *sys_args], "file name")
    (tmp_path / "empty.txt").write_text("# nothing\n\n")
    assert_bad(capsys, ["stability", "--graph", f"@{tmp_path / 'empty.txt'}", *sys_args], "empty")
    monkeypatch.setattr("sys.stdin", io.StringIO(FIG2))
    assert_bad(capsys, ["stability", "--graph", "-", "--alpha", "-"], "stdin")


# ------------------------------------------------------------------ --initial
def _write(tmp_path, kind):
    path = tmp_path / f"x0.{kind}"
    if kind == "csv":
        rows = "".join(f"{k},{v[0]!r},{v[1]!r},{v[2]!r}\n" for k, v in reversed(X0.items()))
        path.write_text("agent,x,y,phi\n" + rows)
    elif kind == "json":
        path.write_text(json.dumps({str(k): v for k, v in X0.items()}))
    else:
        np.save(path, np.array(list(X0.values())))
    return path


@pytest.mark.parametrize("kind", ["csv", "json", "npy"])
def test_initial_reproduces_a_python_run_bit_for_bit(capsys, tmp_path, kind):
    save = tmp_path / "run.npz"
    argv = ["--graph", FIG2, "--alpha", FIG2B, "--t-final", "5", "--samples", "51"]
    argv += ["--engine", "cvodes"]  # the library's default engine
    run_json(capsys, "simulate", *argv, "--initial", _write(tmp_path, kind), "--save", save)
    system = cb_system(FIG2, [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])
    x0 = np.array(list(X0.values()))
    ref = simulate(system, x0, np.linspace(0.0, 5.0, 51), rtol=1e-8, atol=1e-10)
    with np.load(save) as data:
        assert np.array_equal(data["states"], ref.states)
        assert np.array_equal(data["t"], ref.time)


def _bad_initial(capsys, tmp_path, name, text, *fragments):
    path = tmp_path / name
    path.write_text(text)
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "1", "--initial", path]
    return assert_bad(capsys, argv, *fragments)


def test_bad_initial_files_name_the_agent(capsys, tmp_path):
    good = "1,0,0,0\n2,1,0,0\n3,0,1,0\n"
    _bad_initial(capsys, tmp_path, "a.csv", "agent,x,y,phi\n" + good, "agent 4", "missing")
    _bad_initial(capsys, tmp_path, "b.csv", "agent,x,y,phi\n" + good + "9,1,1,0\n", "'9'")
    _bad_initial(capsys, tmp_path, "c.csv", "agent,x,y,phi\n" + good + "4,0,0,0\n", "agent 4")
    _bad_initial(capsys, tmp_path, "d.csv", "agent,x,y,phi\n" + good + "4,nan,2,0\n", "agent 4")
    _bad_initial(capsys, tmp_path, "e.csv", "agent,x,y,phi\n" + good + "2,1,1,0\n", "twice")
    _bad_initial(capsys, tmp_path, "f.csv", "x,y,phi\n0,0,0\n", "header")
    bad_json = json.dumps({"1": [0, 0, 0], "2": [1, 0, 0], "3": [0, 1, 0], "4": [1, 2, "inf"]})
    _bad_initial(capsys, tmp_path, "g.json", bad_json, "agent 4")
    _bad_initial(capsys, tmp_path, "h.json", "[1, 2]", "object")
    _bad_initial(capsys, tmp_path, "i.txt", good, ".csv")
    np.save(tmp_path / "j.npy", np.zeros((3, 3)))
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--initial", tmp_path / "j.npy"]
    assert_bad(capsys, argv, "(4, 3)")


def test_initial_and_start_together_exit_2(capsys, tmp_path):
    argv = ["simulate", "--graph", FIG2, "--alpha", FIG2B, "--t-final", "1"]
    assert_bad(capsys, [*argv, "--initial", _write(tmp_path, "json"), "--start", "manifold"],
               "--initial or --start")  # fmt: skip


def test_help_lists_the_new_flags(capsys):
    code, out, _ = run(capsys, "simulate", "--help")
    assert code == 0
    for flag in ("--initial", "--save", "--plot-time", "@FILE"):
        assert flag in out
