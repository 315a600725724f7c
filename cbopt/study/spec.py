"""Study files: read a TOML study, check every key, expand its sweeps.

A study file (see ``studies/*.toml`` and the README) has a ``name``, a
``task`` with ``[fixed]`` parameters and a ``[sweep]``, or several
``[parts.<name>]`` each with their own task, fixed values and sweep (top-level
``[fixed]`` values are shared by every part). ``metrics`` name the result keys
exported and reported, ``plots`` the figures; ``[tiny]`` holds overrides (same
shape as the file) used by ``--tiny`` and the tests; ``[report]`` lists extra
report generators. Every unknown key or malformed value is a `StudyError`
naming the file and the key path (``studies/x.toml: sweep.grid.alpha.4: ...``).

A study file is data only: loading it never imports or runs code. Tasks of
other packages come from the ``cbopt.tasks`` entry point group, loaded when a
study names a task that is not built in (`cbopt.study.registry.get_task`).
"""

from __future__ import annotations

import hashlib
import re
import stat
import tomllib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from .errors import StudyError
from .registry import Param, Task, get_task
from .sweeps import Sweep, Value, build_sweep, flatten_table
from .values import check_literal, check_var_name, show

TOP_KEYS = ("name", "description", "task", "chunk_size", "fixed", "sweep")
TOP_KEYS += ("metrics", "plots", "parts", "report", "tiny")
IMPORTS_REFUSED = (
    "imports: study files cannot import code; a package provides tasks through an entry "
    "point in the group 'cbopt.tasks' (or call cbopt.study.register_task from Python first)"
)
PART_KEYS = ("task", "description", "fixed", "sweep", "metrics", "plots")
_AXES = {"x": True, "y": True, "xlabel": False, "ylabel": False, "boundary": False}
PLOT_OPTIONS = {
    "outcome_map": {**_AXES, "metric": False, "title": False},
    "stability_map": {**_AXES, "equilibrium": True, "title": False},
    "histogram": {"metric": False, "title": False},
    "loss_matrix": {"title": False},
    "line": {"x": True, "y": True, "xlabel": False, "ylabel": False, "title": False},
}
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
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
        _known(doc, TOP_KEYS, "")
        name = doc.get("name")
        if not isinstance(name, str) or not _NAME.fullmatch(name):
            raise StudyError(f"name: expected a folder-safe name like 'basin', got {show(name)}")
        chunk = doc.get("chunk_size")
        if chunk is not None and not (
            isinstance(chunk, int) and not isinstance(chunk, bool) and chunk >= 1
        ):
            raise StudyError(f"chunk_size: expected an integer >= 1, got {show(chunk)}")
        parts = _parts(doc)
        return StudySpec(
            name=name,
            source=source,
            description=_string(doc.get("description", ""), "description"),
            tiny=tiny,
            parts=parts,
            report=_report(doc.get("report", {})),
            chunk_size=chunk,
            document=doc,
            sha256=digest,
            origins=origins,
        )


def _known(table: dict, keys: tuple[str, ...], prefix: str) -> None:
    for key in table:
        if key not in keys:
            raise StudyError(f"{prefix}{key}: unknown key; expected one of {', '.join(keys)}")


def _string(value: object, path: str) -> str:
    if not isinstance(value, str):
        raise StudyError(f"{path}: expected a string, got {show(value)}")
    return value


def _strings(value: object, path: str) -> list[str]:
    if not isinstance(value, list):
        raise StudyError(f"{path}: expected a list of strings, got {show(value)}")
    return [_string(v, f"{path}[{i}]") for i, v in enumerate(value)]


def _parts(doc: dict) -> tuple[PartSpec, ...]:
    parts = doc.get("parts")
    if parts is None:
        return (_part("main", doc, {}, ""),)
    if not isinstance(parts, dict) or not parts:
        raise StudyError(f"parts: expected tables [parts.<name>], got {show(parts)}")
    for key in ("sweep", "plots"):
        if key in doc:
            raise StudyError(f"{key}: with [parts], give each part its own {key}")
    shared = doc.get("fixed", {})
    if not isinstance(shared, dict):
        raise StudyError(f"fixed: expected a table of parameters, got {show(shared)}")
    defaults = {k: doc[k] for k in ("task", "metrics") if k in doc}
    out = []
    for name, body in parts.items():
        where = f"parts.{name}"
        if not _NAME.fullmatch(name):
            raise StudyError(f"{where}: part names must be folder-safe, got {name!r}")
        if not isinstance(body, dict):
            raise StudyError(f"{where}: expected a table, got {show(body)}")
        _known(body, PART_KEYS, where + ".")
        out.append(_part(name, defaults | body, shared, where + "."))
    return tuple(out)


