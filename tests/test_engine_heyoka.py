"""The heyoka engine: agreement with CVODES and scipy, exact collisions, batches, fallback."""

from __future__ import annotations

import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt import cb_system, random_state, simulate
from cbopt.batch import simulate_batch
from cbopt.engines import resolve
from cbopt.errors import SimulationError
from cbopt.models import GraphStructure
from cbopt.rhs import fast_dynamics, hoisted_parameters

from _helpers import FIG2, FIG2_GRAPH

pytest.importorskip("heyoka")

T = np.linspace(0.0, 20.0, 201)


@pytest.fixture(scope="module")
def fig2b():
    """Fig 2b with both heyoka integrators built once (compile 0.3-3 s)."""
    system = cb_system(FIG2_GRAPH, FIG2["b"])
    x0 = random_state(system.graph, seed=0)
    simulate(system, x0, T[:3], engine="heyoka")
    simulate_batch(system, x0[None, :], T[:3], engine="heyoka")
    return system


def _reference(system, x0, t, d_c=None):
    """DOP853 at rtol 1e-13 on the CasADi right-hand side, with a collision event."""
    f, _ = fast_dynamics(GraphStructure.of(system.graph))
    q = hoisted_parameters(system.alpha, system.mu)
    targets = np.asarray(system.graph.targets)

    def closest(_, x):
        p = x.reshape(-1, 3)[:, :2]
        return float(np.min(np.sum((p[targets] - p) ** 2, axis=1))) - (d_c or 0.0) ** 2

    closest.terminal, closest.direction = True, -1
    return solve_ivp(
        lambda _, x: np.asarray(f(x, q)).ravel(),
        (t[0], t[-1]),
        x0,
        t_eval=t,
        method="DOP853",
        rtol=1e-13,
        atol=1e-13,
        events=closest if d_c else None,
    )


@pytest.mark.parametrize("fig", ["a", "b", "c", "d"])
def test_heyoka_and_cvodes_trajectories_agree(fig):
    """Fig 2 from manifold-free random starts that do not collide: same samples."""
    system = cb_system(FIG2_GRAPH, FIG2[fig])
    x0, t = random_state(system.graph, seed=3), T[:101]
    hy = simulate(system, x0, t, engine="heyoka")
    cv = simulate(system, x0, t, engine="cvodes")
    assert hy.status == cv.status == "success"
    assert hy.stats["engine"] == "heyoka" and cv.stats["engine"] == "cvodes"
    np.testing.assert_allclose(hy.states, cv.states, rtol=0, atol=1e-5)
    ref = _reference(system, x0, t).y.T.reshape(hy.states.shape)
    np.testing.assert_allclose(hy.states, ref, rtol=0, atol=1e-8)


@pytest.mark.parametrize("seed", [14, 16, 18])
def test_collision_time_matches_a_tight_reference(fig2b, seed):
    """Colliding Fig 2b starts: event time against DOP853's event at rtol 1e-13."""
    x0 = random_state(fig2b.graph, seed=seed)
    t = np.linspace(0.0, 10.0, 101)
    hy = simulate(fig2b, x0, t, engine="heyoka")
    ref = _reference(fig2b, x0, t, d_c=1e-3)
    assert hy.status == "collision" and ref.status == 1
    assert hy.collision.time == pytest.approx(float(ref.t_events[0][0]), abs=1e-9)
    assert hy.collision.distance == pytest.approx(1e-3, rel=1e-9)
    cv = simulate(fig2b, x0, t, engine="cvodes")
    assert cv.collision.agents == hy.collision.agents
    assert hy.time[-1] == hy.collision.time and np.all(np.diff(hy.time) > 0)
    assert np.all(np.isfinite(hy.states))


