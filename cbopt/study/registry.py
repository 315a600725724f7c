"""Study tasks: what one case computes, with its parameters and version.

A task is a function ``fn(params) -> dict`` of a case's resolved parameters
(a flat mapping: ``graph``, ``alpha.<label>``, ``mu.<label>``, the task's own
parameters, ``var.<name>``, ``tag``) returning a JSON-ready dictionary. Its
*version* enters every case id, so bumping it re-runs the cases of a changed
task instead of mixing old and new results.

The built-in tasks (``simulate``, ``equilibria``, ``stability``, ``loss``,
``coverage``, ``transient``, ``feedback``) form a table built on first lookup
(`builtin_tasks`; importing their modules registers nothing); `register_task`
adds more, from Python. Another
package provides tasks through entry points in the group ``cbopt.tasks``
(`ENTRY_POINT_GROUP`), each named after its task and pointing at the `Task`
that `register_task` returned, e.g. in its ``pyproject.toml``::

    [project.entry-points."cbopt.tasks"]
    my_task = "my_package.tasks:MY_TASK"

An entry point is loaded (its module imported) only when a study names a task
that is not registered yet, never because of anything else in a study file.
The tasks registered from Python or loaded from entry points live in one table
object (`cbopt.study._named.NamedTable`, created on first use); workers never
consult it: the `Task` object itself is shipped with each chunk, its function
pickled by reference.
"""

from __future__ import annotations

import functools
import importlib.metadata
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

from ._named import NamedTable
from .errors import StudyError
from .values import SCALAR_KINDS, VECTOR_KINDS

__all__ = [
    "BUILTIN_TASK_NAMES",
    "ENTRY_POINT_GROUP",
    "META_PARAMS",
    "METRIC_KINDS",
    "PLACEHOLDERS",
    "SCALAR_METRIC_KINDS",
    "SYSTEM_PARAMS",
    "Metric",
    "Param",
    "Task",
    "builtin_tasks",
    "get_task",
    "metrics_selected",
    "register_task",
    "task_names",
    "usable_metrics",
]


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


METRIC_KINDS = ("str", "bool", "int", "number", "label", "list", "table")
SCALAR_METRIC_KINDS = ("str", "bool", "int", "number", "label")


@dataclass(frozen=True)
class Metric:
    """One result key of a task, as a study's ``metrics`` and plots name it.

    Metric names are the dotted keys of the flattened result; ``<...>`` parts are
    placeholders (see `PLACEHOLDERS`), e.g. ``<equilibrium>.verdict``.

    Attributes
    ----------
    kind : str
        ``str``, ``bool``, ``int``, ``number`` or ``label`` (scalars: usable as
        metrics), or ``list`` / ``table`` (stored and exported as JSON text, not
        usable as metrics). Any metric may be None in a given case.
    doc : str
        One line, with the unit.
    """

    kind: str
    doc: str = ""

    def __post_init__(self) -> None:
        if self.kind not in METRIC_KINDS:
            raise StudyError(f"unknown metric kind {self.kind!r}")

    @property
    def usable(self) -> bool:
        """Whether a study may name it in ``metrics`` (a scalar)."""
        return self.kind in SCALAR_METRIC_KINDS


