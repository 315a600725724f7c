"""``cbopt study status``: how many cases of each part are done, failed, pending."""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

from .export import collect
from .fractions import outcome_fractions
from .plan import plan_study
from .runner import DEFAULT_RESULTS, store_path
from .spec import StudySpec
from .store import Store

__all__ = [
    "PartStatus",
    "StudyStatus",
    "study_status",
]


@dataclass(frozen=True)
class PartStatus:
    """Counts of one part.

    ``outcomes`` holds the fraction of every value of each categorical metric
    over the finished cases: ``{metric: {value: {"count", "n", "fraction",
    "wilson_95": [low, high]}}}`` (`cbopt.study.fractions`).
    """

    part: str
    task: str
    planned: int
    done: int
    failed: int
    pending: int
    outcomes: dict = field(default_factory=dict)


@dataclass(frozen=True)
class StudyStatus:
    """Counts of a study (unique case ids) and of each part.

    ``other`` counts stored cases the current plan does not contain (from an
    earlier version of the study file); they are kept, never deleted.
    """

    study: str
    store: str
    parts: tuple[PartStatus, ...]
    planned: int
    done: int
    failed: int
    pending: int
    other: int

    def as_dict(self) -> dict:
        """JSON-ready form."""
        return asdict(self)


def study_status(spec: StudySpec, results: str | Path = DEFAULT_RESULTS) -> StudyStatus:
    """Read the store (read-only) and count cases against the plan."""
    plan = plan_study(spec)
    path = store_path(spec, results)
    with Store(path, readonly=True) as store:
        stored = store.statuses()
    records = collect(plan, results) if any(v == "done" for v in stored.values()) else {}
    parts = []
    for part in spec.parts:
        ids = [c.id for c in plan.part_cases(part.name)]
        done = sum(stored.get(i) == "done" for i in ids)
        failed = sum(stored.get(i) == "failed" for i in ids)
        fractions = outcome_fractions(part, records.get(part.name, []))
        outcomes = {k: {v: f.as_dict() for v, f in vs.items()} for k, vs in fractions.items()}
        pending = len(ids) - done - failed
        parts.append(
            PartStatus(part.name, part.task.name, len(ids), done, failed, pending, outcomes)
        )
    unique = plan.unique()
    done = sum(stored.get(i) == "done" for i in unique)
    failed = sum(stored.get(i) == "failed" for i in unique)
    return StudyStatus(
        spec.name,
        str(path),
        tuple(parts),
        len(unique),
        done,
        failed,
        len(unique) - done - failed,
        sum(i not in unique for i in stored),
    )