def test_batch_equals_single_runs(fig2b):
    """Per-case batch results equal scalar heyoka runs (tolerance: batch and scalar
    integrators are distinct compiled code), collided cases included."""
    x0 = np.stack([random_state(fig2b.graph, seed=s) for s in (14, 3, 16, 5, 7)])
    alpha = np.array(FIG2["b"]) + np.linspace(0.0, 0.02, 5)[:, None]
    res = simulate_batch(fig2b, x0, T, alpha=alpha, engine="heyoka")
    assert res.stats["engine"] == "heyoka"
    for c in range(5):
        single = simulate(fig2b.with_alpha(dict(enumerate(alpha[c], 1))), x0[c], T, engine="heyoka")
        assert res.status[c] == single.status
        assert res.end_time[c] == pytest.approx(single.t_final, abs=1e-10)
        k = len(single.time) - (single.status == "collision")
        np.testing.assert_allclose(res.states[c, :k], single.states[:k], rtol=0, atol=1e-9)
        if single.status == "collision":
            run = res.runs[c]
            assert run.collision.agents == single.collision.agents
            np.testing.assert_allclose(run.states[-1], single.states[-1], atol=1e-9)


def test_a_frozen_collided_case_does_not_stop_the_others(fig2b):
    """Seed 14 collides at t = 1.41; the other cases of its SIMD batch run to the end."""
    x0 = np.stack([random_state(fig2b.graph, seed=s) for s in (14, 3, 5, 7)])
    res = simulate_batch(fig2b, x0, T, engine="heyoka")
    assert res.status == ("collision", "success", "success", "success")
    assert res.end_time[0] == pytest.approx(1.4092662653755, abs=1e-9)
    assert np.all(np.isfinite(res.states))
    after = T > res.end_time[0]
    np.testing.assert_array_equal(
        res.states[0, after], np.broadcast_to(res.runs[0].states[-1], res.states[0, after].shape)
    )
    for c in (1, 2, 3):
        alone = simulate(fig2b, x0[c], T, engine="cvodes")
        np.testing.assert_allclose(res.states[c], alone.states, rtol=0, atol=1e-5)


def test_heyoka_missing_falls_back_or_says_how_to_install(monkeypatch):
    """Without heyoka: auto uses CVODES silently, heyoka is refused with the install hint."""
    monkeypatch.setitem(sys.modules, "heyoka", None)  # import heyoka now raises ImportError
    system = cb_system("1>2,2>1", alpha=[1.0, 2.0])
    x0 = random_state(system.graph, seed=0)
    assert resolve("auto", 2) == "cvodes"
    assert simulate(system, x0, [0.0, 0.5], engine="auto").stats["engine"] == "cvodes"
    with pytest.raises(SimulationError, match=r'pip install "cbopt\[heyoka\]"'):
        simulate(system, x0, [0.0, 0.5], engine="heyoka")
    with pytest.raises(SimulationError, match="unknown engine"):
        simulate(system, x0, [0.0, 0.5], engine="scipy")


def test_auto_keeps_rk_and_large_systems_on_casadi():
    assert resolve("auto", 4) == "heyoka"
    assert resolve("auto", 4, "rk") == "cvodes"
    assert resolve("auto", 501) == "cvodes"
    with pytest.raises(SimulationError, match="replaces CVODES"):
        resolve("heyoka", 4, "rk")


def _fresh_python(code: str) -> str:
    import subprocess

    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_heyoka_is_imported_without_its_sympy_bridge_and_sympy_still_imports():
    out = _fresh_python(
        "import sys\n"
        "from cbopt.engines import import_heyoka\n"
        "hy = import_heyoka()\n"
        "print('sympy' in sys.modules)\n"
        "import sympy\n"
        "x, v = hy.make_vars('x', 'v')\n"
        "ta = hy.taylor_adaptive([(x, v), (v, -x)], [0.0, 1.0])\n"
        "ta.propagate_until(1.0)\n"
        "print(round(float(ta.state[0]), 12), sympy.sin(sympy.pi / 2))\n"
    )
    assert out.splitlines() == ["False", f"{round(np.sin(1.0), 12)} 1"]


def test_a_program_that_imported_sympy_first_keeps_heyokas_bridge():
    out = _fresh_python(
        "import sympy\n"
        "from cbopt.engines import import_heyoka\n"
        "hy = import_heyoka()\n"
        "print(hy.from_sympy(sympy.Symbol('x') + 1))\n"
    )
    assert out.replace(" ", "") in {"(x+1.0000000000000000)", "(1.0000000000000000+x)"}
