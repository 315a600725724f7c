"""The paper's Fig 2 scenarios: the demo that `cbopt demo` runs.

Four agents, agents 1-3 in cyclic pursuit and agent 4 pursuing agent 1
(graph ``1>2,2>3,3>1,4>1``), with the bearing angles of the paper's Fig 2 and
the outcome each panel illustrates (docs: theory, 'Equilibria').
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .classify import Outcome, classify
from .initial import random_state
from .simulate import Trajectory, simulate
from .system import CBSystem, cb_system

__all__ = [
    "FIG2",
    "FIG2_GRAPH",
    "DemoResult",
    "Scenario",
    "run_scenario",
    "run_scenarios",
]

PI = math.pi
FIG2_GRAPH = "1>2,2>3,3>1,4>1"


@dataclass(frozen=True)
class Scenario:
    """One panel of the paper's Fig 2.

    Attributes
    ----------
    key : str
        Panel letter.
    title : str
        The paper's caption.
    alpha : tuple of float
        Bearing angles of agents 1-4 (radians).
    expected : str
        Outcome kind the panel illustrates: (a) rectilinear, (b) circling,
        (c) expanding spiral (pure shape, k = 1), (d) periodic (the cycle
        circles, agent 4 librates or rotates).
    """

    key: str
    title: str
    alpha: tuple[float, float, float, float]
    expected: str

    @property
    def system(self) -> CBSystem:
        """The 4-agent system (mu = 1)."""
        return cb_system(FIG2_GRAPH, self.alpha)


FIG2 = (
    Scenario("a", "rectilinear equilibrium", (PI / 3, 4 * PI / 3, PI / 3, PI / 6), "rectilinear"),
    Scenario("b", "circling equilibrium", (PI / 3, PI / 4, 5 * PI / 12, PI / 6), "circling"),
    Scenario("c", "shape-preserving spiral", (2 * PI / 3,) * 3 + (2 * PI / 5,), "pure_shape"),
    Scenario("d", "periodic orbit", (PI / 3, 7 * PI / 12, PI / 12, PI / 2), "periodic"),
)


@dataclass(frozen=True)
class DemoResult:
    """A simulated and classified scenario."""

    scenario: Scenario
    seed: int
    trajectory: Trajectory
    outcome: Outcome

    @property
    def success(self) -> bool:
        """Whether the run shows the scenario's expected behaviour."""
        return self.outcome.kind == self.scenario.expected

    @property
    def message(self) -> str:
        """The classifier's message, prefixed by the mismatch when there is one."""
        if self.success:
            return self.outcome.message
        return f"expected {self.scenario.expected}, got {self.outcome.kind}: {self.outcome.message}"

    @property
    def stats(self) -> Mapping:
        """The numbers behind the verdict (read-only)."""
        return self.outcome.stats

    def as_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "scenario": self.scenario.key,
            "title": self.scenario.title,
            "alpha": dict(zip(self.trajectory.graph.labels, self.scenario.alpha, strict=True)),
            "seed": self.seed,
            "expected": self.scenario.expected,
            "outcome": self.outcome.kind,
            "message": self.outcome.message,
            "numbers": dict(self.outcome.numbers),
            "status": self.trajectory.status,
            "t_final": self.trajectory.t_final,
        }


def run_scenario(scenario: Scenario, seed: int = 0, t_final: float = 200.0) -> DemoResult:
    """Simulate one scenario from a seeded generic random start and classify it."""
    traj = _simulate(scenario, seed, t_final)
    return DemoResult(scenario, seed, traj, classify(traj))


def run_scenarios(runs: Sequence[tuple[Scenario, int]], t_final: float = 200.0) -> list[DemoResult]:
    """`run_scenario` of every ``(scenario, seed)``, the runs classified together.

    The runs and their continuations are integrated by heyoka when it is
    installed (``engine="auto"``, as in studies), and classified together
    (`cbopt._classify_batch.classify_many`): each run gets the kind `classify`
    gives it.
    """
    from ._classify_batch import classify_many
    from .engines import resolve

    engine = resolve("auto", max((sc.system.n for sc, _ in runs), default=1))
    trajs = [_simulate(sc, seed, t_final, engine) for sc, seed in runs]
    outcomes = classify_many(trajs, engine=engine)
    return [
        DemoResult(sc, seed, traj, outcome)
        for (sc, seed), traj, outcome in zip(runs, trajs, outcomes, strict=True)
    ]


def _simulate(scenario: Scenario, seed: int, t_final: float, engine: str = "cvodes") -> Trajectory:
    system = scenario.system
    timepts = np.linspace(0.0, t_final, round(10 * t_final) + 1)
    return simulate(system, random_state(system.graph, seed=seed), timepts, engine=engine)
