"""Agents joining, leaving and being lost: piecewise simulation of a schedule.

A schedule is a list of events, each at a real time strictly inside the
simulated interval. Between events the collective is an ordinary `CBSystem`
and is simulated with `cbopt.simulate`; at an event the graph, the parameters
and the state change, and the run continues from the state reached.

Re-targeting rule
-----------------
When an agent that others pursue leaves or is lost, ``retarget="reject"`` (the
default) rejects the schedule with an error naming the orphaned pursuers;
``retarget="target"`` makes each of them pursue the departed agent's own target
(the nearest agent up the pursuit graph), which keeps every agent with exactly
one target. A cycle may shrink this way but never below two agents.
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from ._limits import short_text
from ._results import brief, read_only
from .angles import parse_angle, parse_number
from .errors import SimulationError
from .graph import Label, parse_label
from .simulate import Collision, Trajectory, simulate
from .system import CBSystem

__all__ = [
    "Event",
    "Join",
    "Loss",
    "ScheduledRun",
    "parse_event",
    "simulate_schedule",
]


@dataclass(frozen=True)
class Join:
    """At `time`, agent `agent` joins pursuing `target` with bearing `alpha`.

    Attributes
    ----------
    time : float
        Real time of the event.
    agent, target : Label
        New agent's label and the label of the agent it pursues.
    alpha : float
        Its CB bearing angle (radians); `mu` its gain.
    pose : tuple of float, optional
        Its position and heading (x, y, phi). Default: `distance` behind the
        target along the target's heading, with heading on the CB manifold
        (``kappa = alpha``).
    """

    time: float
    agent: Label
    target: Label
    alpha: float
    mu: float = 1.0
    pose: tuple[float, float, float] | None = None
    distance: float = 1.0


@dataclass(frozen=True)
class Loss:
    """At `time`, agent `agent` leaves (``reason="left"``) or is lost (``"lost"``).

    `retarget` is the rule for its pursuers (see the module docstring).
    """

    time: float
    agent: Label
    retarget: str = "reject"
    reason: str = "lost"


Event = Join | Loss


@dataclass(frozen=True, repr=False)
class ScheduledRun:
    """Result of `simulate_schedule`: one `Trajectory` per interval between events.

    Attributes
    ----------
    segments : tuple of Trajectory
        Consecutive runs; segment k ends where segment k+1 starts.
    events : tuple of Event
        The events applied, sorted by time (they separate the segments).
    status, message : str
        As for `Trajectory` (the last segment's, or the first collision).
    collision : Collision or None
    not_applied : tuple of Event
        Events scheduled after the run ended early (a collision or a failed
        segment), sorted by time; empty when the run reached the final time.
    """

    segments: tuple[Trajectory, ...]
    events: tuple[Event, ...]
    status: str
    message: str
    collision: Collision | None
    not_applied: tuple[Event, ...] = ()

    @property
    def success(self) -> bool:
        """Whether every segment ran to its end (no collision, no integrator failure)."""
        return self.status == "success"

    @property
    def stats(self) -> Mapping:
        """Segments run, events applied and not applied, the last segment's integrator."""
        return read_only(
            {
                "segments": len(self.segments),
                "events_applied": len(self.events),
                "events_not_applied": len(self.not_applied),
                **self.final.stats,
            }
        )

    def __repr__(self) -> str:
        return brief(
            "ScheduledRun",
            segments=len(self.segments),
            events=len(self.events),
            status=self.status,
            message=self.message,
        )

    @property
    def final(self) -> Trajectory:
        """The last segment."""
        return self.segments[-1]

    def path(self, label: Label) -> tuple[np.ndarray, np.ndarray]:
        """Times (K,) and states (K, 3) of one agent over all segments it is in."""
        times, states = [], []
        for seg in self.segments:
            if label in seg.graph.labels or str(label) in map(str, seg.graph.labels):
                i = seg.graph.index(label)
                start = 1 if times and np.isclose(times[-1][-1], seg.time[0]) else 0
                times.append(seg.time[start:])
                states.append(seg.states[start:, i, :])
        if not times:
            raise SimulationError(f"agent {label} never takes part in this run")
        return np.concatenate(times), np.concatenate(states)


def simulate_schedule(
    system: CBSystem,
    initial_state: Sequence[float] | np.ndarray,
    timepts: Sequence[float] | np.ndarray,
    events: Sequence[Event],
    **options,
) -> ScheduledRun:
    """Simulate a collective through a schedule of joins and losses.

    Parameters
    ----------
    system : CBSystem
        The collective at ``timepts[0]``.
    initial_state : array_like, shape (3n,)
        Its state then.
    timepts : array_like
        Output times; every event time is added to the grid of its segments.
    events : sequence of Join or Loss
        Applied in time order (ties in the given order). The whole schedule is
        checked before anything is simulated.
    **options
        Passed to `cbopt.simulate` (method, rtol, atol, collision_distance, ...).

    Returns
    -------
    ScheduledRun

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system, manifold_state
    >>> s = cb_system("1>2,2>1,3>1", [np.pi / 3, 2 * np.pi / 3, 0.4])
    >>> run = simulate_schedule(s, manifold_state(s), np.linspace(0, 10, 101), [Loss(5.0, 3)])
    >>> [seg.graph.n for seg in run.segments]
    [3, 2]
    """
    t = np.asarray(timepts, dtype=float).reshape(-1)
    ordered = tuple(sorted(events, key=lambda e: e.time))
    _check_schedule(system, ordered, t)
    segments: list[Trajectory] = []
    state = np.asarray(initial_state, dtype=float).reshape(-1)
    bounds = [t[0], *[e.time for e in ordered], t[-1]]
    current = system
    k = 0
    for seg_index in range(len(bounds) - 1):
        t0, t1 = bounds[seg_index], bounds[seg_index + 1]
        if t1 > t0:
            inner = t[(t > t0) & (t < t1)]
            traj = simulate(current, state, np.concatenate([[t0], inner, [t1]]), **options)
            segments.append(traj)
            if traj.status != "success":
                return ScheduledRun(
                    segments=tuple(segments),
                    events=ordered[:k],
                    status=traj.status,
                    message=traj.message,
                    collision=traj.collision,
                    not_applied=ordered[k:],
                )
            state = traj.final_state
        while k < len(ordered) and ordered[k].time == t1 and seg_index < len(bounds) - 2:
            current, state = _apply(ordered[k], current, state)
            k += 1
    last = segments[-1]
    return ScheduledRun(tuple(segments), ordered, last.status, last.message, collision=None)


def _check_schedule(system: CBSystem, events: Sequence[Event], t: np.ndarray) -> None:
    if t.size < 2 or np.any(np.diff(t) <= 0):
        raise SimulationError("timepts must be at least 2 strictly increasing times")
    current = system
    state = np.zeros(3 * system.n)
    for e in events:
        if not (t[0] < e.time < t[-1]):
            raise SimulationError(
                f"event at t = {e.time:g} is outside the simulated interval ({t[0]:g}, {t[-1]:g})"
            )
        current, state = _apply(e, current, state, dry=True)


def _apply(event: Event, system: CBSystem, state: np.ndarray, dry: bool = False):
    """Apply one event to (system, state) -> new (system, state)."""
    graph = system.graph
    x = state.reshape(system.n, 3)
    if isinstance(event, Loss):
        if event.retarget not in ("reject", "target"):
            raise SimulationError(f"unknown retarget rule {event.retarget!r}: use reject or target")
        try:
            new = system.without_agent(event.agent, retarget=event.retarget)
        except ValueError as exc:
            raise SimulationError(f"at t = {event.time:g}: {exc}") from exc
        keep = [graph.index(lab) for lab in new.graph.labels]
        return new, x[keep].reshape(-1)
    try:
        new = system.with_agent(event.agent, event.target, event.alpha, event.mu)
    except ValueError as exc:
        raise SimulationError(f"at t = {event.time:g}: {exc}") from exc
    pose = _join_pose(event, x[graph.index(event.target)]) if not dry else np.zeros(3)
    return new, np.concatenate([state, pose])


def _join_pose(event: Join, target_pose: np.ndarray) -> np.ndarray:
    if event.pose is not None:
        pose = np.asarray(event.pose, dtype=float)
        if pose.shape != (3,) or not np.all(np.isfinite(pose)):
            raise SimulationError(f"pose of joining agent {event.agent} must be 3 finite numbers")
        return pose
    heading = np.array([np.cos(target_pose[2]), np.sin(target_pose[2])])
    pos = target_pose[:2] - event.distance * heading
    return np.array([*pos, target_pose[2] - event.alpha])


_EVENT = re.compile(
    r"^\s*(?P<time>[^:]+):\s*(?P<kind>join|lose|leave)\s+(?P<rest>.+?)\s*$", re.IGNORECASE
)


def parse_event(text: str) -> Event:
    """Parse a CLI event: ``"40:join 5>4 alpha=pi/6"``, ``"60:lose 2"``, ``"60:leave 2"``.

    Options after the agent: ``alpha=`` and ``mu=`` (join), ``retarget=reject|target``
    (lose, leave). Labels follow `cbopt.graph.parse_label`: ASCII digit strings
    become ints, names stay strings, anything else is refused.

    Examples
    --------
    >>> parse_event("60:lose 2 retarget=target")
    Loss(time=60.0, agent=2, retarget='target', reason='lost')
    """
    if not isinstance(text, str):
        raise SimulationError(f"an event is written as text, got {type(text).__name__}")
    shown = short_text(text)
    m = _EVENT.match(text)
    if not m:
        raise SimulationError(
            f"bad event {shown}: expected 'T:join A>B alpha=X', 'T:lose A' or 'T:leave A'"
        )
    time = parse_number(m["time"])
    words = m["rest"].split()
    head, opts = words[0], _options(words[1:], shown)
    kind = m["kind"].lower()
    where = f" in event {shown}"
    if kind == "join":
        if ">" not in head:
            raise SimulationError(f"bad event {shown}: a join needs 'agent>target'")
        agent, target = (parse_label(s, where) for s in head.split(">", 1))
        if "alpha" not in opts:
            raise SimulationError(f"bad event {shown}: a join needs alpha=...")
        unknown = set(opts) - {"alpha", "mu"}
        if unknown:
            raise SimulationError(f"bad event {shown}: unknown option {sorted(unknown)[0]!r}")
        return Join(
            time, agent, target, parse_angle(opts["alpha"]), parse_number(opts.get("mu", "1"))
        )
    unknown = set(opts) - {"retarget"}
    if unknown:
        raise SimulationError(f"bad event {shown}: unknown option {sorted(unknown)[0]!r}")
    reason = "lost" if kind == "lose" else "left"
    return Loss(time, parse_label(head, where), opts.get("retarget", "reject"), reason)


def _options(words: Sequence[str], shown: str) -> dict[str, str]:
    out = {}
    for w in words:
        if "=" not in w:
            raise SimulationError(f"bad event {shown}: expected key=value, got {short_text(w)}")
        k, v = w.split("=", 1)
        key = k.strip().lower()
        if key in out:
            raise SimulationError(f"bad event {shown}: {key}= given twice")
        out[key] = v.strip()
    return out
