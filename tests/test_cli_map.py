"""``cbopt map``: stability maps of any graph over any two parameters.

Checks: on the Prop 4.1 plane the verdicts equal the closed form (existence:
every sin(alpha_i - tau) with the reference's sign; stable iff 2 cos(s - alpha_3) +
cos(alpha_3) < 0) and the largest real parts the branch block's closed form; on a
random graph, at random grid points, verdict and largest real part equal
``cbopt stability`` run on the alphas of that point (recomputed here from the axes).
"""

import math

import numpy as np
import pytest
from _cli_helpers import assert_bad, run, run_json
from PIL import Image

from cbopt import random_graph

PROP41 = "1>2,2>1,3>1"
D = math.pi / 6  # alpha_1 - alpha_2, fixed along the map


def wrap(a):
    return np.angle(np.exp(1j * np.asarray(a)))


def test_prop41_plane_equals_the_closed_form(capsys, tmp_path):
    png = tmp_path / "m.png"
    s0 = 2.0
    alpha = f"{(s0 + D) / 2!r},{(s0 - D) / 2!r},0.4"
    out = run_json(capsys, "map", "--graph", PROP41, "--alpha", alpha,
                   "--x", "alpha.1+alpha.2=0.05:6.2:13", "--y", "alpha.3=-3:3:11",
                   "--equilibrium", "pure_shape:1", "--plot", png)  # fmt: skip
    s = np.array(out["x"]["values"])[None, :]
    a3 = np.array(out["y"]["values"])[:, None]
    a1, a2 = wrap((s + D) / 2), wrap((s - D) / 2)
    tau = (a1 + a2 - math.pi) / 2  # Prop 3.2, k = 1, alphas wrapped
    sines = [np.sin(a - tau) for a in (a1, a2, a3)]
    exists = (sines[1] * sines[0] > 0) & (sines[2] * sines[0] > 0) & (np.abs(sines[2]) > 1e-9)
    stable = 2 * np.cos(s - a3) + np.cos(a3) < 0  # Prop 4.1
    verdict = np.array(out["verdict"])
    assert np.array_equal(verdict == "absent", ~exists)
    assert np.array_equal(verdict[exists] == "stable", stable[exists])
    # the general branch block: det = 2 sin^2(alpha_1 - tau), trace as in Prop 4.1
    det = 2 * np.sin(a1 - tau) ** 2
    trace = -(np.sin(a1 - tau) / np.sin(a3 - tau)) * (2 * np.cos(a3 - 2 * tau) - np.cos(a3))
    disc = (trace / 2) ** 2 - det
    top = np.where(disc >= 0, trace / 2 + np.sqrt(np.abs(disc)), trace / 2)
    got = np.array([[np.nan if v is None else v for v in row] for row in out["max_real_tau"]])
    assert np.allclose(got[exists], top[exists], atol=1e-9)
    assert np.all(np.isnan(got[~exists]))
    assert sum(out["counts"].values()) == 13 * 11
    assert out["closed_form_boundary"].startswith("Prop 4.1")
    assert Image.open(png).size[0] > 100


def alphas_at(base, labels, axes, i, j, hold=()):
    """The alphas at grid point (row i, column j), recomputed from the axis rule."""
    a = dict(base)
    moved = set()
    for (names, values), k in zip(axes, (j, i), strict=True):
        shift = (values[k] - sum(base[n] for n in names)) / len(names)
        for n in names:
            a[n] = base[n] + shift
        moved |= set(names)
    free = [h for h in hold if h not in moved]
    if free:
        change = sum(a[h] for h in hold) - sum(base[h] for h in hold)
        for h in free:
            a[h] -= change / len(free)
    return ",".join(f"{lab}={float(a[lab])!r}" for lab in labels)


@pytest.mark.parametrize(
    ("seed", "equilibrium", "hold"), [(3, "pure_shape:1", False), (7, "circling", True)]
)
def test_random_graph_equals_cbopt_stability(capsys, seed, equilibrium, hold):
    rng = np.random.default_rng(seed)
    graph = random_graph(6, 3, rng)
    labels = list(graph.labels)
    base = dict(zip(labels, rng.uniform(0.3, 1.2, 6).tolist(), strict=True))
    if hold:  # on the circling line: the cycle's alphas sum to pi
        base[3] = math.pi - base[1] - base[2]
    text = graph.to_string()
    alpha = ",".join(f"{k}={v!r}" for k, v in base.items())
    ax = (["alpha.5"], np.linspace(-0.5, 2.5, 11))
    ay = (["alpha.1", "alpha.6"] if not hold else ["alpha.1"], np.linspace(0.2, 2.0, 11))
    argv = ["map", "--graph", text, "--alpha", alpha, "--equilibrium", equilibrium,
            "--x", "alpha.5=-0.5:2.5:11", "--y", "+".join(ay[0]) + "=0.2:2.0:11"]  # fmt: skip
    if hold:
        argv += ["--hold", "alpha.1+alpha.2+alpha.3"]
    out = run_json(capsys, *argv)
    axes = [([int(n.split(".")[1]) for n in names], vals) for names, vals in (ax, ay)]
    kind, _, k = equilibrium.partition(":")
    points = rng.choice(121, 25, replace=False)  # 50 points over the two cases
    held = (1, 2, 3) if hold else ()
    for p in points:
        i, j = divmod(int(p), 11)
        point = alphas_at(base, labels, axes, i, j, held)
        stab = run_json(capsys, "stability", "--graph", text, "--alpha", point)
        entry = next(e for e in stab["equilibria"]
                     if e["kind"] == kind and (not k or e["k"] == int(k)))  # fmt: skip
        verdict = entry.get("verdict", "absent") if entry["exists"] else "absent"
        assert out["verdict"][i][j] == verdict, (i, j, point)
        if entry["exists"]:
            assert out["max_real_tau"][i][j] == pytest.approx(entry["max_real_tau"], abs=1e-9)
    assert out["counts"]["stable"] + out["counts"]["unstable"] > 0


