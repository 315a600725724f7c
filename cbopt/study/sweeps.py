"""Sweeps of a study part: ``grid``, ``zip``, ``random`` or ``cases``.

A sweep expands, when the study file is read, into *rows*: tuples of
``(parameter name, Value)`` that override the part's ``[fixed]`` values. Each
`Value` keeps the key path it came from, so a bad value found later (when the
expression is evaluated for a case) is still reported at its place in the file.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .errors import StudyError
from .registry import Param
from .values import MAX_CASES, check_bounds, check_literal, expand_list, parse_distribution, show

MODES = ("grid", "zip", "random", "cases")


@dataclass(frozen=True)
class Value:
    """A raw value from a study file and the key path it came from."""

    raw: object
    path: str


Row = tuple[tuple[str, Value], ...]


@dataclass(frozen=True)
class Sweep:
    """An expanded sweep.

    Attributes
    ----------
    mode : str
        ``"none"`` (one case), ``"grid"``, ``"zip"``, ``"random"`` or ``"cases"``.
    rows : tuple of Row
        One row per case.
    axes : tuple of (str, str)
        Swept parameter names with a short description of their values.
    sampler_seed : int or None
        Seed of a random sweep.
    """

    mode: str
    rows: tuple[Row, ...]
    axes: tuple[tuple[str, str], ...] = ()
    sampler_seed: int | None = None

    @property
    def names(self) -> tuple[str, ...]:
        """Swept parameter names."""
        return tuple(name for name, _ in self.axes)


# Resolves a parameter name (for the task) to its Param; raises on unknown names.
ParamLookup = Callable[[str, str], Param]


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


def _describe(values: list) -> str:
    nums = [v for v in values if isinstance(v, int | float) and not isinstance(v, bool)]
    if len(nums) == len(values) and len(values) > 3:
        return f"{len(values)} values from {min(nums):.6g} to {max(nums):.6g}"
    return ", ".join(show(v) for v in values[:8]) + (", ..." if len(values) > 8 else "")


def _axes(table: object, where: str, lookup: ParamLookup) -> list[tuple[str, list, str]]:
    if not isinstance(table, dict) or not table:
        raise StudyError(f"{where}: expected a table of parameter = list, got {show(table)}")
    out = []
    for name, raw in flatten_table(table).items():
        path = f"{where}.{name}"
        param = lookup(name, path)
        values = expand_list(param.kind, raw, path, param.choices)
        if param.kind in ("angle", "number", "int"):
            for i, v in enumerate(values):
                problem = check_bounds(param, v, _noun(name)) if _is_number(v) else None
                if problem:
                    raise StudyError(f"{path}[{i}]: {problem}")
        out.append((name, values, path))
    return out


def _noun(name: str) -> str:
    """How messages name a parameter: ``mu.2`` is ``mu``."""
    head, _, _ = name.partition(".")
    return head if head in ("alpha", "mu") else name


def _is_number(v: object) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _grid(table, where: str, lookup: ParamLookup) -> Sweep:
    axes = _axes(table, where, lookup)
    total = int(np.prod([len(v) for _, v, _ in axes]))
    if total > MAX_CASES:
        raise StudyError(f"{where}: the grid has {total} cases (more than {MAX_CASES})")
    rows = tuple(
        tuple(
            (name, Value(v, f"{path}[{i}]"))
            for (name, _, path), (i, v) in zip(axes, combo, strict=True)
        )
        for combo in itertools.product(*[list(enumerate(v)) for _, v, _ in axes])
    )
    return Sweep("grid", rows, tuple((n, _describe(v)) for n, v, _ in axes))


def _zip(table, where: str, lookup: ParamLookup) -> Sweep:
    axes = _axes(table, where, lookup)
    first, n = axes[0][0], len(axes[0][1])
    for name, values, _ in axes[1:]:
        if len(values) != n:
            raise StudyError(
                f"{where}: lists differ in length ({first} has {n}, {name} has {len(values)})"
            )
    rows = tuple(
        tuple((name, Value(values[i], f"{path}[{i}]")) for name, values, path in axes)
        for i in range(len(axes[0][1]))
    )
    return Sweep("zip", rows, tuple((n, _describe(v)) for n, v, _ in axes))


def _random(table, where: str, lookup: ParamLookup) -> Sweep:
    if not isinstance(table, dict):
        raise StudyError(f"{where}: expected a table (n, sampler_seed, distributions)")
    table = flatten_table(table)
    n = table.pop("n", None)
    if n is None:
        raise StudyError(f"{where}.n: missing; give the number of samples, e.g. n = 100")
    if not (isinstance(n, int) and not isinstance(n, bool) and 1 <= n <= MAX_CASES):
        raise StudyError(
            f"{where}.n: expected the number of samples (1..{MAX_CASES}), got {show(n)}"
        )
    seed = table.pop("sampler_seed", 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and seed >= 0):
        raise StudyError(f"{where}.sampler_seed: expected an integer >= 0, got {show(seed)}")
    if not table:
        raise StudyError(f'{where}: no distributions (e.g. "alpha.4" = "uniform(0, pi)")')
    rng = np.random.default_rng(seed)
    columns, axes = [], []
    for name, raw in table.items():
        path = f"{where}.{name}"
        param = lookup(name, path)
        dist = parse_distribution(param.kind, raw, path, param.choices)
        columns.append((name, dist.sample(rng, n), path))
        axes.append((name, str(raw)))
    rows = tuple(
        tuple((name, Value(values[i], path)) for name, values, path in columns) for i in range(n)
    )
    return Sweep("random", rows, tuple(axes), seed)


def _cases(items, where: str, lookup: ParamLookup, keep: frozenset[str]) -> Sweep:
    if not isinstance(items, list) or not items:
        raise StudyError(f"{where}: expected a non-empty list of tables ([[sweep.cases]])")
    rows, names = [], {}
    for i, item in enumerate(items):
        path = f"{where}[{i}]"
        if not isinstance(item, dict):
            raise StudyError(f"{path}: expected a table of parameters, got {show(item)}")
        row = []
        for name, raw in flatten_table(item, keep).items():
            p = f"{path}.{name}"
            param = lookup(name, p)
            problem = check_literal(param, raw, _noun(name), p)
            if problem:
                raise StudyError(f"{p}: {problem}")
            row.append((name, Value(raw, p)))
            names[name] = None
        rows.append(tuple(row))
    return Sweep("cases", tuple(rows), tuple((n, "per case") for n in names))


def build_sweep(table: object, where: str, lookup: ParamLookup, keep: frozenset[str]) -> Sweep:
    """Expand a ``[sweep]`` table (None: a single case)."""
    if table is None:
        return Sweep("none", ((),))
    if not isinstance(table, dict):
        raise StudyError(f"{where}: expected a table with one of {', '.join(MODES)}")
    unknown = [k for k in table if k not in MODES]
    if unknown:
        raise StudyError(f"{where}.{unknown[0]}: unknown sweep kind; use one of {', '.join(MODES)}")
    if len(table) != 1:
        given = ", ".join(table) or "none"
        raise StudyError(f"{where}: give exactly one of {', '.join(MODES)}; got {given}")
    mode, body = next(iter(table.items()))
    path = f"{where}.{mode}"
    if mode == "grid":
        return _grid(body, path, lookup)
    if mode == "zip":
        return _zip(body, path, lookup)
    if mode == "random":
        return _random(body, path, lookup)
    return _cases(body, path, lookup, keep)
