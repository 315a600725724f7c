"""Sweeps of a study part: ``grid``, ``zip``, ``random`` or ``cases``.

A sweep is built, when the study file is read, from its typed values: the axes
of a ``grid`` or ``zip`` (`cbopt.study.axes`), the distributions of a
``random`` sweep, or the explicit ``cases``. Its size is known from them
(`Sweep.size`) before any row is made; `Sweep.rows` then yields the *rows*:
tuples of ``(parameter name, Value)`` that override the part's ``[fixed]``
values. Each value keeps the key path it came from, so a bad value found later
(when an expression is evaluated for a case) is still reported at its place in
the file.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from .axes import Axis, Distribution, parse_axis, parse_distribution
from .errors import StudyError
from .registry import Param
from .schema import SWEEP_MODES, SweepTable
from .values import MAX_CASES, Scalar, Value, parse_value

__all__ = ["MODES", "Row", "Sweep", "build_sweep", "flatten_table", "short_name"]

MODES = SWEEP_MODES

Row = tuple[tuple[str, Value], ...]

# Resolves a parameter name (for the task) to its Param; raises on unknown names.
ParamLookup = Callable[[str, str], Param]


@dataclass(frozen=True)
class Sweep:
    """A sweep, as typed values: its rows are made on demand (`rows`).

    Attributes
    ----------
    mode : str
        ``"none"`` (one case), ``"grid"``, ``"zip"``, ``"random"`` or ``"cases"``.
    columns : tuple of (str, Axis or Distribution)
        The swept parameters of a grid, zip or random sweep.
    cases : tuple of Row
        The rows of a ``cases`` sweep (and the one empty row of ``none``).
    n : int
        Draws of a random sweep.
    sampler_seed : int or None
        Seed of a random sweep.
    """

    mode: str
    columns: tuple[tuple[str, Axis | Distribution], ...] = ()
    cases: tuple[Row, ...] = ((),)
    n: int = 0
    sampler_seed: int | None = None

    @property
    def size(self) -> int:
        """Number of rows (computed from the values, nothing expanded)."""
        if self.mode == "grid":
            return math.prod(axis.size for _, axis in self.columns)  # type: ignore[union-attr]
        if self.mode == "zip":
            return self.columns[0][1].size  # type: ignore[union-attr]
        return self.n if self.mode == "random" else len(self.cases)

    @property
    def axes(self) -> tuple[tuple[str, str], ...]:
        """Swept parameter names with a short description of their values."""
        if self.mode in ("grid", "zip"):
            return tuple((name, axis.describe()) for name, axis in self.columns)  # type: ignore[union-attr]
        if self.mode == "random":
            return tuple((name, dist.text) for name, dist in self.columns)  # type: ignore[union-attr]
        names = dict.fromkeys(name for row in self.cases for name, _ in row)
        return tuple((name, "per case") for name in names)

    @property
    def names(self) -> tuple[str, ...]:
        """Swept parameter names."""
        return tuple(name for name, _ in self.axes)

    def rows(self) -> Iterator[Row]:
        """The rows, in sweep order (a random sweep's draws are made here, from its seed)."""
        if self.mode == "grid":
            names = [name for name, _ in self.columns]
            values = [axis.values() for _, axis in self.columns]  # type: ignore[union-attr]
            for combo in itertools.product(*values):
                yield tuple(zip(names, combo, strict=True))
        elif self.mode == "zip":
            values = [axis.values() for _, axis in self.columns]  # type: ignore[union-attr]
            names = [name for name, _ in self.columns]
            for combo in zip(*values, strict=True):
                yield tuple(zip(names, combo, strict=True))
        elif self.mode == "random":
            yield from self._draws()
        else:
            yield from self.cases

    def _draws(self) -> Iterator[Row]:
        rng = np.random.default_rng(self.sampler_seed)
        columns = []
        for _, dist in self.columns:
            draws = dist.sample(rng, self.n)  # type: ignore[union-attr]
            columns.append(
                [d if isinstance(d, Scalar) else Scalar(dist.kind, d, dist.path) for d in draws]  # type: ignore[union-attr]
            )
        names = [name for name, _ in self.columns]
        for i in range(self.n):
            yield tuple((name, column[i]) for name, column in zip(names, columns, strict=True))


def flatten_table(table: dict, keep_tables: frozenset[str] = frozenset()) -> dict:
    """Dotted TOML keys back to names: ``{"alpha": {"4": x}}`` -> ``{"alpha.4": x}``.

    Tables under a name in `keep_tables` stay values (per-agent tables).
    """
    out: dict = {}
    for key, value in table.items():
        if isinstance(value, dict) and key not in keep_tables:
            for sub, v in flatten_table(value).items():
                out[f"{key}.{sub}"] = v
        else:
            out[key] = value
    return out


def short_name(name: str) -> str:
    """How messages name a parameter: ``mu.2`` is ``mu``."""
    head, _, _ = name.partition(".")
    return head if head in ("alpha", "mu") else name


def _axes(table: dict, where: str, lookup: ParamLookup) -> list[tuple[str, Axis]]:
    out = []
    for name, raw in flatten_table(table).items():
        path = f"{where}.{name}"
        out.append((name, parse_axis(lookup(name, path), raw, path, short_name(name))))
    return out


def _grid(table: dict, where: str, lookup: ParamLookup) -> Sweep:
    sweep = Sweep("grid", tuple(_axes(table, where, lookup)))
    if sweep.size > MAX_CASES:
        raise StudyError(f"{where}: the grid has {sweep.size} cases (more than {MAX_CASES})")
    return sweep


def _zip(table: dict, where: str, lookup: ParamLookup) -> Sweep:
    axes = _axes(table, where, lookup)
    (first, axis), rest = axes[0], axes[1:]
    for name, other in rest:
        if other.size != axis.size:
            raise StudyError(
                f"{where}: lists differ in length ({first} has {axis.size}, {name} has "
                f"{other.size})"
            )
    return Sweep("zip", tuple(axes))


def _random(table, where: str, lookup: ParamLookup) -> Sweep:
    columns = []
    for name, raw in flatten_table(dict(table.model_extra)).items():
        path = f"{where}.{name}"
        columns.append((name, parse_distribution(lookup(name, path), raw, path)))
    return Sweep("random", tuple(columns), n=table.n, sampler_seed=table.sampler_seed)


def _cases(items: list[dict], where: str, lookup: ParamLookup, keep: frozenset[str]) -> Sweep:
    rows = []
    for i, item in enumerate(items):
        row = []
        for name, raw in flatten_table(item, keep).items():
            path = f"{where}[{i}].{name}"
            row.append((name, parse_value(lookup(name, path), raw, path, short_name(name))))
        rows.append(tuple(row))
    return Sweep("cases", cases=tuple(rows))


def build_sweep(
    table: SweepTable | None, where: str, lookup: ParamLookup, keep: frozenset[str]
) -> Sweep:
    """The `Sweep` of a validated ``[sweep]`` table (None: a single case)."""
    if table is None:
        return Sweep("none")
    mode = table.mode
    body, path = getattr(table, mode), f"{where}.{mode}"
    if mode == "grid":
        return _grid(body, path, lookup)
    if mode == "zip":
        return _zip(body, path, lookup)
    if mode == "random":
        return _random(body, path, lookup)
    return _cases(body, path, lookup, keep)
