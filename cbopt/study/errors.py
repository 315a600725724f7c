"""Errors and warnings of the study runner."""

from __future__ import annotations

from ..errors import CBoptError

__all__ = [
    "StudyError",
    "StudyWarning",
    "located",
]


class StudyError(CBoptError):
    """A study file is invalid, or a study cannot be run as asked.

    Messages are one line: ``"<file>: <key path>: <problem>"`` where the key
    path names the offending entry (``sweep.grid.alpha.4``, ``sweep.cases[2].seed``).
    """


class StudyWarning(UserWarning):
    """Something was skipped but the study goes on (an unknown report generator)."""


def located(source: str, path: str, problem: str) -> StudyError:
    """A `StudyError` for the entry at `path` of the file `source`."""
    where = f"{path}: " if path else ""
    return StudyError(f"{source}: {where}{problem}")
