"""Study files: read a TOML study, check every key, expand its sweeps.

A study file (see ``studies/*.toml`` and the README) has a ``name``, a
``task`` with ``[fixed]`` parameters and a ``[sweep]``, or several
``[parts.<name>]`` each with their own task, fixed values and sweep (top-level
``[fixed]`` values are shared by every part). ``metrics`` name the result keys
exported and reported, ``plots`` the figures; ``[tiny]`` holds overrides (same
shape as the file) used by ``--tiny`` and the tests; ``[report]`` lists extra
report generators. The file's tables and keys are checked against one schema
(`cbopt.study.schema`), then every parameter value against its task's `Param`
(`cbopt.study.values`): each value is parsed once, into a typed value, here.
Every unknown key or malformed value is a `StudyError` naming the file and the
key path (``studies/x.toml: sweep.grid.alpha.4: ...``).

A study file is data only: loading it never imports or runs code. Tasks of
other packages come from the ``cbopt.tasks`` entry point group, loaded when a
study names a task that is not built in (`cbopt.study.registry.get_task`).
"""

from __future__ import annotations

import hashlib
import stat
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from .errors import StudyError
from .registry import Param, Task, get_task
from .schema import PART_KEYS as PART_KEYS
from .schema import PLOT_OPTIONS as PLOT_OPTIONS
from .schema import TOP_KEYS as TOP_KEYS
from .schema import PartTable, StudyFile, validate
from .sweeps import Sweep, build_sweep, flatten_table, short_name
from .values import Value, check_var_name, parse_value, show

__all__ = [
    "IMPORTS_REFUSED",
    "MAX_DEPTH",
    "MAX_FILE_BYTES",
    "PART_KEYS",
    "PLOT_OPTIONS",
    "TOP_KEYS",
    "PartSpec",
    "PlotSpec",
    "ReportSpec",
    "StudySpec",
    "load_study",
    "param_for",
]

IMPORTS_REFUSED = (
    "imports: study files cannot import code; a package provides tasks through an entry "
    "point in the group 'cbopt.tasks' (or call cbopt.study.register_task from Python first)"
)
MAX_FILE_BYTES = 1_000_000
"""Largest study file read (studies are a few kB; a larger one is not a study file)."""
MAX_DEPTH = 32
"""Deepest nesting of tables and lists in a study file."""
_VECTOR = frozenset({"alpha", "mu"})


@dataclass(frozen=True)
class PlotSpec:
    """One requested figure: its kind and options (``x``, ``y``, ``metric``, ...)."""

    kind: str
    options: tuple[tuple[str, object], ...] = ()

    def get(self, name: str, default: object = None) -> object:
        """An option's value."""
        return dict(self.options).get(name, default)


@dataclass(frozen=True)
class PartSpec:
    """One part of a study: a task, fixed values, a sweep, metrics and plots."""

    name: str
    task: Task
    fixed: tuple[tuple[str, Value], ...]
    sweep: Sweep
    metrics: tuple[str, ...] = ()
    plots: tuple[PlotSpec, ...] = ()
    description: str = ""


@dataclass(frozen=True)
class ReportSpec:
    """Extra report generators (names) and their option tables."""

    generators: tuple[str, ...] = ()
    options: tuple[tuple[str, dict], ...] = ()


@dataclass(frozen=True)
class StudySpec:
    """A validated study.

    Attributes
    ----------
    name : str
        Folder name of its results (``<results>/<name>``, ``<name>-tiny`` in tiny mode).
    source : str
        The file as given.
    tiny : bool
        Whether the ``[tiny]`` overrides are applied.
    parts : tuple of PartSpec
    report : ReportSpec
    chunk_size : int or None
        Cases per worker task (None: automatic).
    document : dict
        The TOML document as applied (tiny overrides merged), for the manifest.
    sha256 : str
        Hash of the file's bytes.
    """

    name: str
    source: str
    description: str
    tiny: bool
    parts: tuple[PartSpec, ...]
    report: ReportSpec = ReportSpec()
    chunk_size: int | None = None
    document: dict = field(default_factory=dict, compare=False, repr=False)
    sha256: str = ""
    origins: frozenset[str] = field(default=frozenset(), compare=False, repr=False)

    @property
    def folder(self) -> str:
        """Results folder name."""
        return f"{self.name}-tiny" if self.tiny else self.name

    def part(self, name: str) -> PartSpec:
        """The part called `name`."""
        for p in self.parts:
            if p.name == name:
                return p
        raise StudyError(f"{self.source}: no part {name!r}")

    @contextmanager
    def located(self) -> Iterator[None]:
        """Re-raise `StudyError` from values as ``<file>: [tiny.]<path>: ...``."""
        try:
            yield
        except StudyError as exc:
            raise StudyError(_locate(self.source, self.origins, str(exc))) from None


