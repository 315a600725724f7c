"""Study tasks for design: coverage placement, transient steering, feedback holding.

``coverage`` places k new agents on a circling collective to maximise the
smallest phase gap (`cbopt.placement.cover`); ``transient`` steers a branch agent
from one station to another by direct multiple shooting
(`cbopt.steering.steer_to_station`); ``feedback`` holds an unstable station by
LQR state feedback (`cbopt.steering.hold_station`). The ``steering_figures``
report generator draws the worked examples' figures into the study folder.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

from .registry import Metric, Param, Task
from .report import ReportContext
from .tasks import system_from_params

__all__ = [
    "COVERAGE_METRICS",
    "COVERAGE_PARAMS",
    "FEEDBACK_METRICS",
    "FEEDBACK_PARAMS",
    "STEER_PARAMS",
    "TASKS",
    "TRANSIENT_METRICS",
    "coverage_task",
    "feedback_task",
    "steering_figures",
    "transient_task",
]

COVERAGE_PARAMS = {
    "k": Param("int", required=True, doc="number of new agents"),
    "min_margin": Param("number", 0.1, doc="smallest admissible margin (1/tau)"),
    "min_separation": Param("angle", 0.0, doc="smallest phase gap between stations (rad)"),
}

COVERAGE_METRICS = {
    "success": Metric("bool", "every agent placed with every constraint met"),
    "message": Metric("str", "what was placed, or which constraint binds"),
    "smallest_gap_deg": Metric("number", "smallest phase gap of the whole collective (deg)"),
    "smallest_margin": Metric("number", "smallest margin of a new agent (1/tau)"),
    "parents.<label>": Metric("label", "the agent each new agent pursues"),
}


def coverage_task(params: Mapping[str, object]) -> dict:
    """Place ``k`` agents for coverage; report the smallest gap and margins."""
    from ..placement import cover

    system = system_from_params(params)
    res = cover(
        system,
        int(params["k"]),
        min_margin=float(params["min_margin"]),
        min_separation=float(params["min_separation"]),
    )
    margins = [a.margin for a in res.agents.values()]
    return {
        "success": res.success,
        "message": res.message,
        "smallest_gap_deg": math.degrees(float(res.smallest_gap)),
        "smallest_margin": min(margins) if margins else None,
        "parents": {str(lab): a.pursues for lab, a in res.agents.items()},
    }


STEER_PARAMS = {
    "agent": Param("label", required=True, doc="the branch agent to steer"),
    "start_alpha": Param("angle", required=True, doc="alpha of the station it starts on (rad)"),
    "lag": Param("angle", required=True, doc="station lag behind its target (rad)"),
    "t_final": Param("number", 6.0, positive=True, doc="arrival time (time units)"),
    "segments": Param("int", 10, doc="piecewise-constant alpha segments"),
    "u_max": Param(
        "number", 3.0, positive=True, doc="bound on the steering rate |u| (rad per time unit)"
    ),
    "safety": Param(
        "number", 0.2, positive=True, doc="distance kept to every agent (length units)"
    ),
    "hessian": Param("str", "exact", choices=("exact", "limited-memory"), doc="IPOPT Hessian"),
}

TRANSIENT_METRICS = {
    "success": Metric("bool", "IPOPT converged and an independent run meets every requirement"),
    "message": Metric("str", "solver outcome, or the constraint that refused the station"),
    "predicted_error": Metric("number", "station error at t_final of the NLP's last node"),
    "simulated_error": Metric("number", "station error at t_final in an independent run"),
    "final_lag": Metric("number", "lag behind the target reached at t_final (rad)"),
    "max_abs_u": Metric("number", "largest |steering rate| along the run (1/time)"),
    "min_rho": Metric("number", "shortest arc length over the simulated run (length units)"),
    "min_clearance": Metric("number", "shortest distance from the agent to any other"),
    "alpha": Metric("list", "the piecewise-constant alpha schedule (rad)"),
}


def transient_task(params: Mapping[str, object]) -> dict:
    """Steer ``agent`` from its ``start_alpha`` station to ``lag`` by ``t_final``."""
    from ..steering import ShootingOptions, branch_station, steer_to_station

    system = system_from_params(params)
    label = params["agent"]
    x0 = branch_station(system, label, alpha=float(params["start_alpha"])).equilibrium
    res = steer_to_station(
        system,
        label,
        x0.full_state(),
        float(params["lag"]),
        float(params["t_final"]),
        u_max=float(params["u_max"]),
        safety_distance=float(params["safety"]),
        options=ShootingOptions(
            segments=int(params["segments"]), hessian=str(params["hessian"]), method="rk"
        ),
    )
    d = res.as_dict()
    keep = (
        "success",
        "message",
        "predicted_error",
        "simulated_error",
        "final_lag",
        "max_abs_u",
        "min_rho",
        "min_clearance",
        "alpha",
    )
    return {k: d[k] for k in keep if k in d}


FEEDBACK_PARAMS = {
    "agent": Param("label", required=True, doc="the branch agent to hold"),
    "lag": Param("angle", required=True, doc="station lag behind its target (rad)"),
    "design": Param(
        "str",
        "heading",
        choices=("shape", "heading"),
        doc="LQR on (theta, rho_tilde), or with the heading lag",
    ),
    "t_final": Param("number", 60.0, positive=True, doc="simulated time (time units)"),
}

FEEDBACK_METRICS = {
    "success": Metric("bool", "the closed loop ends with station error <= tol"),
    "message": Metric("str", "what the closed loop achieved"),
    "initial_error": Metric("number", "station error at the start (theta, rho_tilde norm)"),
    "final_error": Metric("number", "closed-loop station error at t_final"),
    "open_final_error": Metric("number", "open-loop station error at t_final"),
    "open_max_error": Metric("number", "largest open-loop station error"),
    "settling_time": Metric("number", "last time the closed-loop error exceeds tol"),
    "closed_loop_poles": Metric("list", "closed-loop poles in tau as [re, im] pairs"),
    "gain": Metric("list", "the gain of alpha_b = alpha* + gain @ (x_b - x_b*)"),
}


def feedback_task(params: Mapping[str, object]) -> dict:
    """Hold ``agent`` at ``lag`` by LQR feedback; compare with the open loop."""
    from ..steering import hold_station

    system = system_from_params(params)
    res = hold_station(
        system,
        params["agent"],
        float(params["lag"]),
        design=str(params["design"]),
        t_final=float(params["t_final"]),
    )
    d = res.as_dict()
    keep = (
        "success",
        "message",
        "initial_error",
        "final_error",
        "open_final_error",
        "open_max_error",
        "settling_time",
        "closed_loop_poles",
        "gain",
    )
    return {k: d[k] for k in keep if k in d}


def steering_figures(context: ReportContext) -> list[str]:
    """Run the worked examples once and link their figures (skipped in tiny mode)."""
    if context.spec.folder.endswith("-tiny"):
        return ["_Worked-example figures are drawn only by the full study._", ""]
    from ..plotting.steering import feedback_demo, transient_demo

    which = context.options.get("examples", ["transient", "feedback"])
    lines = ["## Worked examples", ""]
    for name, demo in (("transient", transient_demo), ("feedback", feedback_demo)):
        if name in which:
            out = demo(context.folder)
            fig = Path(out["figure"]).resolve().relative_to(context.folder.resolve())
            lines += [f"### {name}", "", f"![{name}]({fig})", ""]
    return lines


TASKS = (
    Task(
        "coverage",
        coverage_task,
        1,
        COVERAGE_PARAMS,
        doc="coverage placement",
        metrics=COVERAGE_METRICS,
    ),
    Task(
        "transient",
        transient_task,
        2,
        STEER_PARAMS,
        doc="transient-aware placement",
        metrics=TRANSIENT_METRICS,
    ),
    Task(
        "feedback",
        feedback_task,
        2,
        FEEDBACK_PARAMS,
        doc="holding a station by LQR",
        metrics=FEEDBACK_METRICS,
    ),
)
"""The module's built-in study tasks (see `cbopt.study.registry.builtin_tasks`)."""
