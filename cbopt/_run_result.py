"""Input checks and the `Trajectory` of a run, shared by both engines (private module)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from .errors import SimulationError
from .sampling import arc_lengths, arc_lengths_squared
from .system import CBSystem
from .trajectory import Collision, Trajectory


def check_inputs(system, initial_state, timepts, collision_distance):
    """Checked ``(timepts, flat initial state)`` of a `simulate` call (`SimulationError`)."""
    n = system.n
    x0 = np.asarray(initial_state, dtype=float)
    if x0.shape == (n, 3):
        x0 = x0.reshape(-1)
    if x0.shape != (3 * n,):
        raise SimulationError(
            f"initial_state must have shape ({3 * n},) or ({n}, 3), got {np.shape(initial_state)}"
        )
    if not np.all(np.isfinite(x0)):
        raise SimulationError("initial_state contains non-finite values")
    t = np.asarray(timepts, dtype=float).reshape(-1)
    if t.size < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise SimulationError("timepts must be at least 2 finite, strictly increasing times")
    if not (math.isfinite(collision_distance) and collision_distance > 0):
        raise SimulationError("collision_distance must be finite and > 0")
    rho = arc_lengths(x0.reshape(n, 3), np.asarray(system.graph.targets))
    i = int(np.argmin(rho))
    if rho[i] <= collision_distance:
        g = system.graph
        raise SimulationError(
            f"agents {g.label(i)} and {g.label(g.targets[i])} start {rho[i]:.3g} apart, "
            f"within the collision distance {collision_distance:g}"
        )
    return t, x0


def make_trajectory(
    system: CBSystem, t_out, xs, arc: int | None, failure: str | None, d_c: float, stats: Mapping
) -> Trajectory:
    """The `Trajectory` of samples ``(t_out, xs)`` that ended at a collision of `arc` or failed.

    ``arc`` (pursuer index) set: the last sample is the collision; ``failure``
    set: the run failed with that message; neither: success.
    """
    n = system.n
    g = system.graph
    time = np.asarray(t_out, dtype=float)
    states = np.asarray(xs, dtype=float).reshape(len(time), n, 3)
    collision = None
    if arc is not None:
        status = "collision"
        rho_end = float(np.sqrt(arc_lengths_squared(states[-1].reshape(1, -1), g.targets)[0, arc]))
        collision = Collision(float(time[-1]), (g.label(arc), g.label(g.targets[arc])), rho_end)
        message = (
            f"collision at t = {time[-1]:.6g}: agent {collision.agents[0]} reached agent "
            f"{collision.agents[1]} (distance {d_c:g})"
        )
    elif failure:
        status, message = "failed", failure
    else:
        status, message = "success", f"integrated to t = {time[-1]:.6g}"
    return Trajectory(
        system=system,
        time=time,
        states=states,
        status=status,
        message=message,
        collision=collision,
        stats=stats,
    )