def _locate(source: str, origins: frozenset[str], message: str) -> str:
    path, sep, rest = message.partition(": ")
    if not sep or " " in path:
        return f"{source}: {message}"
    if any(path == o or path.startswith((o + ".", o + "[")) for o in origins):
        path = f"tiny.{path}"
    return f"{source}: {path}: {rest}"


# -------------------------------------------------------------- loading
def load_study(path: str | Path, tiny: bool = False) -> StudySpec:
    """Read and validate a study file.

    Parameters
    ----------
    path : path-like
        The TOML file.
    tiny : bool
        Apply the file's ``[tiny]`` overrides (small, fast cases).

    Returns
    -------
    StudySpec

    Raises
    ------
    StudyError
        Naming the file and the key path of the first problem. The ``[tiny]``
        overrides are checked even when `tiny` is false.

    Examples
    --------
    >>> spec = load_study("studies/basin.toml", tiny=True)  # doctest: +SKIP
    >>> [p.name for p in spec.parts]  # doctest: +SKIP
    ['fig2b', 'fig2c']
    """
    source = str(path)
    data = _read(Path(path), source)
    try:
        doc = tomllib.loads(data.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError(f"{source}: invalid TOML: {exc}") from None
    except RecursionError:
        raise StudyError(f"{source}: nested deeper than {MAX_DEPTH} levels") from None
    if _depth(doc) > MAX_DEPTH:
        raise StudyError(f"{source}: tables or lists nested deeper than {MAX_DEPTH} levels")
    digest = hashlib.sha256(data).hexdigest()
    overrides = doc.pop("tiny", {})
    with StudySpec(source=source, name="", description="", tiny=False, parts=()).located():
        if not isinstance(overrides, dict):
            raise StudyError(f"tiny: expected a table of overrides, got {show(overrides)}")
        for key in ("name", "tiny"):
            if key in overrides:
                raise StudyError(f"tiny.{key}: cannot be overridden")
    base = _build(source, doc, False, digest, frozenset())
    origins: set[str] = set()
    merged = _merge(doc, overrides, "", origins)
    small = _build(source, merged, True, digest, frozenset(origins))
    return small if tiny else base


def _read(path: Path, source: str) -> bytes:
    """The bytes of a regular study file of at most `MAX_FILE_BYTES` (never blocks)."""
    try:
        info = path.stat()
    except OSError as exc:
        raise StudyError(f"{source}: cannot read: {exc.strerror}") from None
    if not stat.S_ISREG(info.st_mode):
        what = "a folder" if stat.S_ISDIR(info.st_mode) else "not a regular file"
        raise StudyError(f"{source}: {what}; give a study file (TOML)")
    if info.st_size > MAX_FILE_BYTES:
        raise StudyError(
            f"{source}: {info.st_size} bytes; a study file is at most {MAX_FILE_BYTES} bytes"
        )
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:
        raise StudyError(f"{source}: cannot read: {exc.strerror}") from None
    if len(data) > MAX_FILE_BYTES:
        raise StudyError(f"{source}: a study file is at most {MAX_FILE_BYTES} bytes")
    return data


def _depth(doc: object) -> int:
    """Nesting depth of tables and lists (iterative: any depth is safe to measure)."""
    deepest, stack = 0, [(doc, 0)]
    while stack:
        node, level = stack.pop()
        if isinstance(node, dict | list):
            deepest = max(deepest, level + 1)
            if deepest > MAX_DEPTH:
                return deepest
            stack.extend(
                (v, level + 1) for v in (node.values() if isinstance(node, dict) else node)
            )
    return deepest


def _merge(base: dict, over: dict, prefix: str, origins: set[str]) -> dict:
    out = dict(base)
    for key, value in over.items():
        path = f"{prefix}{key}"
        old = out.get(key)
        same_mode = key != "sweep" or (
            isinstance(old, dict) and isinstance(value, dict) and set(old) == set(value)
        )
        if isinstance(old, dict) and isinstance(value, dict) and same_mode:
            out[key] = _merge(old, value, path + ".", origins)
        else:
            out[key] = value
            origins.add(path)
    return out


def _build(source: str, doc: dict, tiny: bool, digest: str, origins: frozenset[str]) -> StudySpec:
    shell = StudySpec(name="", source=source, description="", tiny=tiny, parts=(), origins=origins)
    with shell.located():
        if "imports" in doc:
            raise StudyError(IMPORTS_REFUSED)
        study = validate(doc)
        return StudySpec(
            name=study.name,
            source=source,
            description=study.description,
            tiny=tiny,
            parts=_parts(study),
            report=ReportSpec(
                tuple(study.report.generators), tuple((study.report.model_extra or {}).items())
            ),
            chunk_size=study.chunk_size,
            document=doc,
            sha256=digest,
            origins=origins,
        )


def _parts(study: StudyFile) -> tuple[PartSpec, ...]:
    if study.parts is None:
        main = PartTable.model_construct(
            task=study.task,
            description=study.description,
            fixed=study.fixed,
            sweep=study.sweep,
            metrics=study.metrics,
            plots=study.plots,
        )
        return (_part("main", main, {}, ""),)
    shared = study.fixed or {}
    out = []
    for name, body in study.parts.items():
        defaults = {"task": study.task, "metrics": study.metrics}
        given = {k: v for k, v in defaults.items() if k not in body.model_fields_set}
        out.append(_part(name, body.model_copy(update=given), shared, f"parts.{name}."))
    return tuple(out)


def _part(name: str, body: PartTable, shared: dict, prefix: str) -> PartSpec:
    if body.task is None:
        raise StudyError(
            f"{prefix}task: missing; name a task (simulate, equilibria, stability, ...)"
        )
    try:
        task = get_task(body.task)
    except StudyError as exc:
        raise StudyError(f"{prefix}task: {exc}") from None

    def lookup(pname: str, path: str) -> Param:
        return param_for(task, pname, path)

    fixed: list[tuple[str, Value]] = []
    for where, table in (("fixed", shared), (f"{prefix}fixed", body.fixed or {})):
        for pname, raw in flatten_table(table, _VECTOR).items():
            path = f"{where}.{pname}"
            fixed.append((pname, parse_value(lookup(pname, path), raw, path, short_name(pname))))
    sweep = build_sweep(body.sweep, f"{prefix}sweep", lookup, _VECTOR)
    plots = _plots(body, f"{prefix}plots", lookup)
    metrics = tuple(body.metrics or ())
    return PartSpec(name, task, tuple(fixed), sweep, metrics, plots, body.description)


def param_for(task: Task, name: str, path: str) -> Param:
    """The `Param` a study parameter name refers to (StudyError if unknown)."""
    params = task.all_params()
    if name in params:
        return params[name]
    head, dot, tail = name.partition(".")
    if dot and task.system and head in _VECTOR and tail:
        return Param("angle" if head == "alpha" else "number", positive=head == "mu")
    if dot and head == "var":
        if not check_var_name(tail):
            raise StudyError(
                f"{path}: bad variable name {tail!r} (an identifier, not pi/deg/rad nor pi "
                "followed by a unit)"
            )
        return Param("angle")
    known = ", ".join([*params, "alpha.<label>", "mu.<label>", "var.<name>"])
    raise StudyError(f"{path}: unknown parameter {name!r} for task {task.name} (known: {known})")


def _plots(body: PartTable, where: str, lookup) -> tuple[PlotSpec, ...]:
    """The part's plots; their axes must be numeric parameters of its task."""
    out = []
    for i, plot in enumerate(body.plots or ()):
        path = f"{where}[{i}]"
        options = dict(plot.options())
        for axis in ("x",) if plot.kind == "line" else ("x", "y"):  # a line's y is a metric
            if axis in options:
                param = lookup(options[axis], f"{path}.{axis}")
                if param.kind not in ("angle", "number", "int"):
                    raise StudyError(f"{path}.{axis}: {options[axis]!r} is not a numeric parameter")
        out.append(PlotSpec(plot.kind, plot.options()))
    return tuple(out)
