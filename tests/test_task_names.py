"""The help texts' list of built-in tasks is the registry's."""

from __future__ import annotations

from cbopt.cli import build_parser
from cbopt.study.registry import BUILTIN_TASK_NAMES, builtin_tasks


def test_builtin_task_names_match_the_task_tables():
    assert tuple(builtin_tasks()) == BUILTIN_TASK_NAMES


def test_study_help_names_every_builtin_task():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    text = " ".join(sub.choices["study"].description.split())
    assert all(name in text for name in BUILTIN_TASK_NAMES)
