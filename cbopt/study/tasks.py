"""The built-in study tasks: ``simulate``, ``equilibria`` and ``stability``.

Each task turns one case's resolved parameters into a JSON-ready dictionary
whose nested keys flatten (with dots) into export columns. Tasks build their
own systems and initial states from the parameters; the CasADi integrators
they use are cached per worker process by `cbopt.simulate`.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

from ..graph import PursuitGraph
from ..simulate import RTOL_RANGE
from ..system import CBSystem
from .registry import Metric, Param, Task

__all__ = [
    "EQUILIBRIA_METRICS",
    "SIMULATE_METRICS",
    "SIMULATE_PARAMS",
    "STABILITY_METRICS",
    "STABILITY_PARAMS",
    "TASKS",
    "equilibria_task",
    "equilibrium_name",
    "initial_state",
    "sample_count",
    "sim_options",
    "simulate_task",
    "stability_task",
    "system_from_params",
    "timepts",
]

SIMULATE_PARAMS: dict[str, Param] = {
    "t_final": Param(
        "number", 200.0, positive=True, doc="simulated time (time units)", maximum=1e6
    ),
    "samples": Param(
        "int",
        None,
        doc="output samples (automatic: 10 per unit time, >= 200)",
        minimum=2,
        maximum=10_000_000,
    ),
    "seed": Param("int", 0, doc="seed of the random start", minimum=0),
    "start": Param(
        "str",
        "random",
        choices=("random", "manifold"),
        doc="random: generic start; manifold: CB headings",
    ),
    "method": Param(
        "str", "cvodes", choices=("cvodes", "rk"), doc="CVODES (adaptive) or fixed-step RK4"
    ),
    "rtol": Param(
        "number",
        1e-8,
        doc="CVODES relative tolerance",
        minimum=RTOL_RANGE[0],
        maximum=RTOL_RANGE[1],
    ),
    "atol": Param(
        "number",
        1e-10,
        doc="CVODES absolute tolerance",
        minimum=RTOL_RANGE[0],
        maximum=RTOL_RANGE[1],
    ),
    "collision_distance": Param(
        "number", 1e-3, positive=True, doc="an arc this short is a collision (length units)"
    ),
    "classify": Param("bool", True, doc="classify the outcome (cbopt.classify)"),
}
STABILITY_PARAMS: dict[str, Param] = {
    "tol": Param(
        "number",
        1e-8,
        positive=True,
        doc="real parts within tol of 0 are marginal (1/tau)",
        maximum=1.0,
    ),
    "rho_ref": Param("number", 1.0, positive=True, doc="reference arc length of real-time spectra"),
}

_CLASSIFIER_NUMBERS: dict[str, Metric] = {
    "numbers.manifold_error": Metric("number", "max |kappa - alpha| at the end of the run (rad)"),
    "numbers.tau_horizon": Metric("number", "rescaled time the classifier continued for"),
    "numbers.tau_horizon_cap_hit": Metric(
        "bool", "the cap on the continued rescaled time cut the horizon short"
    ),
    "numbers.slowest_rate_tau": Metric(
        "number", "slowest decay rate of the candidate equilibrium (1/tau)"
    ),
    "numbers.candidate": Metric("str", "the equilibrium the run approaches (adapted horizon)"),
    "numbers.shape_drift": Metric("number", "max change of the shape over the last quarter"),
    "numbers.lambda_dot": Metric("number", "d ln rho_ref / d tau = d rho_ref / dt (unit-free)"),
    "numbers.heading_spread": Metric("number", "max |x_i - x_ref| of the unit velocities"),
    "numbers.turn_rate_tau": Metric("number", "reference arc's turn rate (rad per unit tau)"),
    "numbers.period_tau": Metric("number", "period of a periodic shape (rescaled time)"),
    "numbers.period_spread": Metric("number", "relative spread of the measured periods"),
    "numbers.return_spread": Metric("number", "relative spread of the return states"),
    "numbers.amplitude": Metric("number", "largest shape-feature range over the last half"),
    "numbers.returns": Metric("int", "number of returns the period was measured on"),
    "numbers.time": Metric("number", "collision time (time units)"),
    "numbers.tau": Metric("number", "rescaled time of a collision or closing-in ahead"),
    "numbers.extra_time": Metric("number", "real time simulated past the run to confirm it"),
    "numbers.distance": Metric("number", "arc length at the collision or closest approach"),
    "numbers.rho_tilde": Metric("number", "smallest rho_tilde of a closing arc"),
    "numbers.agents": Metric("list", "the two agents of a collision or closing arc"),
}
SIMULATE_METRICS: dict[str, Metric] = {
    "outcome": Metric("str", "classification (cbopt.classify.KINDS), None if not classified"),
    "outcome_message": Metric("str", "the classifier's sentence"),
    "status": Metric("str", "success, collision or failed"),
    "message": Metric("str", "how the run ended"),
    "t_end": Metric("number", "time of the last sample (collision time if one occurred)"),
    "collision.time": Metric("number", "collision time (time units)"),
    "collision.agents": Metric("list", "the two colliding agents"),
    "collision.distance": Metric("number", "arc length at the collision"),
    "rho_min": Metric("number", "shortest arc length at the end of the run (length units)"),
    "rho_max": Metric("number", "longest arc length at the end of the run (length units)"),
    **_CLASSIFIER_NUMBERS,
}
_STATION = "<equilibrium>.agents.<label>"
EQUILIBRIA_METRICS: dict[str, Metric] = {
    "existing": Metric("list", "names of the equilibria that exist"),
    "<equilibrium>.kind": Metric("str", "rectilinear, circling or pure_shape"),
    "<equilibrium>.k": Metric("int", "winding number (circling) or index of tau_k"),
    "<equilibrium>.exists": Metric("bool", "whether the equilibrium exists"),
    "<equilibrium>.reason": Metric("str", "the failed condition, naming the agent"),
    "<equilibrium>.component": Metric("int", "index of the graph component"),
    "<equilibrium>.tau": Metric("number", "pure-shape parameter tau_k (rad; circling 0)"),
    "<equilibrium>.lambda_dot": Metric("number", "d ln rho_ref / d tau at the equilibrium"),
    "<equilibrium>.agents": Metric("table", "per-agent station (empty if absent)"),
    f"{_STATION}.pursues": Metric("label", "the agent's target"),
    f"{_STATION}.theta": Metric("number", "theta of the agent's arc (rad)"),
    f"{_STATION}.rho_tilde": Metric("number", "rho of the agent's arc / rho_ref"),
    f"{_STATION}.tier": Metric("int", "0 on the cycle, 1 for a branch off it, ..."),
    f"{_STATION}.lag": Metric("number", "circling: lag behind its target, [0, 2 pi) rad"),
    f"{_STATION}.lag_ref": Metric("number", "circling: lag behind the reference agent (rad)"),
    "<rectilinear>.continuum_dim": Metric("int", "dimension of the family of side lengths"),
    "<rectilinear>.cycle_continuum_dim": Metric("int", "the same, of the cycle alone"),
    "<rectilinear>.collinear": Metric("bool", "the cycle's alphas are collinear"),
    "<circling>.radius_tilde": Metric("number", "circle radius / rho_ref"),
    "<circling>.turn_rate_tau": Metric("number", "turn rate in rescaled time (rad per tau)"),
    "<circling>.sense": Metric("str", "ccw or cw"),
    "<circling>.winding": Metric("int", "times the cycle polygon winds around the centre"),
    "<circling>.offset": Metric("number", "sum of the cycle's alphas minus k pi (rad)"),
    "<circling>.lambda_dot_computed": Metric(
        "number", "growth rate at that offset (0 when exactly circling)"
    ),
    "<pure_shape>.same_as_circling": Metric("bool", "tau_k = 0 mod pi: the circling solution"),
}
STABILITY_METRICS: dict[str, Metric] = {
    "stable": Metric("list", "names of the stable equilibria"),
    "n_exist": Metric("int", "how many equilibria exist"),
    "<equilibrium>.exists": Metric("bool", "whether the equilibrium exists"),
    "<equilibrium>.verdict": Metric("str", "stable, unstable, marginal or absent"),
    "<equilibrium>.max_real": Metric(
        "number", "largest non-neutral real part (1/tau); None if absent"
    ),
    "<equilibrium>.k": Metric("int", "winding number (circling) or index of tau_k"),
    "<equilibrium>.tau": Metric("number", "pure-shape parameter tau_k (rad); None if absent"),
    "<equilibrium>.reason": Metric("str", "why it does not exist (empty if it does)"),
    "<equilibrium>.eigenvalues_tau": Metric("list", "eigenvalues in tau as [re, im] pairs"),
}


@functools.lru_cache(maxsize=256)
def _graph(spec: str) -> PursuitGraph:
    return PursuitGraph.from_string(spec)


def system_from_params(params: Mapping[str, object]) -> CBSystem:
    """The `CBSystem` of a case (``graph``, ``alpha.<label>``, ``mu.<label>``)."""
    graph = _graph(str(params["graph"]))
    alpha = tuple(float(params[f"alpha.{lab}"]) for lab in graph.labels)
    mu = tuple(float(params[f"mu.{lab}"]) for lab in graph.labels)
    return CBSystem(graph, alpha, mu)


def sample_count(params: Mapping[str, object]) -> int:
    """Output samples of a simulation case: ``samples``, or 10 per unit time (>= 200)."""
    return int(params["samples"] or max(200, round(10 * float(params["t_final"])) + 1))


def timepts(params: Mapping[str, object]) -> np.ndarray:
    """Output times ``linspace(0, t_final, samples)`` of a simulation case."""
    return np.linspace(0.0, float(params["t_final"]), sample_count(params))


def initial_state(system: CBSystem, params: Mapping[str, object]) -> np.ndarray:
    """The seeded random (or CB-manifold) start of a simulation case."""
    from ..initial import manifold_state, random_state

    if params["start"] == "manifold":
        return manifold_state(system, seed=int(params["seed"]))
    return random_state(system.graph, seed=int(params["seed"]))


def sim_options(params: Mapping[str, object]) -> dict:
    """Keyword options of `cbopt.simulate` named by a case: its method and collision distance."""
    from ..simulate import IntegratorMethod

    method = IntegratorMethod(str(params["method"]), rtol=params["rtol"], atol=params["atol"])
    return {"method": method, "collision_distance": params["collision_distance"]}


def simulate_task(params: Mapping[str, object]) -> dict:
    """Simulate from a seeded start and classify the outcome.

    Returns ``outcome`` (a `cbopt.classify.KINDS` entry, or None without
    classification), ``outcome_message``, ``numbers`` (the classifier's),
    ``status``, ``message``, ``t_end``, ``collision`` (None or time/agents/distance)
    and the final arc lengths ``rho_min`` / ``rho_max``.
    """
    from ..simulate import simulate

    system = system_from_params(params)
    traj = simulate(system, initial_state(system, params), timepts(params), **sim_options(params))
    return simulate_result(traj, params)


def simulate_result(traj, params: Mapping[str, object], outcome=None) -> dict:
    """The result of `simulate_task` for a case's run `traj` (classified if the case asks).

    `outcome`: the run's `cbopt.classify.classify` outcome, if already known.
    """
    from ..classify import classify
    from ..sampling import arc_lengths_squared

    if not params["classify"]:
        outcome = None
    elif outcome is None:
        outcome = classify(traj)
    last = traj.states[-1:].reshape(1, -1)  # flat (1, 3n)
    rho_end = np.sqrt(arc_lengths_squared(last, np.asarray(traj.graph.targets))[0])
    return {
        "outcome": outcome.kind if outcome else None,
        "outcome_message": outcome.message if outcome else "",
        "status": traj.status,
        "message": traj.message,
        "t_end": traj.t_final,
        "collision": traj.collision.as_dict() if traj.collision else None,
        "rho_min": float(rho_end.min()),
        "rho_max": float(rho_end.max()),
        "numbers": dict(outcome.numbers) if outcome else {},
    }


def equilibrium_name(e) -> str:
    """Result key of an equilibrium: ``rectilinear``, ``circling``, ``pure_shape_k1``.

    Equilibria of component c > 0 carry a ``c<c>.`` prefix.
    """
    name = f"pure_shape_k{e.k}" if e.kind == "pure_shape" else e.kind
    return f"c{e.component}.{name}" if e.component else name


def equilibria_task(params: Mapping[str, object]) -> dict:
    """Every equilibrium of every component (`cbopt.equilibria`), keyed by name.

    Each entry is the equilibrium's ``as_dict()``; ``existing`` lists the
    names of those that exist.
    """
    from ..equilibria import equilibria

    out: dict = {}
    existing = []
    for e in equilibria(system_from_params(params)):
        name = equilibrium_name(e)
        out[name] = e.as_dict()
        if e.exists:
            existing.append(name)
    return {"existing": existing, **out}


def stability_task(params: Mapping[str, object]) -> dict:
    """Linear stability of every equilibrium (`cbopt.stability.stability_all`).

    Per equilibrium name: ``exists``, ``verdict`` (``stable``, ``unstable``,
    ``marginal`` or ``absent``), ``max_real`` (largest non-neutral real part in
    tau; None if absent or no non-neutral spectrum), ``k``, ``tau``, ``reason``,
    ``eigenvalues_tau`` ([re, im] pairs). Also ``stable`` (names) and ``n_exist``.
    """
    from ..stability import stability_all

    pairs = stability_all(
        system_from_params(params), tol=float(params["tol"]), rho_ref=float(params["rho_ref"])
    )
    out: dict = {}
    stable, exist = [], 0
    for e, r in pairs:
        name = equilibrium_name(e)
        entry = {
            "exists": e.exists,
            "verdict": r.verdict if r is not None else "absent",
            "max_real": r.max_real if r is not None else None,
            "k": e.k,
            "tau": e.tau if e.exists else None,
            "reason": e.reason,
            "eigenvalues_tau": [[v.real, v.imag] for v in r.eigenvalues_tau] if r else [],
        }
        exist += e.exists
        if entry["verdict"] == "stable":
            stable.append(name)
        out[name] = entry
    return {"stable": stable, "n_exist": exist, **out}


def simulate_many(cases, engine: str) -> list:
    """`simulate_task` of many cases at once (`cbopt.study.batched.simulate_many`)."""
    from .batched import simulate_many as run_many

    return run_many(cases, engine)


TASKS = (
    Task(
        "simulate",
        simulate_task,
        1,
        SIMULATE_PARAMS,
        doc="simulate and classify",
        metrics=SIMULATE_METRICS,
        batch=simulate_many,
    ),
    Task(
        "equilibria",
        equilibria_task,
        1,
        {},
        doc="equilibria of every component",
        metrics=EQUILIBRIA_METRICS,
    ),
    Task(
        "stability",
        stability_task,
        1,
        STABILITY_PARAMS,
        doc="eigenvalue stability",
        metrics=STABILITY_METRICS,
    ),
)
"""The module's built-in study tasks (see `cbopt.study.registry.builtin_tasks`)."""