_EQ = r"(?:c[0-9]+\.)?"
PLACEHOLDERS: dict[str, tuple[str, str]] = {
    "equilibrium": (
        _EQ + r"(?:rectilinear|circling|pure_shape_k[0-9]+)",
        "an equilibrium name: rectilinear, circling or pure_shape_k<k> (k = 0..m-1 on an "
        "m-agent cycle), prefixed c<c>. for component c > 0",
    ),
    "rectilinear": (_EQ + "rectilinear", "rectilinear, or c<c>.rectilinear"),
    "circling": (_EQ + "circling", "circling, or c<c>.circling"),
    "pure_shape": (_EQ + r"pure_shape_k[0-9]+", "pure_shape_k<k>, or c<c>.pure_shape_k<k>"),
    "label": (r"[^.]+", "an agent label"),
}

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
    """A study task: name, function, version and parameters.

    `params` are the task's own parameters; tasks with ``system=True`` also
    take ``graph``, ``alpha`` and ``mu`` (see `SYSTEM_PARAMS`). `metrics`
    describes the result keys (None: not described, so not checked). Built with
    mappings (``params={"seed": Param("int", 0)}``), it stores them as tuples of
    pairs and `version` as text, so a task is hashable and compares by value.

    Attributes
    ----------
    name : str
        The name study files use (``task = "name"``), an identifier.
    fn : callable
        ``fn(params) -> dict``, a module-level function (it is pickled by
        reference into worker processes).
    version : str
        Part of every case id (an int is turned into text); bump it when the
        results of `fn` change.
    params : tuple of (str, Param)
        The task's own parameters.
    system : bool
        Whether the task also takes ``graph``, ``alpha`` and ``mu``.
    doc : str
        One line for listings.
    metrics : tuple of (str, Metric), optional
        The result keys `fn` produces (names may hold ``<placeholders>``); when
        given, a study naming any other metric is refused at planning.

    Examples
    --------
    >>> Task("count_agents", lambda params: {}, 1, {"k": Param("int", 0)}).version
    '1'
    """

    name: str
    fn: Callable[[Mapping[str, object]], dict]
    version: str
    params: tuple[tuple[str, Param], ...] = ()
    system: bool = True
    doc: str = field(default="", compare=False)
    metrics: tuple[tuple[str, Metric], ...] | None = field(default=None, compare=False)
    batch: Callable[[Sequence[Mapping[str, object]], str], list] | None = field(
        default=None, compare=False
    )

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name.isidentifier()):
            raise StudyError(f"task name must be an identifier, got {self.name!r}")
        object.__setattr__(self, "version", str(self.version))
        object.__setattr__(self, "params", tuple(dict(self.params).items()))
        if self.metrics is not None:
            object.__setattr__(self, "metrics", tuple(dict(self.metrics).items()))

    def all_params(self) -> dict[str, Param]:
        """Every parameter a study may set for this task, in canonical order."""
        base = dict(SYSTEM_PARAMS) if self.system else {}
        return base | dict(self.params) | META_PARAMS


ENTRY_POINT_GROUP = "cbopt.tasks"
"""Entry point group through which installed packages provide study tasks."""


def register_task(
    name: str,
    fn: Callable[[Mapping[str, object]], dict],
    version: str | int,
    params: Mapping[str, Param] | None = None,
    *,
    system: bool = True,
    doc: str = "",
    metrics: Mapping[str, Metric] | None = None,
    batch: Callable[[Sequence[Mapping[str, object]], str], list] | None = None,
) -> Task:
    """Register `fn` as the study task `name` and return its `Task`.

    The arguments are the fields of `Task` (`batch`: ``batch(params_list, engine)
    -> list`` running many cases at once, one entry per case: what `fn` would
    return, or the exception it would raise; the worker uses it for a whole chunk,
    `cbopt.study.worker.run_chunk`). Registering the same definition again
    returns the registered `Task`; another task of a registered name is refused.

    Examples
    --------
    >>> def count_agents(params):
    ...     return {"n": params["graph"].count(">")}
    >>> register_task("count_agents", count_agents, 1).version
    '1'
    """
    task = Task(
        name, fn, version, params or {}, system=system, doc=doc, metrics=metrics, batch=batch
    )
    old = _tasks().get(name)
    if old is not None and _same(old, task):
        return old
    if old is not None:
        raise StudyError(f"task {name!r} is already registered (by {old.fn.__module__})")
    _tasks().add(name, task)
    return task


@functools.cache
def _tasks() -> NamedTable[Task]:
    """The one table of tasks: built-in ones, then those registered or loaded."""
    return NamedTable(builtin_tasks)


BUILTIN_TASK_NAMES = (
    "simulate",
    "equilibria",
    "stability",
    "loss",
    "coverage",
    "transient",
    "feedback",
    "robust",
)
"""Names of `builtin_tasks`, in order, without importing the task modules (for help texts)."""


