"""Figures of a study part, from its records and ``plots`` entries.

Each `PlotSpec` becomes one PNG under ``<study>/figures/``; a figure that
cannot be drawn (a metric no result has, a boundary that does not fit the
axes) is skipped with a reason that the report prints.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .boundaries import BOUNDARIES
from .export import Record
from .spec import PartSpec, PlotSpec

__all__ = [
    "Figure",
    "draw",
]


@dataclass(frozen=True)
class Figure:
    """A drawn figure (path) or why it was skipped (path None)."""

    kind: str
    title: str
    path: Path | None
    note: str = ""


def _category(rec: Record, key: str) -> str:
    if rec.status is None:
        return "pending"
    if rec.status == "failed":
        return "failed"
    value = rec.flat.get(key)
    return "none" if value is None else str(value)


def _boundary(spec: PlotSpec, records: list[Record], x: str, y: str):
    name = spec.get("boundary")
    if not name:
        return None, ""
    b = BOUNDARIES[str(name)]
    why = b.mismatch([r.params for r in records], x, y)
    if why:
        return None, f"boundary {name} not drawn: {why}"
    return (b.f, b.label), b.note


def _xy(records: list[Record], spec: PlotSpec):
    x, y = str(spec.get("x")), str(spec.get("y"))
    missing = [a for a in (x, y) if any(a not in r.params for r in records)]
    if missing:
        return None, f"parameter {missing[0]!r} is not in the cases"
    xs = np.array([float(r.params[x]) for r in records])
    ys = np.array([float(r.params[y]) for r in records])
    if np.ptp(xs) == 0 or np.ptp(ys) == 0:
        return None, f"{x} and {y} must both vary over the part"
    return (x, y, xs, ys), ""


def draw(part: PartSpec, records: list[Record], spec: PlotSpec, index: int, folder: Path) -> Figure:
    """Draw one requested figure of `part` into `folder`."""
    from ..plotting import maps

    kind = spec.kind
    title = str(spec.get("title") or f"{part.name}: {kind.replace('_', ' ')}")
    path = folder / f"{part.name}_{kind}{'' if index == 0 else f'_{index}'}.png"
    if not records:
        return Figure(kind, title, None, "no cases")
    if kind in ("outcome_map", "stability_map"):
        axes, why = _xy(records, spec)
        if axes is None:
            return Figure(kind, title, None, why)
        x, y, xs, ys = axes
        boundary, note = _boundary(spec, records, x, y)
        labels = {"xlabel": str(spec.get("xlabel") or x), "ylabel": str(spec.get("ylabel") or y)}
        if kind == "outcome_map":
            metric = str(spec.get("metric") or "outcome")
            values = [_category(r, metric) for r in records]
            if all(v in ("none", "pending", "failed") for v in values):
                return Figure(kind, title, None, f"no result has {metric!r}")
            maps.save_category_map(xs, ys, values, path, title=title, boundary=boundary, **labels)
        else:
            eq = str(spec.get("equilibrium"))
            verdicts = [_category(r, f"{eq}.verdict") for r in records]
            if all(v in ("none", "pending", "failed") for v in verdicts):
                return Figure(kind, title, None, f"no result has {eq}.verdict")
            max_real = [r.flat.get(f"{eq}.max_real") for r in records]
            maps.save_stability_map(
                xs, ys, verdicts, max_real, path, title=title, boundary=boundary, **labels
            )
        return Figure(kind, title, path, note)
    if kind == "histogram":
        metric = str(spec.get("metric") or "outcome")
        counts = Counter(_category(r, metric) for r in records if r.status is not None)
        if not counts:
            return Figure(kind, title, None, "no finished cases")
        maps.save_histogram({part.name: dict(counts)}, path, title=title, xlabel=metric)
        return Figure(kind, title, path)
    if kind == "line":
        x, y = str(spec.get("x")), str(spec.get("y"))
        pts = sorted(
            (float(r.params[x]), float(r.flat[y]))
            for r in records
            if r.status == "done" and x in r.params and isinstance(r.flat.get(y), int | float)
        )
        if not pts:
            return Figure(kind, title, None, f"no finished case has {y!r}")
        xs, ys = (np.array(v) for v in zip(*pts, strict=True))
        maps.save_line(
            xs,
            ys,
            path,
            title=title,
            xlabel=str(spec.get("xlabel") or x),
            ylabel=str(spec.get("ylabel") or y),
        )
        return Figure(kind, title, path)
    return _loss_matrix(part, records, title, path)


def _loss_matrix(part: PartSpec, records: list[Record], title: str, path: Path) -> Figure:
    from ..plotting import maps

    finished = [r for r in records if r.status == "done" and "changed" in (r.result or {})]
    done = [r for r in finished if r.result.get("applied", True)]
    if not done:
        return Figure("loss_matrix", title, None, "no finished loss cases")
    note = f"{len(done)} runs"
    if len(done) < len(finished):
        note += f"; {len(finished) - len(done)} left out: they collided before the loss"
    agents = [k[len("alpha.") :] for k in done[0].params if k.startswith("alpha.")]
    lost = list(dict.fromkeys(str(r.params["agent"]) for r in done))
    frac = np.full((len(lost), len(agents)), np.nan)
    counts = []
    for i, a in enumerate(lost):
        runs = [r for r in done if str(r.params["agent"]) == a]
        counts.append(len(runs))
        for j, b in enumerate(agents):
            if b != a:
                frac[i, j] = np.mean([b in map(str, r.result["changed"]) for r in runs])
    maps.save_loss_matrix(lost, agents, frac, path, title=title, runs=counts)
    return Figure("loss_matrix", title, path, note)
