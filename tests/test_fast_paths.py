"""The fast paths: compiled Functions, the hoisted RHS, multistep choice, batches.

Expectations are computed independently of the path under test: CasADi's
interpreted virtual machine and AD Jacobian for `cbopt.compiled`, the symbolic
model and the plain numpy formula (paper eqs. 1, 6) for `cbopt.rhs`, and
single-case `simulate` runs for `cbopt.batch`. Every compiled library goes to a
temporary cache folder shared by this module.
"""

import math
import multiprocessing
import uuid
import warnings
from concurrent.futures import ProcessPoolExecutor

import casadi as ca
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from cbopt import cb_system
from cbopt.batch import simulate_batch
from cbopt.bench import numpy_rhs
from cbopt.bench.batch import fig2b_cases
from cbopt.compiled import cache_dir, compiled
from cbopt.errors import SimulationError
from cbopt.graph import cycle, random_graph
from cbopt.initial import manifold_state, on_manifold
from cbopt.models import GraphStructure, model_for
from cbopt.rhs import fast_dynamics, hoisted_parameters
from cbopt.simulate import BDF_MIN_AGENTS, integrator_for, simulate
from cbopt.system import CBSystem

PI = math.pi
FIG2B = "1>2,2>3,3>1,4>1"
FIG2B_ALPHA = (PI / 3, PI / 4, 5 * PI / 12, PI / 6)
ENV = ("CBOPT_NO_COMPILE", "CBOPT_CC", "CBOPT_COMPILE_MIN_AGENTS")


def _clear_caches() -> None:
    fast_dynamics.cache_clear()
    integrator_for.cache_clear()


@pytest.fixture(autouse=True, scope="module")
def _private_cache(tmp_path_factory):
    """Compile into one temporary cache folder (tests write only to tmp paths)."""
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CBOPT_CACHE_DIR", str(tmp_path_factory.mktemp("cbopt-cache")))
        mp.delenv("CBOPT_NO_COMPILE", raising=False)
        mp.delenv("CBOPT_CC", raising=False)
        _clear_caches()
        yield
    _clear_caches()


@pytest.fixture
def env(monkeypatch):
    """Set cbopt's compile variables for one test; caches are cleared around it."""
    for name in ENV[:2]:
        monkeypatch.delenv(name, raising=False)
    _clear_caches()
    yield monkeypatch
    monkeypatch.undo()
    _clear_caches()


def _unique(prefix: str) -> str:
    """A Function name never used before (warnings are issued once per name)."""
    return f"{prefix}_{uuid.uuid4().hex[:12]}"


def _sx_function(name: str) -> ca.Function:
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2)
    out = ca.vertcat(ca.sin(x[0]) * y[0] + ca.exp(x[1] * y[1]), x[2] ** 3 / (1 + x[0] ** 2))
    return ca.Function(name, [x, y], [out, ca.sqrt(ca.sumsqr(x) + 1)], ["x", "y"], ["f", "g"])


def _mx_function(name: str) -> ca.Function:
    x, a = ca.MX.sym("x", 4), ca.MX.sym("a", 4, 4)
    out = ca.mtimes(a, ca.cos(x)) + ca.log(1 + x * x) * ca.sum1(x)
    return ca.Function(name, [x, a], [out], ["x", "a"], ["f"])


def _so_files() -> dict:
    return {p.name: p.stat().st_mtime_ns for p in cache_dir().glob("*.so")}