def _part(name: str, body: dict, shared: dict, prefix: str) -> PartSpec:
    task_name = body.get("task")
    if task_name is None:
        raise StudyError(
            f"{prefix}task: missing; name a task (simulate, equilibria, stability, ...)"
        )
    try:
        task = get_task(_string(task_name, f"{prefix}task"))
    except StudyError as exc:
        raise StudyError(f"{prefix}task: {exc}") from None

    def lookup(pname: str, path: str) -> Param:
        return param_for(task, pname, path)

    fixed: list[tuple[str, Value]] = []
    for where, table in (("fixed", shared), (f"{prefix}fixed", body.get("fixed", {}))):
        if not isinstance(table, dict):
            raise StudyError(f"{where}: expected a table of parameters, got {show(table)}")
        for pname, raw in flatten_table(table, _VECTOR).items():
            path = f"{where}.{pname}"
            param = lookup(pname, path)
            head = pname.partition(".")[0]
            problem = check_literal(param, raw, head if head in _VECTOR else pname, path)
            if problem:
                raise StudyError(f"{path}: {problem}")
            fixed.append((pname, Value(raw, path)))
    sweep = build_sweep(body.get("sweep"), f"{prefix}sweep", lookup, _VECTOR)
    metrics = _strings(body.get("metrics", []), f"{prefix}metrics")
    plots = _plots(body.get("plots", []), f"{prefix}plots", lookup)
    description = _string(body.get("description", ""), f"{prefix}description")
    return PartSpec(name, task, tuple(fixed), sweep, tuple(metrics), plots, description)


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
            raise StudyError(f"{path}: bad variable name {tail!r} (an identifier, not pi/deg/rad)")
        return Param("angle")
    known = ", ".join([*params, "alpha.<label>", "mu.<label>", "var.<name>"])
    raise StudyError(f"{path}: unknown parameter {name!r} for task {task.name} (known: {known})")


def _plots(items: object, where: str, lookup) -> tuple[PlotSpec, ...]:
    if not isinstance(items, list):
        raise StudyError(f"{where}: expected a list of plot names or tables, got {show(items)}")
    out = []
    for i, item in enumerate(items):
        path = f"{where}[{i}]"
        body = {"kind": item} if isinstance(item, str) else item
        if not isinstance(body, dict) or not isinstance(body.get("kind"), str):
            raise StudyError(
                f"{path}: expected a plot name or a table with kind = ..., got {show(item)}"
            )
        kind = body["kind"]
        if kind not in PLOT_OPTIONS:
            raise StudyError(
                f"{path}.kind: unknown plot {kind!r}; known: {', '.join(PLOT_OPTIONS)}"
            )
        options = PLOT_OPTIONS[kind]
        for key, value in body.items():
            if key != "kind" and key not in options:
                raise StudyError(
                    f"{path}.{key}: unknown option of {kind}; known: {', '.join(options)}"
                )
            if key != "kind" and not isinstance(value, str):
                raise StudyError(f"{path}.{key}: expected a string, got {show(value)}")
        for key, required in options.items():
            if required and key not in body:
                raise StudyError(f"{path}: {kind} needs {key} = ...")
        for axis in ("x",) if kind == "line" else ("x", "y"):  # a line's y is a metric
            if axis in body:
                param = lookup(body[axis], f"{path}.{axis}")
                if param.kind not in ("angle", "number", "int"):
                    raise StudyError(f"{path}.{axis}: {body[axis]!r} is not a numeric parameter")
        if "boundary" in body:
            from .boundaries import BOUNDARIES

            if body["boundary"] not in BOUNDARIES:
                raise StudyError(
                    f"{path}.boundary: unknown boundary {body['boundary']!r}; known: "
                    f"{', '.join(BOUNDARIES)}"
                )
        out.append(PlotSpec(kind, tuple((k, v) for k, v in body.items() if k != "kind")))
    return tuple(out)


def _report(table: object) -> ReportSpec:
    if not isinstance(table, dict):
        raise StudyError(f"report: expected a table, got {show(table)}")
    generators = _strings(table.get("generators", []), "report.generators")
    options = []
    for key, value in table.items():
        if key == "generators":
            continue
        if key not in generators:
            raise StudyError(
                f"report.{key}: unknown key; option tables must be named after a generator "
                "listed in report.generators"
            )
        if not isinstance(value, dict):
            raise StudyError(f"report.{key}: expected a table of options, got {show(value)}")
        options.append((key, value))
    return ReportSpec(tuple(generators), tuple(options))
