"""Read a study's results back, flat: one row per case, parameters + metrics.

`collect` joins the plan with the store; `export_study` writes one file per
part, ``<results>/<study>/export/<part>.parquet`` (pyarrow) or ``.csv``, with
columns ``id``, ``part``, ``case_status``, the resolved parameters, the chosen
metrics (flattened result keys; a name clashing with a parameter gets a
``result.`` prefix), and ``error``, ``elapsed``, ``worker``, ``finished_at``.
Lists and tables inside results are written as JSON text.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

from .errors import StudyError
from .plan import Plan, plan_study
from .records import flatten, select
from .runner import DEFAULT_RESULTS, store_path, study_folder
from .spec import StudySpec
from .store import Store

__all__ = [
    "FORMATS",
    "TRAILING",
    "Record",
    "collect",
    "export_study",
    "flat_rows",
]

FORMATS = ("parquet", "csv")
TRAILING = ("error", "elapsed", "worker", "finished_at")


@dataclass(frozen=True)
class Record:
    """One planned case with what the store holds for it (status None: pending)."""

    id: str
    part: str
    params: dict
    status: str | None
    result: dict | None
    error: str | None = None
    elapsed: float | None = None
    worker: str | None = None
    finished_at: str | None = None
    traceback: str | None = None

    @cached_property
    def flat(self) -> dict:
        """The result flattened with dotted keys (empty if not done; made once, read-only)."""
        return flatten(self.result) if self.result else {}


def collect(plan: Plan, results: str | Path = DEFAULT_RESULTS) -> dict[str, list[Record]]:
    """Every planned case of every part with its stored row (read-only)."""
    with Store(store_path(plan.spec, results), readonly=True) as store:
        rows = {r.id: r for r in store.rows(plan.unique())}
    out: dict[str, list[Record]] = {p.name: [] for p in plan.spec.parts}
    for c in plan.cases:
        r = rows.get(c.id)
        if r is None:
            out[c.part].append(Record(c.id, c.part, c.params, None, None))
            continue
        result = json.loads(r.result) if r.result else None
        out[c.part].append(
            Record(
                c.id,
                c.part,
                c.params,
                r.status,
                result,
                r.error,
                r.elapsed,
                r.worker,
                r.finished_at,
                r.traceback,
            )
        )
    return out


def flat_rows(records: list[Record], metrics: tuple[str, ...]) -> tuple[list[str], list[dict]]:
    """Column names and rows (dicts) of stored records."""
    params: dict[str, None] = {}
    values: dict[str, None] = {}
    rows = []
    for rec in records:
        if rec.status is None:
            continue
        params.update(dict.fromkeys(rec.params))
        chosen = select(rec.flat, metrics)
        values.update(dict.fromkeys(chosen))
        rows.append((rec, chosen))
    reserved = {"id", "part", "case_status", *params, *TRAILING}
    rename = {k: (f"result.{k}" if k in reserved else k) for k in values}
    columns = ["id", "part", "case_status", *params, *rename.values(), *TRAILING]
    out = []
    for rec, chosen in rows:
        row = {"id": rec.id, "part": rec.part, "case_status": rec.status}
        row.update(rec.params)
        row.update({rename[k]: v for k, v in chosen.items()})
        row.update({k: getattr(rec, k) for k in TRAILING})
        out.append({c: _cell(row.get(c)) for c in columns})
    return columns, out


def _cell(value: object) -> object:
    if isinstance(value, list | dict):
        return json.dumps(value, separators=(",", ":"))
    return value


def _arrow_column(values: list):
    import pyarrow as pa

    kinds = {type(v) for v in values if v is not None}
    if kinds <= {bool}:
        return pa.array(values, pa.bool_())
    if kinds <= {int}:
        return pa.array(values, pa.int64())
    if kinds <= {int, float}:
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    return pa.array([None if v is None else str(v) for v in values], pa.string())


def export_study(
    spec: StudySpec, fmt: str = "parquet", results: str | Path = DEFAULT_RESULTS
) -> list[Path]:
    """Write one flat file per part; returns the paths.

    Parameters
    ----------
    spec : StudySpec
    fmt : {"parquet", "csv"}
    results : path-like
        Results root.
    """
    if fmt not in FORMATS:
        raise StudyError(f"unknown export format {fmt!r}; choose one of {', '.join(FORMATS)}")
    plan = plan_study(spec)
    folder = study_folder(spec, results) / "export"
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for part, records in collect(plan, results).items():
        columns, rows = flat_rows(records, spec.part(part).metrics)
        path = folder / f"{part}.{fmt}"
        if fmt == "csv":
            with path.open("w", newline="") as fh:
                writer = csv.DictWriter(fh, columns)
                writer.writeheader()
                writer.writerows(rows)
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            table = pa.table({c: _arrow_column([r[c] for r in rows]) for c in columns})
            pq.write_table(table, path)
        written.append(path)
    return written
