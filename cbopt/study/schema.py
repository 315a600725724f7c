"""The schema of a study file: its tables and keys as typed models (pydantic).

`validate` checks a TOML document against `StudyFile` and returns the typed
model; the first problem becomes a `StudyError` ``"<key path>: <problem>"``
(the loader adds the file name). Each model says how its problems read: what
it is (`TABLE`), an unknown key (`UNKNOWN`) and a missing one (`missing`).

Parameter tables (``[fixed]``, the bodies of ``grid``, ``zip`` and ``random``
sweeps, each ``[[sweep.cases]]``) are tables of any keys here: their keys are
the parameters of the part's task, and their values are read against the
task's `Param`\\ s by `cbopt.study.values` when the parts are built.
"""

from __future__ import annotations

import re
import types
import typing
from collections.abc import Callable
from typing import Annotated, Any, ClassVar, Literal

from pydantic import (
    AfterValidator,
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    ValidationError,
    model_validator,
)
from pydantic_core import PydanticCustomError

from .boundaries import BOUNDARIES
from .errors import StudyError
from .values import MAX_CASES, is_int, show

__all__ = ["PART_KEYS", "PLOT_OPTIONS", "SWEEP_MODES", "TOP_KEYS", "StudyFile", "validate"]

FOLDER_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
"""Study and part names (they name folders and files)."""


def problem(message: str, at: str = "") -> PydanticCustomError:
    """A problem with our own message; `at` extends the key path (``"colour"``)."""
    return PydanticCustomError("cbopt", "{message}", {"message": message, "at": at})


def _expect(what: str, ok: Callable[[Any], bool]) -> BeforeValidator:
    """Refuse values that are not `what` (``expected <what>, got <value>``)."""

    def check(value: Any) -> Any:
        if not ok(value):
            raise problem(f"expected {what}, got {show(value)}")
        return value

    return BeforeValidator(check)


def _is_table(v: object) -> bool:
    return isinstance(v, dict)


def _is_list(v: object) -> bool:
    return isinstance(v, list)


Text = Annotated[str, _expect("a string", lambda v: isinstance(v, str))]
Strings = Annotated[list[Text], _expect("a list of strings", _is_list)]
Params = Annotated[dict[str, Any], _expect("a table of parameters", _is_table)]
AxisTable = Annotated[
    dict[str, Any], _expect("a table of parameter = list", lambda v: _is_table(v) and bool(v))
]


def _part_name(name: str) -> str:
    if not FOLDER_NAME.fullmatch(name):
        raise problem(f"part names must be folder-safe, got {name!r}")
    return name


def _boundary(name: str) -> str:
    if name not in BOUNDARIES:
        raise problem(f"unknown boundary {name!r}; known: {', '.join(BOUNDARIES)}")
    return name


class _Table(BaseModel):
    """A TOML table with fixed keys."""

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)
    TABLE: ClassVar[str] = "a table"
    UNKNOWN: ClassVar[str] = "unknown key; expected one of {keys}"

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        """The keys of the table, in order."""
        return tuple(cls.model_fields)

    @classmethod
    def unknown(cls, key: str) -> str:
        """The message for an unknown `key`."""
        return cls.UNKNOWN.format(keys=", ".join(cls.keys()))

    @classmethod
    def missing(cls, key: str) -> tuple[str, bool]:
        """The message for a missing `key`, and whether it is reported at the table."""
        return "missing", False


# ------------------------------------------------------------------ plots
class _Plot(_Table):
    UNKNOWN: ClassVar[str] = "unknown option of {kind}; known: {keys}"

    @classmethod
    def kind_name(cls) -> str:
        """The plot kind (the value of its ``kind`` key)."""
        return typing.get_args(cls.model_fields["kind"].annotation)[0]

    @classmethod
    def keys(cls) -> tuple[str, ...]:
        return tuple(k for k in cls.model_fields if k != "kind")

    @classmethod
    def unknown(cls, key: str) -> str:
        return cls.UNKNOWN.format(kind=cls.kind_name(), keys=", ".join(cls.keys()))

    @classmethod
    def missing(cls, key: str) -> tuple[str, bool]:
        return f"{cls.kind_name()} needs {key} = ...", True

    def options(self) -> tuple[tuple[str, str], ...]:
        """The options given, in the order of `keys`."""
        return tuple((k, getattr(self, k)) for k in self.keys() if k in self.model_fields_set)


Boundary = Annotated[Text, AfterValidator(_boundary)]


class _XY(_Plot):
    """Options of a plot over two axes (their fields come first)."""

    x: Text
    y: Text
    xlabel: Text | None = None
    ylabel: Text | None = None