def _jacobian_by_ad(f: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    """d(every output)/d(first input), through `f` called in an MX expression."""
    syms = [ca.MX.sym(f"a{k}", f.sparsity_in(k)) for k in range(f.n_in())]
    outs = f.call(syms)
    jac = ca.Function("ad_jacobian", syms, [ca.jacobian(o, syms[0]) for o in outs])
    return [np.array(j) for j in jac.call([ca.DM(a) for a in args])]


# ---------------------------------------------------------------- compiled
@pytest.mark.parametrize("build", [_sx_function, _mx_function], ids=["sx", "mx"])
def test_compiled_function_matches_the_interpreted_one(build, env):
    f = build(_unique("cbt"))
    fc = compiled(f)
    assert fc is not None
    assert fc.name_in() == f.name_in() and fc.name_out() == f.name_out()
    rng = np.random.default_rng(1)
    for _ in range(5):
        args = [rng.normal(size=f.size_in(k)) for k in range(f.n_in())]
        want, got = f.call(args), fc.call(args)
        for w, g in zip(want, got, strict=True):
            np.testing.assert_allclose(np.array(g), np.array(w), rtol=1e-12, atol=1e-12)
        for jw, jg in zip(_jacobian_by_ad(f, args), _jacobian_by_ad(fc, args), strict=True):
            np.testing.assert_allclose(jg, jw, rtol=1e-12, atol=1e-12)


def test_a_second_compile_hits_the_cache(env):
    f = _sx_function(_unique("cbt_cache"))
    assert compiled(f) is not None
    before = _so_files()
    assert any(name.startswith(f.name()) for name in before)
    again = compiled(f)
    assert again is not None
    assert _so_files() == before  # no new library, none rebuilt (same mtimes)
    x = np.array([0.3, -0.2, 1.1])
    np.testing.assert_allclose(np.array(again(x, [0.5, 2.0])[0]), np.array(f(x, [0.5, 2.0])[0]))


def test_no_compile_returns_none(env):
    env.setenv("CBOPT_NO_COMPILE", "1")
    before = _so_files()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert compiled(_sx_function(_unique("cbt_off"))) is None
    assert _so_files() == before


def test_a_failing_compiler_returns_none_and_warns(env):
    env.setenv("CBOPT_CC", "false")
    before = _so_files()
    with pytest.warns(RuntimeWarning, match="could not compile"):
        assert compiled(_sx_function(_unique("cbt_false"))) is None
    assert _so_files() == before


def test_a_missing_compiler_returns_none(env, tmp_path):
    env.setenv("CBOPT_CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(RuntimeWarning, match="not an executable compiler"):
        assert compiled(_sx_function(_unique("cbt_missing"))) is None


def test_a_missing_compiler_warns(env, tmp_path):
    env.setenv("CBOPT_CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(RuntimeWarning):
        assert compiled(_sx_function(_unique("cbt_missing_warn"))) is None


# --------------------------------------------------------------------- rhs
def _random_case(n: int, seed: int):
    rng = np.random.default_rng(seed)
    graph = random_graph(n, int(rng.integers(2, min(n, 6) + 1)), rng)
    alpha = rng.uniform(-PI, PI, n)
    mu = rng.uniform(0.2, 3.0, n)
    x = np.column_stack([rng.normal(0, 2 * math.sqrt(n), (n, 2)), rng.uniform(-PI, PI, n)])
    return graph, alpha, mu, x.reshape(-1)


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / max(1.0, float(np.max(np.abs(b)))))


@pytest.mark.parametrize(
    ("mode", "sizes"),
    [("compiled", (3, 24)), ("sx", (3, 7, 40)), ("mx", (64, 150, 300))],
)
def test_fast_dynamics_equals_the_model_and_numpy(mode, sizes, env):
    if mode == "compiled":
        env.setenv("CBOPT_COMPILE_MIN_AGENTS", "1")
    elif mode == "mx":
        env.setenv("CBOPT_NO_COMPILE", "1")
    _clear_caches()
    for n in sizes:
        for seed in range(2):
            graph, alpha, mu, x = _random_case(n, 100 * n + seed)
            f, how = fast_dynamics(GraphStructure.of(graph))
            assert how == mode
            got = np.array(f(x, hoisted_parameters(alpha, mu))).reshape(-1)
            model = np.array(model_for(graph).dynamics(x, np.concatenate([alpha, mu])))
            assert _rel(got, model.reshape(-1)) <= 1e-12
            assert _rel(got, numpy_rhs(x, alpha, mu, np.asarray(graph.targets))) <= 1e-12


def test_fast_dynamics_follows_the_environment_after_cache_clear(env):
    structure = GraphStructure.of(random_graph(12, 3, np.random.default_rng(3)))
    env.setenv("CBOPT_COMPILE_MIN_AGENTS", "10")
    assert fast_dynamics(structure)[1] == "compiled"
    env.setenv("CBOPT_COMPILE_MIN_AGENTS", "100")
    assert fast_dynamics(structure)[1] == "compiled"  # cached until cleared
    fast_dynamics.cache_clear()
    assert fast_dynamics(structure)[1] == "sx"
    fast_dynamics.cache_clear()
    env.setenv("CBOPT_COMPILE_MIN_AGENTS", "10")
    env.setenv("CBOPT_NO_COMPILE", "1")
    assert fast_dynamics(structure)[1] == "mx"


# ---------------------------------------------------------------- simulate
@pytest.fixture(scope="module")
def fig2b():
    system = cb_system(FIG2B, FIG2B_ALPHA)
    return system, manifold_state(system, seed=0), np.linspace(0.0, 50.0, 51)


@pytest.fixture(scope="module")
def fig2b_reference(fig2b):
    """Fig 2b by scipy's DOP853 at rtol = atol = 1e-13 on the numpy RHS, (K, n, 3)."""
    system, x0, t = fig2b
    targets, alpha = np.asarray(system.graph.targets), np.asarray(system.alpha)
    sol = solve_ivp(
        lambda _t, y: numpy_rhs(y, alpha, np.ones(4), targets),
        (t[0], t[-1]),
        x0,
        method="DOP853",
        t_eval=t,
        rtol=1e-13,
        atol=1e-13,
    )
    assert sol.success
    return sol.y.T.reshape(len(t), 4, 3)


# Over T = 50 the circling phase error of a run at the default rtol 1e-8 grows
# to ~1e-6 (compiled 1.4e-6, VM 2.5e-7 from the DOP853 reference: -ffast-math
# changes the last bits of the RHS, so the step sequences differ), and BDF's to
# ~1.4e-5; agreement at 1e-6 / 1e-5 is asked at the tighter TIGHT tolerances.
TIGHT = {"rtol": 1e-10, "atol": 1e-12}


def test_compiled_and_interpreted_simulations_agree(fig2b, fig2b_reference, env):
    system, x0, t = fig2b
    env.setenv("CBOPT_COMPILE_MIN_AGENTS", "1")
    _clear_caches()
    fast = simulate(system, x0, t, **TIGHT)
    _clear_caches()
    env.setenv("CBOPT_NO_COMPILE", "1")
    vm = simulate(system, x0, t, **TIGHT)
    assert fast.stats["rhs"] == "compiled" and vm.stats["rhs"] == "mx"
    assert fast.status == vm.status == "success"
    assert np.max(np.abs(fast.states - vm.states)) <= 1e-6
    for traj in (fast, vm):
        assert np.max(np.abs(traj.states - fig2b_reference)) <= 1e-6


def test_compiled_and_interpreted_agree_at_default_tolerances(fig2b, fig2b_reference, env):
    system, x0, t = fig2b
    env.setenv("CBOPT_COMPILE_MIN_AGENTS", "1")
    _clear_caches()
    fast = simulate(system, x0, t)
    _clear_caches()
    env.setenv("CBOPT_NO_COMPILE", "1")
    vm = simulate(system, x0, t)
    assert np.max(np.abs(fast.states - vm.states)) <= 1e-5
    for traj in (fast, vm):
        assert np.max(np.abs(traj.states - fig2b_reference)) <= 1e-5


def test_adams_and_bdf_agree(fig2b, fig2b_reference, env):
    system, x0, t = fig2b
    runs = {m: simulate(system, x0, t, multistep=m, **TIGHT) for m in ("adams", "bdf")}
    for m, traj in runs.items():
        assert traj.status == "success"
        assert traj.stats["multistep"] == m
        assert np.max(np.abs(traj.positions[-1] - fig2b_reference[-1, :, :2])) <= 1e-5
    diff = runs["adams"].positions[-1] - runs["bdf"].positions[-1]
    assert np.max(np.abs(diff)) <= 1e-5


def test_auto_multistep_switches_to_bdf_at_200_agents(fig2b, env):
    system, x0, t = fig2b
    assert simulate(system, x0, t[:3], multistep="auto").stats["multistep"] == "adams"
    assert BDF_MIN_AGENTS == 200
    env.setenv("CBOPT_NO_COMPILE", "1")  # the step method does not depend on the RHS form
    _clear_caches()
    for n, want in ((199, "adams"), (200, "bdf")):
        big = cb_system(cycle(n), PI / 2 - PI / n)  # a circling regular polygon
        traj = simulate(big, manifold_state(big, seed=1), [0.0, 0.05, 0.1])
        assert traj.status == "success"
        assert traj.stats["multistep"] == want


def test_bad_multistep_is_rejected(fig2b):
    system, x0, t = fig2b
    with pytest.raises(SimulationError, match="multistep"):
        simulate(system, x0, t, multistep="radau")


# ------------------------------------------------------------------- batch
def _shared(graph):
    """The system the batch cases share (each case gives its own alphas)."""
    return cb_system(graph, FIG2B_ALPHA)


def _alone(graph, alpha, x0, t, **kw):
    return simulate(CBSystem(graph, tuple(map(float, alpha)), (1.0,) * graph.n), x0, t, **kw)


@pytest.fixture(scope="module")
def cases30():
    return fig2b_cases(30)


def test_batch_matches_single_runs(cases30):
    graph, alpha, x0 = cases30
    t = np.linspace(0.0, 20.0, 21)
    res = simulate_batch(_shared(graph), x0, t, alpha=alpha)
    assert res.status == ("success",) * 30
    assert res.states.shape == (30, 21, 4, 3)
    np.testing.assert_array_equal(res.end_time, np.full(30, 20.0))
    for c in range(30):
        one = _alone(graph, alpha[c], x0[c], t)
        assert one.status == "success"
        assert np.max(np.abs(res.states[c] - one.states)) <= 1e-5


def _head_on_case(graph, alpha):
    """Agent 4 just ahead of agent 1, facing it (alpha_4 = 0), agent 1 heading at it."""
    system = cb_system(FIG2B, FIG2B_ALPHA)
    x = manifold_state(system, seed=0).reshape(4, 3)
    a = np.array(alpha, dtype=float)
    a[3] = 0.0
    phi1 = x[0, 2]
    x[3, :2] = x[0, :2] + 0.2 * np.array([math.cos(phi1), math.sin(phi1)])
    x[3, 2] = phi1 + PI  # pure pursuit of agent 1: the line of sight, back at it
    case = CBSystem(graph, tuple(a), (1.0,) * 4)
    np.testing.assert_allclose(on_manifold(case, x.reshape(-1))[9:], x[3], atol=1e-12)
    return a, x.reshape(-1)


def test_batch_reports_a_collision_and_keeps_the_others(cases30):
    graph, alpha, x0 = cases30
    t = np.linspace(0.0, 20.0, 21)
    a_hit, x_hit = _head_on_case(graph, alpha[0])
    alone = _alone(graph, a_hit, x_hit, t)
    assert alone.status == "collision"
    assert alone.collision.agents == (4, 1)
    assert alone.collision.time < 1.0
    hit = 4
    alphas = np.insert(alpha[:8], hit, a_hit, axis=0)
    states = np.insert(x0[:8], hit, x_hit, axis=0)
    res = simulate_batch(_shared(graph), states, t, alpha=alphas)
    want = ["success"] * 9
    want[hit] = "collision"
    assert res.status == tuple(want)
    assert abs(res.end_time[hit] - alone.collision.time) <= 1e-6
    assert hit in res.runs and res.runs[hit].status == "collision"
    assert res.runs[hit].collision.agents == (4, 1)
    after = res.time > res.end_time[hit]
    np.testing.assert_array_equal(
        res.states[hit, after], np.broadcast_to(res.states[hit, -1], res.states[hit, after].shape)
    )
    np.testing.assert_allclose(res.final_states[hit], alone.states[-1], rtol=0, atol=1e-6)
    for c in range(9):
        if c != hit:
            assert res.end_time[c] == t[-1]
            one = _alone(graph, alphas[c], states[c], t)
            assert np.max(np.abs(res.states[c] - one.states)) <= 1e-5


def test_batch_hands_a_late_collision_over_to_simulate(cases30):
    """alpha_4 = -1 on case 0: agent 4 cuts inside the circle and hits agent 1 at t ~ 6.

    With ``chunk=1`` the case is stacked for the first intervals and is then
    finished alone from a stacked state (its run starts after t = 0).
    """
    graph, alpha, x0 = cases30
    t = np.linspace(0.0, 20.0, 21)
    a_hit = alpha[0].copy()
    a_hit[3] = -1.0
    case = CBSystem(graph, tuple(a_hit), (1.0,) * 4)
    x_hit = on_manifold(case, x0[0])
    alone = simulate(case, x_hit, t)
    assert alone.status == "collision" and 2.0 < alone.collision.time < 18.0
    alphas, states = np.vstack([alpha[1:4], a_hit]), np.vstack([x0[1:4], x_hit])
    res = simulate_batch(_shared(graph), states, t, alpha=alphas, chunk=1)
    assert res.status == ("success",) * 3 + ("collision",)
    assert abs(res.end_time[3] - alone.collision.time) <= 1e-6
    run = res.runs[3]
    assert run.collision.agents == (4, 1)
    assert 1.0 <= run.time[0] < alone.collision.time
    k = int(np.searchsorted(t, alone.collision.time))
    assert np.max(np.abs(res.states[3, :k] - alone.states[:k])) <= 1e-5
    for c in range(3):
        one = _alone(graph, alphas[c], states[c], t)
        assert np.max(np.abs(res.states[c] - one.states)) <= 1e-5


def test_two_workers_give_the_same_results_as_one():
    graph, alpha, x0 = fig2b_cases(20, seed=1)
    t = np.linspace(0.0, 5.0, 6)
    # max_stack=10: both calls integrate the same two stacks of ten cases
    one = simulate_batch(_shared(graph), x0, t, alpha=alpha, workers=1, max_stack=10)
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        two = simulate_batch(
            _shared(graph), x0, t, alpha=alpha, workers=2, executor=pool, max_stack=10
        )
    assert one.status == two.status == ("success",) * 20
    assert two.stats["workers"] == 2
    assert np.max(np.abs(one.states - two.states)) <= 1e-12
    np.testing.assert_array_equal(one.end_time, two.end_time)
    # a local pool's workers wrote into a shared memory block: gone now (this
    # process's blocks are named after its pid), the result is a read-only array
    # that pickles like any other
    import glob
    import os
    import pickle

    assert not glob.glob(f"/dev/shm/cbopt-batch-{os.getpid()}-*")
    assert not two.states.flags.writeable
    np.testing.assert_array_equal(pickle.loads(pickle.dumps(two.states)), two.states)
    # any other executor (e.g. Dask's Client) gets the states back by value
    three = simulate_batch(
        _shared(graph), x0, t, alpha=alpha, workers=2, executor=_InlineExecutor(), max_stack=10
    )
    np.testing.assert_array_equal(three.states, two.states)


class _InlineExecutor:
    """An executor that is not a process pool: runs each task at once, in this process."""

    def submit(self, fn, *args, **kwargs):
        from concurrent.futures import Future

        future = Future()
        future.set_result(fn(*args, **kwargs))
        return future


def test_batch_result_arrays_are_read_only(cases30):
    graph, alpha, x0 = cases30
    res = simulate_batch(_shared(graph), x0[:3], [0.0, 1.0, 2.0], alpha=alpha[:3])
    for a in (res.time, res.states, res.end_time, res.final_states):
        assert not a.flags.writeable
        with pytest.raises(ValueError):
            a[(0,) * a.ndim] = 1.0


@pytest.mark.parametrize(
    ("change", "match"),
    [
        (lambda a, x: {"initial_states": x[:, :-1]}, "initial_states"),
        (lambda a, x: {"initial_states": x[0]}, "initial_states"),
        (
            lambda a, x: {"alpha": np.where(np.arange(a.size).reshape(a.shape) == 5, np.nan, a)},
            "alpha",
        ),
        (lambda a, x: {"alpha": a[:, :3]}, "alpha"),
        (lambda a, x: {"workers": 0}, "workers"),
        (lambda a, x: {"collision_distance": 1e3}, "collision distance"),
        (lambda a, x: {"multistep": "radau"}, "multistep"),
        (lambda a, x: {"timepts": [0.0, 0.0, 1.0]}, "timepts"),
        (lambda a, x: {"initial_states": np.where(x == x[1, 4], np.inf, x)}, "case 1"),
        (lambda a, x: {"mu": np.where(np.arange(12).reshape(3, 4) == 6, 0.0, 1.0)}, "case 1"),
        (lambda a, x: {"rtol": 0.0}, "rtol"),
    ],
)
def test_batch_rejects_bad_input(cases30, change, match):
    """Each bad argument raises SimulationError naming it."""
    graph, alpha, x0 = cases30
    kw = {"alpha": alpha[:3], "initial_states": x0[:3], "timepts": [0.0, 1.0]}
    kw.update(change(kw["alpha"], kw["initial_states"]))
    with pytest.raises(SimulationError, match=match):
        simulate_batch(_shared(graph), kw.pop("initial_states"), kw.pop("timepts"), **kw)


def test_batch_rejects_a_case_starting_inside_the_collision_distance(cases30):
    graph, alpha, x0 = cases30
    states = x0[:3].copy()
    states[1, 9:11] = states[1, 0:2] + [5e-4, 0.0]  # agent 4 within 1e-3 of agent 1
    with pytest.raises(SimulationError, match="case 1: agents 4 and 1 start within the collision"):
        simulate_batch(_shared(graph), states, [0.0, 1.0], alpha=alpha[:3])


def test_compiled_arc_minima_match_numpy_and_keep_nan():
    from cbopt.graph import random_graph
    from cbopt.rhs import ARC_BLOCK, ARC_MIN_AGENTS, arc_minima, min_arc_squared
    from cbopt.sampling import arc_lengths_squared

    graph = random_graph(ARC_MIN_AGENTS + 37, 7, np.random.default_rng(5))
    structure = GraphStructure.of(graph)
    xs = np.random.default_rng(1).normal(size=(3 * ARC_BLOCK + 5, 3 * graph.n)) * 30
    xs[ARC_BLOCK + 2, 7] = np.nan  # inside a compiled block
    xs[-1, 4] = np.nan  # in the numpy remainder
    expected = arc_lengths_squared(xs, np.asarray(graph.targets)).min(axis=1)
    got = min_arc_squared(xs, structure)
    if arc_minima(structure) is not None:  # compiled here; else numpy alone
        assert np.isnan(got[ARC_BLOCK + 2]) and np.isnan(got[-1])
    finite = ~np.isnan(expected)
    np.testing.assert_allclose(got[finite], expected[finite], rtol=1e-12)
    assert np.array_equal(np.isnan(got), np.isnan(expected))
