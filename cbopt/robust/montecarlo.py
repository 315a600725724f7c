"""The ``robust`` study task: does a station hold on non-ideal agents?

One case is one run: the collective starts exactly on the named equilibrium
(reference arc of length 1) and is simulated with a `cbopt.robot.RobotModel`
drawn from the case's ``seed``:

- bearing noise ``noise`` (rad, redrawn every ``noise_dt``) seeded by ``seed``;
- alpha errors uniform in ``[-alpha_error, alpha_error]`` and relative gain
  errors uniform in ``[-mu_error, mu_error]``, per agent, drawn from
  ``numpy.random.default_rng([seed, 1])`` (alpha errors first);
- turn rates limited to ``u_max`` (0: unlimited) by ``saturation``; speeds
  ``speed`` (per agent, default 1).

After the ``transient`` (time units) an agent *holds* its station when its shape
variables stay within ``tol`` of the equilibrium's: ``|theta_i - theta_i*|``
(rad, wrapped) and ``|rho_i / rho_ref - rho_tilde_i*|``. Also reported: the lag
error (agent i's heading lag ``sense (phi_target - phi_i)`` against the
equilibrium's, rad, after the transient), whether the run collided, and the
peak applied ``|u|``. `summarise` turns the runs into fractions with 95 %
Wilson intervals.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from ..errors import CBoptError
from ..robot import RobotModel
from ..stats import wilson_interval
from ..study.registry import Metric, Param, Task
from ..study.tasks import equilibrium_name, system_from_params

__all__ = [
    "ROBUST_METRICS",
    "ROBUST_PARAMS",
    "TASKS",
    "fraction",
    "named_equilibrium",
    "robot_for",
    "robust_task",
    "station_errors",
    "summarise",
]

ROBUST_PARAMS: dict[str, Param] = {
    "equilibrium": Param("str", "circling", doc="the equilibrium: circling, pure_shape_k<k>"),
    "u_max": Param("number", 0.0, minimum=0.0, doc="turn-rate limit (rad/time; 0: none)"),
    "saturation": Param("str", "hard", choices=("smooth", "hard"), doc="kind of limit"),
    "noise": Param("number", 0.0, minimum=0.0, doc="bearing noise standard deviation (rad)"),
    "noise_dt": Param("number", 0.5, positive=True, doc="noise redraw interval (time)"),
    "alpha_error": Param("number", 0.0, minimum=0.0, doc="alpha errors in [-D, D] (rad)"),
    "mu_error": Param("number", 0.0, minimum=0.0, maximum=0.99, doc="relative mu errors"),
    "speed": Param("numbers", 1.0, positive=True, doc="speeds (length per time; 1: unit)"),
    "seed": Param("int", 0, minimum=0, doc="seed of the run's noise and mismatch"),
    "t_final": Param("number", 60.0, positive=True, maximum=1e5, doc="simulated time"),
    "transient": Param("number", 30.0, minimum=0.0, doc="time before the station is judged"),
    "tol": Param("number", 0.1, positive=True, doc="shape tolerance (rad and rho_tilde)"),
    "collision_distance": Param("number", 1e-2, positive=True, doc="collision arc length"),
    "rtol": Param("number", 1e-8, minimum=1e-12, maximum=1e-4, doc="CVODES tolerance"),
}
ROBUST_METRICS: dict[str, Metric] = {
    "within": Metric("bool", "every agent held its station after the transient"),
    "collided": Metric("bool", "the run ended in a collision"),
    "status": Metric("str", "success, collision or failed"),
    "shape_error": Metric("number", "max shape error after the transient (rad / rho_tilde)"),
    "lag_error": Metric("number", "max heading-lag error after the transient (rad)"),
    "peak_u": Metric("number", "peak applied |u| (rad per time)"),
    "agents.<label>.within": Metric("bool", "this agent held its station"),
    "agents.<label>.shape_error": Metric("number", "its max shape error"),
    "agents.<label>.lag_error": Metric("number", "its max lag error (rad)"),
}


def robot_for(params: Mapping[str, object], labels: Sequence) -> RobotModel:
    """The `RobotModel` of a case (the draws of the module docstring)."""
    n = len(labels)
    seed = int(params["seed"])
    rng = np.random.default_rng([seed, 1])
    d_alpha = rng.uniform(-1.0, 1.0, n) * float(params["alpha_error"])
    d_mu = rng.uniform(-1.0, 1.0, n) * float(params["mu_error"])
    u_max = float(params["u_max"])
    return RobotModel(
        u_max=u_max if u_max > 0 else None,
        saturation=str(params["saturation"]),
        noise=float(params["noise"]),
        noise_dt=float(params["noise_dt"]),
        seed=seed,
        alpha_error=tuple(d_alpha.tolist()),
        mu_error=tuple(d_mu.tolist()),
        speed=tuple(float(params[f"speed.{lab}"]) for lab in labels),
    )


def named_equilibrium(system, name: str):
    """The existing equilibrium called `name` (`cbopt.study.tasks.equilibrium_name`)."""
    from ..equilibria import equilibria

    found = {equilibrium_name(e): e for e in equilibria(system)}
    e = found.get(name)
    if e is None or not e.exists:
        have = ", ".join(k for k, v in found.items() if v.exists) or "none"
        raise CBoptError(f"no existing equilibrium {name!r} (existing: {have})")
    if e.kind == "rectilinear":
        raise CBoptError("the robust study needs an isolated station: circling or pure_shape_k<k>")
    return e


def station_errors(traj, eq, transient: float) -> dict:
    """Per-agent shape and lag errors of a run after `transient` (see module doc)."""
    g = eq.system.graph
    keep = traj.time >= transient
    ref = g.components[0].reference
    theta, rho = traj.theta[keep], traj.rho[keep]
    phi = traj.states[keep, :, 2]
    alpha = np.asarray(eq.system.alpha)
    sense = math.copysign(1.0, math.sin(alpha[ref] - float(eq.tau)))
    lag_star = sense * (alpha - np.asarray(eq.theta) - np.pi)
    lag = sense * (phi[:, list(g.targets)] - phi)
    wrap = lambda a: np.abs(np.angle(np.exp(1j * a)))  # noqa: E731
    e_theta = wrap(theta - np.asarray(eq.theta))
    e_rho = np.abs(rho / rho[:, [ref]] - np.asarray(eq.rho_tilde))
    shape = np.maximum(e_theta, e_rho).max(axis=0) if keep.any() else np.full(g.n, np.inf)
    lag_err = wrap(lag - lag_star).max(axis=0) if keep.any() else np.full(g.n, np.inf)
    return {"shape": shape, "lag": lag_err}


def robust_task(params: Mapping[str, object]) -> dict:
    """One Monte-Carlo run of a station on non-ideal agents (module docstring)."""
    from ..simulate import simulate

    system = system_from_params(params)
    eq = named_equilibrium(system, str(params["equilibrium"]))
    t_final = float(params["t_final"])
    t = np.linspace(0.0, t_final, max(2, round(10 * t_final)) + 1)
    traj = simulate(
        system,
        eq.full_state(),
        t,
        robot=robot_for(params, system.graph.labels),
        collision_distance=float(params["collision_distance"]),
        rtol=float(params["rtol"]),
        atol=float(params["rtol"]) * 1e-2,
    )
    collided = traj.status == "collision"
    err = station_errors(traj, eq, float(params["transient"]))
    tol = float(params["tol"])
    ok = (err["shape"] <= tol) & (traj.status == "success")
    agents = {
        str(lab): {
            "within": bool(ok[i]),
            "shape_error": float(err["shape"][i]),
            "lag_error": float(err["lag"][i]),
        }
        for i, lab in enumerate(system.graph.labels)
    }
    finite = lambda v: float(v) if np.isfinite(v) else None  # noqa: E731
    return {
        "within": bool(ok.all()),
        "collided": collided,
        "status": traj.status,
        "shape_error": finite(err["shape"].max()),
        "lag_error": finite(err["lag"].max()),
        "peak_u": float(np.max(np.abs(traj.stats["turn_rates"]))),
        "agents": agents,
    }


TASKS = (
    Task(
        "robust",
        robust_task,
        1,
        ROBUST_PARAMS,
        doc="one Monte-Carlo run of a station on non-ideal agents",
        metrics=ROBUST_METRICS,
    ),
)
"""The module's built-in study tasks (see `cbopt.study.registry.builtin_tasks`)."""


# ------------------------------------------------------------------ summary
def fraction(flags: Sequence[bool]) -> dict:
    """``{"fraction", "low", "high", "runs"}`` of a list of outcomes (Wilson 95 %)."""
    k, n = int(sum(bool(f) for f in flags)), len(flags)
    low, high = wilson_interval(k, n) if n else (0.0, 1.0)
    return {"fraction": k / n if n else None, "low": low, "high": high, "runs": n}


def summarise(results: Sequence[Mapping], labels: Sequence[str]) -> dict:
    """Fractions (with intervals), worst lag error and peak ``|u|`` over runs' results."""
    lags = [r["lag_error"] for r in results if r["lag_error"] is not None]
    return {
        "within": fraction([r["within"] for r in results]),
        "collided": fraction([r["collided"] for r in results]),
        "agents": {
            lab: {
                "within": fraction([r["agents"][lab]["within"] for r in results]),
                "worst_lag_error": max(
                    (r["agents"][lab]["lag_error"] for r in results), default=None
                ),
            }
            for lab in labels
        },
        "worst_lag_error": max(lags) if lags else None,
        "lag_errors": sorted(lags),
        "peak_u": max((r["peak_u"] for r in results), default=None),
    }
