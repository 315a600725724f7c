"""The results store of a study: one SQLite file, written by the runner alone.

``<results>/<study>/store.sqlite`` holds one row per case id in table
``cases`` (id, task, params JSON, status ``done`` | ``failed``, result JSON,
error (one line), traceback, elapsed seconds, worker, finished_at (UTC ISO),
attempts). The database runs in WAL mode so ``cbopt study status`` can read it
while a run writes; every finished case is its own transaction, so a killed
run loses at most the cases still in flight. A ``done`` row is never
replaced; a ``failed`` one only by a new attempt.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

_SCHEMA = """
CREATE TABLE IF NOT EXISTS cases (
    id TEXT PRIMARY KEY,
    task TEXT NOT NULL,
    params TEXT NOT NULL,
    status TEXT NOT NULL CHECK (status IN ('done', 'failed')),
    result TEXT,
    error TEXT,
    traceback TEXT,
    elapsed REAL,
    worker TEXT,
    finished_at TEXT,
    attempts INTEGER NOT NULL DEFAULT 1
)
"""
_UPSERT = """
INSERT INTO cases (id, task, params, status, result, error, traceback, elapsed, worker,
                   finished_at)
VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?)
ON CONFLICT (id) DO UPDATE SET
    status = excluded.status, result = excluded.result, error = excluded.error,
    traceback = excluded.traceback, elapsed = excluded.elapsed, worker = excluded.worker,
    finished_at = excluded.finished_at, attempts = cases.attempts + 1
WHERE cases.status != 'done'
"""
COLUMNS = ("id", "task", "params", "status", "result", "error", "traceback", "elapsed")
COLUMNS += ("worker", "finished_at", "attempts")


@dataclass(frozen=True)
class CaseResult:
    """What a worker sends back for one case (result already JSON text)."""

    id: str
    status: str
    result: str | None
    error: str | None
    traceback: str | None
    elapsed: float
    worker: str
    finished_at: str


@dataclass(frozen=True)
class StoredCase:
    """One row of the store."""

    id: str
    task: str
    params: str
    status: str
    result: str | None
    error: str | None
    traceback: str | None
    elapsed: float | None
    worker: str | None
    finished_at: str | None
    attempts: int


class Store:
    """A study's SQLite store (use as a context manager).

    Parameters
    ----------
    path : path-like
        The database file; created (with its folder) unless `readonly`.
    readonly : bool
        Open for reading only; a missing file reads as empty.
    """

    def __init__(self, path: str | Path, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self._conn: sqlite3.Connection | None = None
        if readonly:
            if self.path.exists():
                self._conn = sqlite3.connect(f"file:{self.path}?mode=ro", uri=True, timeout=30)
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._conn = sqlite3.connect(self.path, timeout=30)
        self._conn.execute("PRAGMA journal_mode=WAL")
        self._conn.execute("PRAGMA synchronous=NORMAL")
        self._conn.execute(_SCHEMA)
        self._conn.commit()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Commit and close."""
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def statuses(self) -> dict[str, str]:
        """Case id -> ``done`` or ``failed`` for every stored case."""
        if self._conn is None:
            return {}
        return dict(self._conn.execute("SELECT id, status FROM cases"))

    def record(self, result: CaseResult, task: str, params_json: str) -> None:
        """Store one finished case in its own transaction (a done row is kept)."""
        if self._conn is None or self.readonly:
            raise RuntimeError("the store is not open for writing")
        r = result
        with self._conn:
            self._conn.execute(
                _UPSERT,
                (
                    r.id,
                    task,
                    params_json,
                    r.status,
                    r.result,
                    r.error,
                    r.traceback,
                    r.elapsed,
                    r.worker,
                    r.finished_at,
                ),
            )

    def rows(self, ids: Iterable[str] | None = None) -> Iterator[StoredCase]:
        """Stored rows (all, or those of `ids` that exist)."""
        if self._conn is None:
            return
        query = f"SELECT {', '.join(COLUMNS)} FROM cases"
        if ids is None:
            yield from (StoredCase(*row) for row in self._conn.execute(query))
            return
        ids = list(ids)
        for start in range(0, len(ids), 500):
            chunk = ids[start : start + 500]
            marks = ",".join("?" * len(chunk))
            for row in self._conn.execute(f"{query} WHERE id IN ({marks})", chunk):
                yield StoredCase(*row)

    def count(self) -> int:
        """Number of stored cases."""
        if self._conn is None:
            return 0
        return int(self._conn.execute("SELECT COUNT(*) FROM cases").fetchone()[0])
