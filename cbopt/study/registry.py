"""Study tasks: what one case computes, with its parameters and version.

A task is a function ``fn(params) -> dict`` of a case's resolved parameters
(a flat mapping: ``graph``, ``alpha.<label>``, ``mu.<label>``, the task's own
parameters, ``var.<name>``, ``tag``) returning a JSON-ready dictionary. Its
*version* enters every case id, so bumping it re-runs the cases of a changed
task instead of mixing old and new results.

The built-in tasks (``simulate``, ``equilibria``, ``stability``, ``loss``) are
registered on first lookup; `register_task` adds more (a study file lists the
modules that register them under ``imports``). The registry is the runner's
one module-level table; workers never consult it: the `Task` object itself is
shipped with each chunk, its function pickled by reference.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

from .errors import StudyError
from .values import SCALAR_KINDS, VECTOR_KINDS


@dataclass(frozen=True)
class Param:
    """One task parameter.

    Attributes
    ----------
    kind : str
        A kind of `cbopt.study.values` (``angle``, ``number``, ``int``, ...).
    default : object
        Value when a study does not set it (ignored if `required`).
    required : bool
        The study must give it.
    choices : tuple of str
        Allowed values of a ``str`` parameter.
    positive : bool
        Numbers must be > 0.
    minimum, maximum : float, optional
        Inclusive bounds of a number or integer (every number must also be finite).
    doc : str
        One line for ``--help`` texts and reports.
    """

    kind: str
    default: object = None
    required: bool = False
    choices: tuple[str, ...] = ()
    positive: bool = False
    doc: str = ""
    minimum: float | None = None
    maximum: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in SCALAR_KINDS + VECTOR_KINDS:
            raise StudyError(f"unknown parameter kind {self.kind!r}")


SYSTEM_PARAMS: dict[str, Param] = {
    "graph": Param("graph", required=True, doc='pursuit graph, e.g. "1>2,2>3,3>1,4>1"'),
    "alpha": Param("angles", required=True, doc="CB bearing angles (radians or 'pi/3')"),
    "mu": Param("numbers", default=1.0, positive=True, doc="CB gains (> 0)"),
}
META_PARAMS: dict[str, Param] = {
    "tag": Param("str", default="", doc="free-form case label (not part of the case id)"),
}


@dataclass(frozen=True)
class Task:
    """A registered task: name, function, version and parameters.

    `params` are the task's own parameters; tasks with ``system=True`` also
    take ``graph``, ``alpha`` and ``mu`` (see `SYSTEM_PARAMS`).
    """

    name: str
    fn: Callable[[Mapping[str, object]], dict]
    version: str
    params: tuple[tuple[str, Param], ...] = ()
    system: bool = True
    doc: str = field(default="", compare=False)

    def all_params(self) -> dict[str, Param]:
        """Every parameter a study may set for this task, in canonical order."""
        base = dict(SYSTEM_PARAMS) if self.system else {}
        return base | dict(self.params) | META_PARAMS


_REGISTRY: dict[str, Task] = {}


def register_task(
    name: str,
    fn: Callable[[Mapping[str, object]], dict],
    version: str | int,
    params: Mapping[str, Param] | None = None,
    *,
    system: bool = True,
    doc: str = "",
) -> Task:
    """Register `fn` as the study task `name` and return its `Task`.

    Parameters
    ----------
    name : str
        The name study files use (``task = "name"``).
    fn : callable
        ``fn(params) -> dict``, a module-level function (it is pickled by
        reference into worker processes).
    version : str or int
        Part of every case id; bump it when the results of `fn` change.
    params : mapping of str to Param, optional
        The task's own parameters.
    system : bool
        Whether the task also takes ``graph``, ``alpha`` and ``mu``.

    Examples
    --------
    >>> def count_agents(params):
    ...     return {"n": params["graph"].count(">")}
    >>> register_task("count_agents", count_agents, 1).version
    '1'
    """
    if not (isinstance(name, str) and name.isidentifier()):
        raise StudyError(f"task name must be an identifier, got {name!r}")
    task = Task(name, fn, str(version), tuple((params or {}).items()), system, doc)
    old = _REGISTRY.get(name)
    if old is not None and _same(old, task):
        return old
    if old is not None:
        raise StudyError(f"task {name!r} is already registered (by {old.fn.__module__})")
    _REGISTRY[name] = task
    return task


def _same(a: Task, b: Task) -> bool:
    key = (a.fn.__module__, a.fn.__qualname__, a.version, a.params, a.system)
    return key == (b.fn.__module__, b.fn.__qualname__, b.version, b.params, b.system)


def _builtins() -> None:
    importlib.import_module(f"{__package__}.tasks")
    importlib.import_module(f"{__package__}.loss")
    importlib.import_module(f"{__package__}.design")


def get_task(name: str) -> Task:
    """The registered task `name` (`StudyError` listing the known ones if absent)."""
    _builtins()
    if name not in _REGISTRY:
        raise StudyError(f"unknown task {name!r}; registered tasks: {', '.join(task_names())}")
    return _REGISTRY[name]


def task_names() -> tuple[str, ...]:
    """Names of the registered tasks."""
    _builtins()
    return tuple(_REGISTRY)
