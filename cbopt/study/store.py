"""The results store of a study: one SQLite file, written by its runs alone.

``<results>/<study>/store.sqlite`` holds one row per case id in table
``cases`` (id, task, params JSON, status ``done`` | ``failed``, result JSON,
error (one line), traceback, elapsed seconds, worker, finished_at (UTC ISO),
attempts), and the live runs and their claims on cases (`cbopt.study.claims`).
The database runs in WAL mode so ``cbopt study status`` can read it while a
run writes; every finished case is its own transaction, so a killed run loses
at most the cases still in flight. A ``done`` row is never replaced; a
``failed`` one only by a new attempt.

The store is checked whenever it is opened: a file that is not an SQLite
database of this layout (empty, truncated, random bytes, another schema, a
folder in its place) raises `StoreError` saying it is damaged, and is never
written, replaced or recreated. A new store is built under a temporary name
and linked into place, so no reader ever sees a half-made one. Opening for
writing also registers the run, which proves the store writable before any
case is computed.
"""

from __future__ import annotations

import os
import sqlite3
import stat
import uuid
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import quote

from . import claims
from .claims import Owner
from .errors import StudyError

__all__ = [
    "COLUMNS",
    "CaseResult",
    "Store",
    "StoreError",
    "StoredCase",
    "damaged",
    "inspect",
]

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


_HEADER = b"SQLite format 3\x00"
_DAMAGE = ("not a database", "malformed", "no such table", "no such column", "has no column")


class StoreError(StudyError):
    """A study's store is damaged, cannot be written, or stayed locked."""


def damaged(path: Path, why: str) -> StoreError:
    """The error for a store that is not a valid study store."""
    return StoreError(
        f"the store at {path} is damaged ({why}); it was left untouched: move it aside "
        "(or restore a backup) to run the study again"
    )


def _unwritable(path: Path, why: str) -> StoreError:
    return StoreError(
        f"the store at {path} cannot be written ({why}); nothing was run: make it and its "
        "folder writable, or choose another --results folder"
    )


def _translate(path: Path, exc: sqlite3.Error) -> StoreError:
    """A `StoreError` saying what an SQLite error means for the user."""
    text = str(exc) or type(exc).__name__
    low = text.lower()
    if any(s in low for s in _DAMAGE) or type(exc) is sqlite3.DatabaseError:
        return damaged(path, text)
    if "readonly" in low or "read-only" in low or "unable to open" in low:
        return _unwritable(path, text)
    if "locked" in low or "busy" in low:
        return StoreError(
            f"the store at {path} stayed locked by another process ({text}); try again"
        )
    return StoreError(f"the store at {path} failed ({text})")


@contextmanager
def _guard(path: Path) -> Iterator[None]:
    try:
        yield
    except sqlite3.Error as exc:
        raise _translate(path, exc) from None


