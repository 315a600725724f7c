"""Batch studies: plan -> resumable run -> post-processing.

A study file (TOML, `load_study`) names a task and its parameter sweep;
`plan_study` resolves every case and gives it a stable id (sha256 of its
parameters and the task's version); `run_study` runs the cases not stored yet
(serially, in a process pool or on Dask) and records each in a SQLite store;
`study_status`, `write_report` and `export_study` read the store back. This
package is the only part of cbopt that imports Dask.

The names below are loaded on first use (PEP 562): ``import cbopt.study.spec``
does not import the runner, the tasks or CasADi.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import lazy_names

_NAMES = {
    "boundaries": ("BOUNDARIES", "Boundary"),
    "errors": ("StudyError", "StudyWarning"),
    "export": ("collect", "export_study"),
    "plan": ("Case", "Plan", "plan_study"),
    "records": ("case_id",),
    "registry": ("Param", "Task", "get_task", "register_task", "task_names"),
    "report": ("ReportContext", "register_report_generator", "write_report"),
    "runner": ("RunSummary", "run_study", "store_path", "study_folder"),
    "spec": ("StudySpec", "load_study"),
    "status": ("study_status",),
    "store": ("Store",),
}
__getattr__, __dir__, __all__ = lazy_names(__name__, _NAMES)


if TYPE_CHECKING:
    from .boundaries import BOUNDARIES as BOUNDARIES
    from .boundaries import Boundary as Boundary
    from .errors import StudyError as StudyError
    from .errors import StudyWarning as StudyWarning
    from .export import collect as collect
    from .export import export_study as export_study
    from .plan import Case as Case
    from .plan import Plan as Plan
    from .plan import plan_study as plan_study
    from .records import case_id as case_id
    from .registry import Param as Param
    from .registry import Task as Task
    from .registry import get_task as get_task
    from .registry import register_task as register_task
    from .registry import task_names as task_names
    from .report import ReportContext as ReportContext
    from .report import register_report_generator as register_report_generator
    from .report import write_report as write_report
    from .runner import RunSummary as RunSummary
    from .runner import run_study as run_study
    from .runner import store_path as store_path
    from .runner import study_folder as study_folder
    from .spec import StudySpec as StudySpec
    from .spec import load_study as load_study
    from .status import study_status as study_status
    from .store import Store as Store