class _Map(_XY):
    boundary: Boundary | None = None


class OutcomeMap(_Map):
    kind: Literal["outcome_map"]
    metric: Text | None = None
    title: Text | None = None


class StabilityMap(_Map):
    kind: Literal["stability_map"]
    equilibrium: Text
    title: Text | None = None


class Histogram(_Plot):
    kind: Literal["histogram"]
    metric: Text | None = None
    title: Text | None = None


class LossMatrix(_Plot):
    kind: Literal["loss_matrix"]
    title: Text | None = None


class Line(_XY):
    kind: Literal["line"]
    title: Text | None = None


PLOTS: tuple[type[_Plot], ...] = (OutcomeMap, StabilityMap, Histogram, LossMatrix, Line)
PLOT_OPTIONS = {
    m.kind_name(): {k: m.model_fields[k].is_required() for k in m.keys()} for m in PLOTS
}
"""Plot kind -> option -> whether it is required."""


def _plot_table(item: object) -> object:
    if isinstance(item, str):
        return {"kind": item}
    if not (isinstance(item, dict) and isinstance(item.get("kind"), str)):
        raise problem(f"expected a plot name or a table with kind = ..., got {show(item)}")
    return item


Plot = Annotated[
    Annotated[
        OutcomeMap | StabilityMap | Histogram | LossMatrix | Line, Field(discriminator="kind")
    ],
    BeforeValidator(_plot_table),
]
Plots = Annotated[list[Plot], _expect("a list of plot names or tables", _is_list)]


# ----------------------------------------------------------------- sweeps
class RandomTable(_Table):
    """``[sweep.random]``: ``n``, ``sampler_seed`` and one distribution per parameter."""

    model_config = ConfigDict(extra="allow", strict=True, frozen=True)
    TABLE: ClassVar[str] = "a table (n, sampler_seed, distributions)"
    n: Annotated[
        int,
        _expect(
            f"the number of samples (1..{MAX_CASES})", lambda v: is_int(v) and 1 <= v <= MAX_CASES
        ),
    ]
    sampler_seed: Annotated[int, _expect("an integer >= 0", lambda v: is_int(v) and v >= 0)] = 0

    @classmethod
    def missing(cls, key: str) -> tuple[str, bool]:
        return "missing; give the number of samples, e.g. n = 100", False

    @model_validator(mode="after")
    def _some(self) -> RandomTable:
        if not self.model_extra:
            raise problem('no distributions (e.g. "alpha.4" = "uniform(0, pi)")')
        return self


class SweepTable(_Table):
    """``[sweep]``: exactly one of the sweep modes."""

    TABLE: ClassVar[str] = "a table with one of grid, zip, random, cases"
    UNKNOWN: ClassVar[str] = "unknown sweep kind; use one of {keys}"
    grid: AxisTable | None = None
    zip: AxisTable | None = None
    random: RandomTable | None = None
    cases: (
        Annotated[
            list[Params],
            _expect(
                "a non-empty list of tables ([[sweep.cases]])", lambda v: _is_list(v) and bool(v)
            ),
        ]
        | None
    ) = None

    @model_validator(mode="after")
    def _one(self) -> SweepTable:
        given = [k for k in self.keys() if k in self.model_fields_set]
        if len(given) != 1:
            modes = ", ".join(self.keys())
            raise problem(f"give exactly one of {modes}; got {', '.join(given) or 'none'}")
        return self

    @property
    def mode(self) -> str:
        """The sweep mode given."""
        return next(k for k in self.keys() if k in self.model_fields_set)


SWEEP_MODES = SweepTable.keys()


# ------------------------------------------------------------ file, parts
class ReportTable(_Table):
    """``[report]``: generators, and an option table per generator."""

    model_config = ConfigDict(extra="allow", strict=True, frozen=True)
    generators: Strings = []

    @model_validator(mode="after")
    def _options(self) -> ReportTable:
        for key, value in (self.model_extra or {}).items():
            if key not in self.generators:
                raise problem(
                    "unknown key; option tables must be named after a generator listed in "
                    "report.generators",
                    key,
                )
            if not isinstance(value, dict):
                raise problem(f"expected a table of options, got {show(value)}", key)
        return self


class PartTable(_Table):
    """``[parts.<name>]``: one part of a study."""

    task: Text | None = None
    description: Text = ""
    fixed: Params | None = None
    sweep: SweepTable | None = None
    metrics: Strings | None = None
    plots: Plots | None = None


