"""The ``simulate`` study task over many cases at once (batched simulation).

`simulate_many` groups the cases of a chunk that share a graph, output times,
method and collision distance, simulates each group with one
`cbopt.batch.simulate_batch` call (per-case bearing angles, gains and starts)
on the heyoka engine when it runs them (`cbopt.engines.resolve`), and
classifies the runs together (`cbopt._classify_batch.classify_many`, its
continuations also on heyoka: the outcome `cbopt.classify.classify` gives
each), so a case's result is the per-case task's up to the integrators'
tolerances, and does not depend on the other cases of its chunk.
Groups the batch engine does not run (CVODES: stacking random starts is
slower than running them one by one) and groups whose batch call refuses an
input run case by case; each case's own error is then its result.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from .._classify_batch import classify_many
from ..batch import simulate_batch
from ..engines import resolve
from ..system import CBSystem
from ..trajectory import BatchResult, Trajectory
from .tasks import (
    initial_state,
    sample_count,
    sim_options,
    simulate_result,
    simulate_task,
    system_from_params,
    timepts,
)

__all__ = ["case_trajectory", "simulate_many"]


def case_trajectory(res: BatchResult, c: int, system: CBSystem) -> Trajectory:
    """Case c of a `BatchResult` as the `Trajectory` its own run would give (from ``time[0]``).

    A case finished on its own (in ``res.runs``) ends as that run did (its
    collision or failure); the samples before its run starts come from the batch.
    """
    t, run = res.time, res.runs.get(c)
    if run is None:
        return Trajectory(
            system=system,
            time=t,
            states=res.states[c],
            status="success",
            message=f"integrated to t = {t[-1]:.6g}",
            stats=res.stats,
        )
    k0 = int(np.searchsorted(t, run.time[0]))
    if k0 == 0:
        return run
    return Trajectory(
        system=system,
        time=np.concatenate([t[:k0], run.time]),
        states=np.concatenate([res.states[c, :k0], run.states]),
        status=run.status,
        message=run.message,
        collision=run.collision,
        stats=run.stats,
    )


def _group_key(params: Mapping[str, object]) -> tuple:
    keys = ("graph", "t_final", "method", "rtol", "atol", "collision_distance")
    return (*(str(params[k]) for k in keys), sample_count(params))


def _one_by_one(cases: Sequence[Mapping[str, object]], engine: str = "cvodes") -> list:
    """Each case alone: `simulate_task` (CVODES) or a batch of one (heyoka)."""
    out: list = []
    for params in cases:
        try:
            if engine == "cvodes":
                out.append(simulate_task(params))
            else:
                out.extend(_batched([params], engine))
        except Exception as exc:
            out.append(exc)
    return out


def _batched(cases: Sequence[Mapping[str, object]], engine: str) -> list:
    """One `simulate_batch` call for cases of one group key."""
    systems = [system_from_params(p) for p in cases]
    first, options = cases[0], sim_options(cases[0])
    graph = systems[0].graph
    if resolve(engine, graph.n, options["method"].name) != "heyoka":
        return _one_by_one(cases)
    res = simulate_batch(
        systems[0],
        np.stack([initial_state(s, p) for s, p in zip(systems, cases, strict=True)]),
        timepts(first),
        alpha=np.array([s.alpha for s in systems]),
        mu=np.array([s.mu for s in systems]),
        engine="heyoka",
        **options,
    )
    trajs = [case_trajectory(res, c, s) for c, s in enumerate(systems)]
    wanted = [c for c, p in enumerate(cases) if p["classify"]]
    found = classify_many([trajs[c] for c in wanted], engine="heyoka")
    outcomes = dict(zip(wanted, found, strict=True))
    return [
        simulate_result(tr, p, outcomes.get(c))
        for c, (tr, p) in enumerate(zip(trajs, cases, strict=True))
    ]


def simulate_many(cases: Sequence[Mapping[str, object]], engine: str = "auto") -> list:
    """`simulate_task` of every case: one entry per case, its result dict or its exception.

    Parameters
    ----------
    cases : sequence of mapping
        Resolved parameters of ``simulate`` cases (any mix of graphs and options).
    engine : {"auto", "cvodes", "heyoka"}
        As in `cbopt.simulate.simulate`.
    """
    groups: dict[tuple, list[int]] = {}
    for i, params in enumerate(cases):
        groups.setdefault(_group_key(params), []).append(i)
    out: list = [None] * len(cases)
    for idx in groups.values():
        group = [cases[i] for i in idx]
        try:
            results = _batched(group, engine)
        except Exception:  # an input the batch refuses: each case gives its own result
            results = _one_by_one(group, engine) if len(group) > 1 else _one_by_one(group)
        for i, r in zip(idx, results, strict=True):
            out[i] = r
    return out