def inspect(path: Path) -> None:
    """Raise `StoreError` unless `path` is missing or looks like an intact SQLite file.

    Checks what can be checked without SQLite: a regular file, not empty, the
    SQLite header, and (when no write-ahead log holds newer pages) a length of
    at least the page count the header gives.
    """
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return
    except OSError as exc:
        raise damaged(path, exc.strerror or str(exc)) from None
    if stat.S_ISDIR(st.st_mode):
        raise damaged(path, "a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise damaged(path, "not a regular file")
    if st.st_size == 0:
        raise damaged(path, "an empty file")
    try:
        with open(path, "rb") as fh:
            head = fh.read(100)
    except OSError as exc:
        raise StoreError(f"cannot read the store at {path}: {exc.strerror or exc}") from None
    if len(head) < 100 or not head.startswith(_HEADER):
        raise damaged(path, "not an SQLite database")
    page = int.from_bytes(head[16:18], "big")
    page = 65536 if page == 1 else page
    pages = int.from_bytes(head[28:32], "big")
    wal = Path(f"{path}-wal")
    header_valid = head[24:28] == head[92:96]
    if header_valid and not (wal.exists() and wal.stat().st_size) and st.st_size < page * pages:
        raise damaged(path, f"truncated: {st.st_size} of {page * pages} bytes")


def _statements() -> list[str]:
    return [s for s in (_SCHEMA + ";" + claims.SCHEMA).split(";") if s.strip()]


def _check_schema(conn: sqlite3.Connection, path: Path) -> None:
    columns = [row[1] for row in conn.execute("PRAGMA table_info(cases)")]
    if not columns:
        raise damaged(path, "it has no table 'cases'")
    missing = [c for c in COLUMNS if c not in columns]
    if missing:
        more = ", ..." if len(missing) > 3 else ""
        raise damaged(path, f"table 'cases' lacks the columns {', '.join(missing[:3])}{more}")


def _create(path: Path) -> None:
    """Build an empty store beside `path` and link it into place (unless one appeared)."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise _unwritable(path, f"cannot create its folder: {exc.strerror or exc}") from None
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:12]}.new")
    try:
        conn = sqlite3.connect(tmp, isolation_level=None)
        try:
            conn.execute("PRAGMA journal_mode=WAL")
            for statement in _statements():
                conn.execute(statement)
        finally:
            conn.close()
        try:
            os.link(tmp, path)
        except FileExistsError:
            pass  # another run created it first: use that one
        except OSError:  # no hard links on this file system
            if not path.exists():
                os.replace(tmp, path)
    except (OSError, sqlite3.Error) as exc:
        raise _unwritable(path, f"cannot create it: {exc}") from None
    finally:
        for suffix in ("", "-wal", "-shm", "-journal"):
            Path(f"{tmp}{suffix}").unlink(missing_ok=True)


def _open_readonly(path: Path) -> sqlite3.Connection:
    """A read-only connection, its schema checked.

    In a folder this process cannot write, SQLite cannot create the
    shared-memory index of the write-ahead log; with no log pending, the file
    is then read as immutable (exact: no process can be writing it).
    """
    base = f"file:{quote(str(path.absolute()))}?mode=ro"
    wal = Path(f"{path}-wal")
    with _guard(path):
        try:
            return _checked(base, path)
        except sqlite3.OperationalError as exc:
            if not any(s in str(exc).lower() for s in ("readonly", "unable to open")):
                raise
            if wal.exists() and wal.stat().st_size > 0:
                raise StoreError(
                    f"cannot read the store at {path} ({exc}): its write-ahead log holds "
                    "recent results and its folder is not writable; make the folder writable"
                ) from None
        return _checked(base + "&immutable=1", path)


def _checked(uri: str, path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(uri, uri=True, timeout=30, isolation_level=None)
    try:
        _check_schema(conn, path)
    except BaseException:
        conn.close()
        raise
    return conn


class Store:
    """A study's SQLite store (use as a context manager).

    Parameters
    ----------
    path : path-like
        The database file; created (with its folder) unless `readonly`.
    readonly : bool
        Open for reading only; a missing file reads as empty.

    Raises
    ------
    StoreError
        The file is damaged (see `inspect`), or, for writing, cannot be
        written: opening for writing registers this run in the store
        (`cbopt.study.claims`), which is a real write.

    Attributes
    ----------
    owner : Owner or None
        This run (None when read-only); it leaves the store on `close`.
    snapshot : dict
        For writing: `stored` as it was when the store was opened (reading every
        row first is what proves the table intact before anything is written).
    """

    def __init__(self, path: str | Path, readonly: bool = False) -> None:
        self.path = Path(path)
        self.readonly = readonly
        self.owner: Owner | None = None
        self.snapshot: dict[str, tuple[str, int]] = {}
        self._conn: sqlite3.Connection | None = None
        inspect(self.path)
        if readonly:
            if self.path.exists():
                self._conn = _open_readonly(self.path)
            return
        if not self.path.exists():
            _create(self.path)
            inspect(self.path)
        with _guard(self.path):
            self._conn = sqlite3.connect(self.path, timeout=30, isolation_level=None)
        try:
            with _guard(self.path):
                _check_schema(self._conn, self.path)
                self._open_for_writing()
        except BaseException:
            self._conn.close()
            self._conn = None
            raise

    def _open_for_writing(self) -> None:
        conn = self._conn
        # read every row before the first write: a damaged table fails here, untouched
        self.snapshot = self.stored()
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute("PRAGMA synchronous=NORMAL")
        owner = Owner.this_process()
        with self._write():
            for statement in _statements():
                conn.execute(statement)
            claims.join(conn, owner)
        self.owner = owner

    @contextmanager
    def _write(self) -> Iterator[sqlite3.Connection]:
        """One ``BEGIN IMMEDIATE`` transaction (SQLite errors become `StoreError`)."""
        if self._conn is None or self.readonly:
            raise RuntimeError("the store is not open for writing")
        conn = self._conn
        with _guard(self.path):
            conn.execute("BEGIN IMMEDIATE")
            try:
                yield conn
            except BaseException:
                conn.execute("ROLLBACK")
                raise
            conn.execute("COMMIT")

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Drop this run's claims and registration, and close."""
        if self._conn is None:
            return
        try:
            if self.owner is not None:
                with self._write() as conn:
                    claims.leave(conn, self.owner)
        except StoreError:
            pass  # its claims are reaped once this process is gone
        finally:
            self._conn.close()
            self._conn = None

    def statuses(self) -> dict[str, str]:
        """Case id -> ``done`` or ``failed`` for every stored case."""
        return {cid: status for cid, (status, _) in self.stored().items()}

    def stored(self) -> dict[str, tuple[str, int]]:
        """Case id -> (status, attempts) for every stored case."""
        if self._conn is None:
            return {}
        with _guard(self.path):
            query = "SELECT id, status, attempts FROM cases"
            return {cid: (status, n) for cid, status, n in self._conn.execute(query)}

    def claim(self, wanted: Mapping[str, int | None]) -> tuple[list[str], list[str]]:
        """Claim the free cases of `wanted` for this run (see `claims.claim`)."""
        if not wanted:
            return [], []
        with self._write() as conn:
            return claims.claim(conn, wanted, self.owner)

    @contextmanager
    def exclusive(self) -> Iterator[None]:
        """Hold the store's write lock (other runs wait), e.g. to update the manifest."""
        with self._write():
            yield

    def record(self, result: CaseResult, task: str, params_json: str) -> None:
        """Store one finished case and drop this run's claim on it (one transaction).

        A done row is kept as it is.
        """
        r = result
        values = (r.id, task, params_json, r.status, r.result, r.error, r.traceback)
        values += (r.elapsed, r.worker, r.finished_at)
        with self._write() as conn:
            conn.execute(_UPSERT, values)
            if self.owner is not None:
                conn.execute(
                    "DELETE FROM claims WHERE id = ? AND owner = ?", (r.id, self.owner.token)
                )

    def record_many(self, results: Iterable[tuple[CaseResult, str, str]]) -> None:
        """Store finished cases ``(result, task, params_json)`` in one transaction.

        As `record` for each, all or none: a run killed while it writes loses
        the whole batch (its cases are run again), never half of it.
        """
        rows = [
            (r.id, task, params, r.status, r.result, r.error, r.traceback, *_timing(r))
            for r, task, params in results
        ]
        with self._write() as conn:
            conn.executemany(_UPSERT, rows)
            if self.owner is not None:
                token = self.owner.token
                conn.executemany(
                    "DELETE FROM claims WHERE id = ? AND owner = ?", [(r[0], token) for r in rows]
                )

    def rows(self, ids: Iterable[str] | None = None) -> Iterator[StoredCase]:
        """Stored rows (all, or those of `ids` that exist)."""
        if self._conn is None:
            return
        query = f"SELECT {', '.join(COLUMNS)} FROM cases"
        with _guard(self.path):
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
        with _guard(self.path):
            return int(self._conn.execute("SELECT COUNT(*) FROM cases").fetchone()[0])


def _timing(r: CaseResult) -> tuple:
    """The last columns of a stored case: elapsed seconds, worker, finish time."""
    return (r.elapsed, r.worker, r.finished_at)
