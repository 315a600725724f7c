"""One model: every CasADi Function and numpy twin comes from the one law in cbopt._law.

The fast right-hand side that simulations integrate and the analysed model agree
to rounding on random states of random graphs, and both (with the shape
dynamics, the pure-shape model and the numpy twins) change when the law is
changed in its one place.
"""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import cbopt._law as law
from cbopt import random_graph
from cbopt._shape_numeric import controls_numeric, shape_controls_numeric
from cbopt.models import GraphStructure, model_for, model_for_structure
from cbopt.rhs import fast_dynamics, hoisted_parameters
from cbopt.simulate import integrator_for

from _helpers import hypothesis_settings

PI = math.pi


def _clear() -> None:
    model_for_structure.cache_clear()
    fast_dynamics.cache_clear()
    integrator_for.cache_clear()


@pytest.fixture
def fresh_models():
    """Models built afresh inside the test, and again afterwards."""
    _clear()
    yield
    _clear()


def _case(seed: int, n: int, m: int):
    rng = np.random.default_rng(seed)
    graph = random_graph(n, m, rng)
    alpha = rng.uniform(-PI, PI, n)
    mu = rng.uniform(0.2, 3.0, n)
    x = np.column_stack([rng.normal(0.0, 2.0 * math.sqrt(n), (n, 2)), rng.uniform(-PI, PI, n)])
    return graph, alpha, mu, x.reshape(-1)


def _rel(a, b) -> float:
    a, b = np.asarray(a, dtype=float).ravel(), np.asarray(b, dtype=float).ravel()
    return float(np.max(np.abs(a - b) / np.maximum(1.0, np.abs(b))))


@hypothesis_settings(25)
@given(st.integers(2, 12), st.integers(0, 10), st.integers(0, 2**31))
def test_fast_rhs_equals_the_analysed_model(m, branches, seed):
    graph, alpha, mu, x = _case(seed, m + branches, m)
    f, _ = fast_dynamics(GraphStructure.of(graph))
    fast = np.array(f(x, hoisted_parameters(alpha, mu)))
    model = np.array(model_for(graph).dynamics(x, np.concatenate([alpha, mu])))
    assert _rel(fast, model) <= 1e-14
    # the numpy twin of the steering is the model's too
    _, _, _, u = shape_controls_numeric(x.reshape(-1, 3), np.asarray(graph.targets), alpha, mu)
    assert _rel(u, model.reshape(-1, 3)[:, 2]) <= 1e-14


def test_compiled_fast_rhs_equals_the_analysed_model(monkeypatch, tmp_path, fresh_models):
    monkeypatch.setenv("CBOPT_COMPILE_MIN_AGENTS", "1")
    monkeypatch.setenv("CBOPT_CACHE_DIR", str(tmp_path))
    graph, alpha, mu, x = _case(7, 9, 4)
    f, how = fast_dynamics(GraphStructure.of(graph))
    if how != "compiled":
        pytest.skip("no C compiler")
    fast = np.array(f(x, hoisted_parameters(alpha, mu)))
    model = np.array(model_for(graph).dynamics(x, np.concatenate([alpha, mu])))
    assert _rel(fast, model) <= 1e-14


def _everything(graph, alpha, mu, x) -> dict:
    """Every quantity that depends on the steering law, from its public entry points."""
    model = model_for(graph)
    p = np.concatenate([alpha, mu])
    f, _ = fast_dynamics(GraphStructure.of(graph))
    kappa, theta, rho = (np.array(v).ravel() for v in model.shape(x))
    comp = graph.components[0]
    rt = rho / rho[comp.reference]
    targets = np.asarray(graph.targets)
    return {
        "dynamics": np.array(model.dynamics(x, p)),
        "fast": np.array(f(x, hoisted_parameters(alpha, mu))),
        "controls": np.array(model.controls(x, p)),
        "shape_dynamics": np.array(model.shape_dynamics(kappa, theta, rho, p)[1]),
        "pure_shape": np.array(model.pure_shape_dynamics(theta, rt, alpha)[0]),
        "numpy": shape_controls_numeric(x.reshape(-1, 3), targets, alpha, mu)[3],
        "numpy_shape": controls_numeric(kappa, theta, rho, alpha, mu),
    }


def test_every_model_follows_the_one_law(monkeypatch, fresh_models):
    graph, alpha, mu, x = _case(3, 6, 3)
    before = _everything(graph, alpha, mu, x)
    original = law.steering

    def turned(*args):  # the law plus a constant turn rate
        return original(*args) + 0.25

    monkeypatch.setattr(law, "steering", turned)
    _clear()
    after = _everything(graph, alpha, mu, x)
    for name, value in before.items():
        assert _rel(after[name], value) > 1e-3, name
    # the headings' rates moved by exactly the added turn rate, in both full models
    for name in ("dynamics", "fast"):
        delta = (after[name] - before[name]).reshape(-1, 3)
        np.testing.assert_allclose(delta[:, 2], 0.25, atol=1e-12)
        np.testing.assert_allclose(delta[:, :2], 0.0, atol=0.0)