class StudyFile(_Table):
    """A study file (``[tiny]`` overrides are merged in before it is validated)."""

    name: Annotated[
        str,
        _expect(
            "a folder-safe name like 'basin'",
            lambda v: isinstance(v, str) and bool(FOLDER_NAME.fullmatch(v)),
        ),
    ]
    description: Text = ""
    task: Text | None = None
    chunk_size: (
        Annotated[int, _expect("an integer >= 1", lambda v: is_int(v) and v >= 1)] | None
    ) = None
    fixed: Params | None = None
    sweep: SweepTable | None = None
    metrics: Strings | None = None
    plots: Plots | None = None
    parts: (
        Annotated[
            dict[Annotated[str, AfterValidator(_part_name)], PartTable],
            _expect("tables [parts.<name>]", lambda v: _is_table(v) and bool(v)),
        ]
        | None
    ) = None
    report: ReportTable = ReportTable()
    tiny: Params | None = None

    @classmethod
    def missing(cls, key: str) -> tuple[str, bool]:
        return "missing; give a folder-safe name like name = 'basin'", False

    @model_validator(mode="after")
    def _parts_own_sweeps(self) -> StudyFile:
        if self.parts is not None:
            for key in ("sweep", "plots"):
                if key in self.model_fields_set:
                    raise problem(f"with [parts], give each part its own {key}", key)
        return self


TOP_KEYS = StudyFile.keys()
PART_KEYS = PartTable.keys()


# ----------------------------------------------------------------- errors
def validate(doc: dict) -> StudyFile:
    """`doc` as a `StudyFile` (StudyError ``"<key path>: <problem>"`` on the first problem)."""
    try:
        return StudyFile.model_validate(doc)
    except ValidationError as exc:
        raise _error(exc) from None


def _error(exc: ValidationError) -> StudyError:
    errors = sorted(exc.errors(), key=lambda e: e["type"] != "extra_forbidden")
    e = errors[0]
    loc, owners, here = _walk(e["loc"])
    kind, ctx = e["type"], e.get("ctx") or {}
    if kind == "cbopt":
        message = ctx["message"]
        loc = [*loc, *([ctx["at"]] if ctx.get("at") else [])]
    elif kind == "extra_forbidden":
        message = owners[-1].unknown(str(loc[-1]))
    elif kind == "missing":
        message, at_table = owners[-1].missing(str(loc[-1]))
        loc = loc[:-1] if at_table else loc
    elif kind == "union_tag_invalid":
        loc = [*loc, "kind"]
        message = f"unknown plot {ctx['tag']!r}; known: {', '.join(PLOT_OPTIONS)}"
    elif kind in ("model_type", "model_attributes_type", "dict_type") and here is not None:
        message = f"expected {here.TABLE}, got {show(e['input'])}"
    else:
        message = e["msg"]
    path = "".join(f"[{k}]" if isinstance(k, int) else f".{k}" for k in loc).lstrip(".")
    return StudyError(f"{path}: {message}" if path else message)


def _unwrap(tp: Any) -> Any:
    """The type under ``Annotated[...]`` and ``... | None``."""
    while True:
        if typing.get_origin(tp) is Annotated:
            tp = typing.get_args(tp)[0]
        elif typing.get_origin(tp) in (typing.Union, types.UnionType) and type(
            None
        ) in typing.get_args(tp):
            rest = [a for a in typing.get_args(tp) if a is not type(None)]
            tp = rest[0] if len(rest) == 1 else typing.Union[tuple(rest)]  # noqa: UP007
        else:
            return tp


def _walk(loc: tuple) -> tuple[list, list, type[_Table] | None]:
    """The key path of a pydantic error location, the table of each key, the table at its end.

    Drops what pydantic adds to a location: a plot's kind (the tag of the union
    of plot tables) and ``[key]`` (an error in a table's key).
    """
    tp: Any = StudyFile
    path: list = []
    owners: list = []
    for item in loc:
        tp = _unwrap(tp)
        if item == "[key]":
            continue
        if typing.get_origin(tp) in (typing.Union, types.UnionType):
            tp = next(m for m in typing.get_args(tp) if m.kind_name() == item)  # a plot's kind
            continue
        path.append(item)
        owners.append(tp if isinstance(tp, type) and issubclass(tp, _Table) else None)
        if owners[-1] is not None:
            field = tp.model_fields.get(item)
            tp = field.annotation if field is not None else None
        elif typing.get_origin(tp) in (list, dict):
            tp = typing.get_args(tp)[-1]
        else:
            tp = None
    here = _unwrap(tp)
    return path, owners, here if isinstance(here, type) and issubclass(here, _Table) else None
