"""``cbopt study status``: how many cases of each part are done, failed, pending."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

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
    """Counts of one part."""

    part: str
    task: str
    planned: int
    done: int
    failed: int
    pending: int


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
    parts = []
    for part in spec.parts:
        ids = [c.id for c in plan.part_cases(part.name)]
        done = sum(stored.get(i) == "done" for i in ids)
        failed = sum(stored.get(i) == "failed" for i in ids)
        parts.append(
            PartStatus(part.name, part.task.name, len(ids), done, failed, len(ids) - done - failed)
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