def test_rectilinear_map_equals_cbopt_stability(capsys):
    graph, base = "1>2,2>3,3>1,4>1", {1: 0.1, 2: 2.2, 3: 4.3, 4: 0.3}
    alpha = ",".join(f"{k}={v!r}" for k, v in base.items())
    out = run_json(capsys, "map", "--graph", graph, "--alpha", alpha, "--equilibrium",
                   "rectilinear", "--x", "alpha.4=-3:3:7", "--y", "alpha.3=3:6:6")  # fmt: skip
    axes = [([4], np.linspace(-3, 3, 7)), ([3], np.linspace(3, 6, 6))]
    verdicts = set()
    for i in range(6):
        for j in range(0, 7, 2):
            point = alphas_at(base, [1, 2, 3, 4], axes, i, j)
            stab = run_json(capsys, "stability", "--graph", graph, "--alpha", point)
            entry = stab["equilibria"][0]  # rectilinear first
            assert entry["kind"] == "rectilinear"
            verdict = entry["verdict"] if entry["exists"] else "absent"
            assert out["verdict"][i][j] == verdict, (i, j)
            verdicts.add(verdict)
            if entry["exists"]:
                assert out["max_real_tau"][i][j] == pytest.approx(entry["max_real_tau"], abs=1e-9)
    assert "absent" in verdicts and len(verdicts) > 1


def test_text_output_and_mu_axis(capsys):
    argv = ["map", "--graph", PROP41, "--alpha", "1,pi-1,0.4", "--x", "alpha.3=-3:3:7",
            "--y", "mu.3=0.5:2:3"]  # fmt: skip
    code, out, err = run(capsys, *argv)
    assert code == 0, err
    assert "verdicts:" in out and "3 x 7 = 21 points" in out
    data = run_json(capsys, *argv)
    rows = np.array(data["verdict"])
    assert (rows == rows[0]).all()  # the reduced dynamics do not depend on mu
    # circling: exists iff sin(alpha_3) > 0, stable iff cos(alpha_3) > 0 (branch block)
    a3 = np.array(data["x"]["values"])
    expect = np.where(np.sin(a3) <= 0, "absent", np.where(np.cos(a3) > 0, "stable", "unstable"))
    assert list(rows[0]) == list(expect)


def test_map_bad_input(capsys, tmp_path):
    base = ["map", "--graph", PROP41, "--alpha", "1,pi-1,0.4"]
    assert_bad(capsys, [*base, "--x", "alpha.3", "--y", "alpha.1=0:1:3"], "LO:HI:COUNT")
    assert_bad(capsys, [*base, "--x", "alpha.9=0:1:3", "--y", "alpha.1=0:1:3"], "9")
    assert_bad(capsys, [*base, "--x", "alpha.1=0:1:3", "--y", "alpha.1+alpha.2=0:1:3"],
               "same agent")  # fmt: skip
    assert_bad(capsys, [*base, "--x", "alpha.3=1:0:3", "--y", "alpha.1=0:1:3"], "LO < HI")
    assert_bad(capsys, [*base, "--x", "mu.3=-1:1:3", "--y", "alpha.1=0:1:3"], "> 0")
    assert_bad(capsys, [*base, "--x", "alpha.1=0:1:3", "--y", "alpha.2=0:1:3",
                        "--hold", "alpha.1+alpha.2"], "--hold")  # fmt: skip
    assert_bad(capsys, [*base, "--x", "alpha.3=0:1:3", "--y", "alpha.1=0:1:3",
                        "--equilibrium", "pure_shape:5"], "pure_shape:K")  # fmt: skip
    assert_bad(capsys, [*base, "--x", "alpha.3=0:1:3", "--y", "alpha.1=0:1:3",
                        "--plot", tmp_path / "m.txt"], ".png")  # fmt: skip


def test_help_lists_the_flags(capsys):
    code, out, _ = run(capsys, "map", "--help")
    assert code == 0
    for flag in ("--x", "--y", "--equilibrium", "--hold", "--tol", "--plot", "--json", "@FILE"):
        assert flag in out