@functools.cache
def builtin_tasks() -> Mapping[str, Task]:
    """The built-in tasks by name (read-only; their modules are imported on first call)."""
    from ..robust import montecarlo
    from . import design, loss, tasks

    every = (*tasks.TASKS, *loss.TASKS, *design.TASKS, *montecarlo.TASKS)
    return MappingProxyType({t.name: t for t in every})


def _same(a: Task, b: Task) -> bool:
    key = (a.fn.__module__, a.fn.__qualname__, a.version, a.params, a.system)
    return key == (b.fn.__module__, b.fn.__qualname__, b.version, b.params, b.system)


def get_task(name: str) -> Task:
    """The task `name`: registered, or loaded from its ``cbopt.tasks`` entry point.

    Raises
    ------
    StudyError
        Listing the known tasks if there is none of that name, or saying which
        entry point failed to load.
    """
    if _tasks().get(name) is None:
        _from_entry_point(name)
    task = _tasks().get(name)
    if task is None:
        known = ", ".join(dict.fromkeys([*task_names(), *_entry_point_names()]))
        raise StudyError(f"unknown task {name!r}; known tasks: {known}")
    return task


def _entry_points(name: str | None = None) -> list[importlib.metadata.EntryPoint]:
    found = importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)
    return [ep for ep in found if name is None or ep.name == name]


def _entry_point_names() -> list[str]:
    return [ep.name for ep in _entry_points()]


def _from_entry_point(name: str) -> None:
    """Load the entry point of task `name`, if one is installed, and register its Task."""
    found = {ep.value: ep for ep in _entry_points(name)}
    if not found:
        return
    if len(found) > 1:
        raise StudyError(
            f"task {name!r} is provided by several entry points ({', '.join(found)}); "
            "uninstall all but one"
        )
    ep = next(iter(found.values()))
    where = f"entry point {name} = {ep.value!r} ({ENTRY_POINT_GROUP})"
    try:
        task = ep.load()
    except Exception as exc:
        raise StudyError(f"{where} failed to load: {type(exc).__name__}: {exc}") from None
    if not isinstance(task, Task) or task.name != name:
        got = repr(task) if len(repr(task)) <= 80 else repr(task)[:77] + "..."
        raise StudyError(
            f"{where} must name the Task {name!r} that register_task returned, got {got}"
        )
    if _tasks().get(name) is None:
        register_task(
            name, task.fn, task.version, dict(task.params), system=task.system, doc=task.doc
        )


def task_names() -> tuple[str, ...]:
    """Names of the registered tasks."""
    return _tasks().names()


# -------------------------------------------------------------- metric names
def _pattern(name: str) -> re.Pattern:
    parts = re.split(r"<([a-z_]+)>", name)
    regex = "".join(
        PLACEHOLDERS[part][0] if i % 2 else re.escape(part) for i, part in enumerate(parts)
    )
    return re.compile(regex)


def metrics_selected(task: Task, name: str) -> tuple[tuple[str, Metric], ...]:
    """The described metrics a study's metric `name` selects (empty: unknown).

    A name selects the metric it matches, or, as a prefix, every metric below
    it (``numbers`` selects ``numbers.lambda_dot``, ``numbers.period_tau``, ...).

    Examples
    --------
    >>> [m for m, _ in metrics_selected(get_task("stability"), "c1.circling.verdict")]
    ['<equilibrium>.verdict']
    >>> metrics_selected(get_task("stability"), "stable")[0][1].kind
    'list'
    """
    out = []
    for pattern, metric in task.metrics or ():
        segments = pattern.split(".")
        heads = [".".join(segments[: i + 1]) for i in range(len(segments))]
        if any(_pattern(head).fullmatch(name) for head in heads):
            out.append((pattern, metric))
    return tuple(out)


def usable_metrics(task: Task) -> tuple[str, ...]:
    """Names of the task's described metrics a study may use (scalars)."""
    return tuple(name for name, m in task.metrics or () if m.usable)
