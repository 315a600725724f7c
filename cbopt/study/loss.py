"""The ``loss`` study task: which agents notice when one agent is lost.

The collective is simulated twice from the same seeded start: once intact and
once losing agent ``agent`` at ``t = loss_at * t_final`` (`cbopt.schedule.Loss`,
its pursuers re-targeted by ``retarget``, default ``"target"``: they take over
its target). The intact run is split at the same time, so both runs share the
first half bit for bit. An agent *changed* when its position ever deviates
from the intact run by more than ``threshold`` (same unit as positions; the
default 1e-3 sits far above the CVODES error of the two integrations, about
1e-5 at ``rtol = 1e-8`` over 100 time units, and far below the deviations of
re-targeted agents, 0.1 and more).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from .registry import Metric, Param, Task
from .tasks import SIMULATE_PARAMS, initial_state, sim_options, system_from_params, timepts

__all__ = [
    "LOSS_METRICS",
    "LOSS_PARAMS",
    "TASKS",
    "loss_task",
]

LOSS_PARAMS: dict[str, Param] = {
    **SIMULATE_PARAMS,
    "t_final": Param(
        "number", 100.0, positive=True, doc="simulated time (time units)", maximum=1e6
    ),
    "agent": Param("label", required=True, doc="the agent that is lost"),
    "loss_at": Param(
        "number", 0.5, positive=True, doc="loss time as a fraction of t_final, in (0, 1)"
    ),
    "retarget": Param("str", "target", choices=("target", "reject"), doc="re-targeting rule"),
    "threshold": Param(
        "number",
        1e-3,
        positive=True,
        doc="position deviation that counts as changed (length units)",
    ),
}

LOSS_METRICS: dict[str, Metric] = {
    "lost": Metric("label", "the agent that is lost"),
    "loss_time": Metric("number", "time of the loss (time units)"),
    "applied": Metric("bool", "False when the run collided before the loss time"),
    "status": Metric("str", "success, collision or failed (the run with the loss)"),
    "message": Metric("str", "how the run with the loss ended"),
    "collision.time": Metric("number", "collision time (time units)"),
    "collision.agents": Metric("list", "the two colliding agents"),
    "collision.distance": Metric("number", "arc length at the collision"),
    "changed": Metric("list", "labels of the other agents whose paths changed"),
    "unchanged": Metric("list", "labels of the other agents whose paths did not change"),
    "deviation.<label>": Metric("number", "max position deviation from the intact run"),
    "outcome_after": Metric("str", "classification of the reduced collective, or None"),
}


def loss_task(params: Mapping[str, object]) -> dict:
    """Simulate with and without losing ``agent``; report who changed.

    Returns ``lost``, ``loss_time``, ``applied`` (False when the run collided
    before the loss time, so nothing was lost), ``status`` / ``message`` /
    ``collision`` of the run with the loss, ``changed`` and ``unchanged``
    (labels of the other agents), ``deviation`` (label -> max position deviation), and
    ``outcome_after`` (classification of the reduced collective, or None).
    """
    from ..classify import classify
    from ..schedule import Loss, simulate_schedule
    from ..simulate import simulate

    system = system_from_params(params)
    graph = system.graph
    lost = graph.label(graph.index(params["agent"]))
    t = timepts(params)
    t_loss = float(params["loss_at"]) * float(t[-1])
    if not 0.0 < t_loss < t[-1]:
        raise ValueError(f"loss_at must be in (0, 1), got {params['loss_at']}")
    t = np.union1d(t, [t_loss])
    cut = int(np.searchsorted(t, t_loss))
    x0 = initial_state(system, params)
    options = sim_options(params)
    first = simulate(system, x0, t[: cut + 1], **options)
    states = first.states
    if first.status == "success":
        second = simulate(system, first.final_state, t[cut:], **options)
        states = np.concatenate([states, second.states[1:]])
    event = Loss(t_loss, lost, retarget=str(params["retarget"]))
    run = simulate_schedule(system, x0, t, [event], **options)
    deviation = {}
    for i, label in enumerate(graph.labels):
        if label == lost:
            continue
        times, path = run.path(label)
        k = min(len(times), len(states))
        deviation[label] = float(np.max(np.linalg.norm(path[:k, :2] - states[:k, i, :2], axis=1)))
    threshold = float(params["threshold"])
    after = run.final
    outcome = None
    if params["classify"] and run.status == "success" and after.time[0] >= t_loss:
        outcome = classify(after).kind
    return {
        "lost": lost,
        "loss_time": t_loss,
        "applied": first.status == "success",
        "status": run.status,
        "message": run.message,
        "collision": run.collision.as_dict() if run.collision else None,
        "changed": [lab for lab, d in deviation.items() if d > threshold],
        "unchanged": [lab for lab, d in deviation.items() if d <= threshold],
        "deviation": deviation,
        "outcome_after": outcome,
    }


TASKS = (
    Task("loss", loss_task, 1, LOSS_PARAMS, doc="agent-loss robustness", metrics=LOSS_METRICS),
)
"""The module's built-in study tasks (see `cbopt.study.registry.builtin_tasks`)."""
