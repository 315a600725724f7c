"""Runs of one study at the same time share its cases through claims in the store.

Every `cbopt study run` registers itself in the store's table ``runs``
(a random token, host, pid, start and a heartbeat time refreshed every
`HEARTBEAT` seconds by a thread) and claims a chunk of cases in table
``claims`` (case id, owner token) in one ``BEGIN IMMEDIATE`` transaction just
before it submits the chunk. A case that is stored, or claimed by a live run,
is never claimed again, so two runs of one study split the cases between them
and no case is computed twice. A finished case is stored and its claim dropped
in one transaction.

A run that died without cleaning up (SIGKILL, power loss) leaves claims
behind. They are reclaimed by the next run that looks: a run on this host is
*stale* when its process no longer exists, is a zombie, or (Linux) is not the
process that registered (its pid was reused: another start time); a run on
another host sharing
the store, or on this host where process start times are unknown, when its
heartbeat is older than `STALE_AFTER` seconds.
"""

from __future__ import annotations

import os
import socket
import sqlite3
import sys
import threading
import time
import uuid
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

__all__ = [
    "HEARTBEAT",
    "SCHEMA",
    "STALE_AFTER",
    "Heartbeat",
    "Owner",
    "birth",
    "claim",
    "join",
    "leave",
    "pid_alive",
    "reap",
]

HEARTBEAT = 5.0
"""Seconds between a run's heartbeats."""
STALE_AFTER = 60.0
"""A run whose heartbeat is older than this (seconds) is taken for dead."""

SCHEMA = """
CREATE TABLE IF NOT EXISTS runs (
    owner TEXT PRIMARY KEY,
    host TEXT NOT NULL,
    pid INTEGER NOT NULL,
    birth INTEGER,
    started REAL NOT NULL,
    heartbeat REAL NOT NULL
);
CREATE TABLE IF NOT EXISTS claims (
    id TEXT PRIMARY KEY,
    owner TEXT NOT NULL
);
"""


@dataclass(frozen=True)
class Owner:
    """One run of a study: a random token, its host and process id."""

    token: str
    host: str
    pid: int

    @classmethod
    def this_process(cls) -> Owner:
        """A fresh owner for a run in this process."""
        return cls(uuid.uuid4().hex, socket.gethostname(), os.getpid())


def pid_alive(pid: int) -> bool:
    """Whether process `pid` of this host exists and is not a zombie."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    except OSError:
        return False
    if sys.platform.startswith("linux"):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
        except OSError:
            return False
        return stat.rpartition(")")[2].split()[:1] != ["Z"]
    return True


def birth(pid: int) -> int | None:
    """Start time of process `pid` in clock ticks since boot (Linux), else None.

    With the pid it names one process for good: a reused pid has another birth.
    """
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def _stale(host: str, pid: int, born: int | None, heartbeat: float, now: float) -> bool:
    if host == socket.gethostname():
        if not pid_alive(pid):
            return True
        if born is not None:
            return birth(pid) != born
    return now - heartbeat > STALE_AFTER


def reap(conn: sqlite3.Connection) -> int:
    """Drop stale runs and their claims (inside a write transaction); how many runs."""
    now = time.time()
    rows = conn.execute("SELECT owner, host, pid, birth, heartbeat FROM runs").fetchall()
    dead = [row[0] for row in rows if _stale(*row[1:], now)]
    for owner in dead:
        conn.execute("DELETE FROM claims WHERE owner = ?", (owner,))
        conn.execute("DELETE FROM runs WHERE owner = ?", (owner,))
    orphans = "DELETE FROM claims WHERE owner NOT IN (SELECT owner FROM runs)"
    conn.execute(orphans)
    return len(dead)


def join(conn: sqlite3.Connection, owner: Owner) -> None:
    """Register `owner` as a live run (inside a write transaction)."""
    now = time.time()
    conn.execute(
        "INSERT OR REPLACE INTO runs (owner, host, pid, birth, started, heartbeat) "
        "VALUES (?, ?, ?, ?, ?, ?)",
        (owner.token, owner.host, owner.pid, birth(owner.pid), now, now),
    )


def leave(conn: sqlite3.Connection, owner: Owner) -> None:
    """Drop `owner`'s claims and registration (inside a write transaction)."""
    conn.execute("DELETE FROM claims WHERE owner = ?", (owner.token,))
    conn.execute("DELETE FROM runs WHERE owner = ?", (owner.token,))


def claim(
    conn: sqlite3.Connection, wanted: Mapping[str, int | None], owner: Owner
) -> tuple[list[str], list[str]]:
    """Claim the cases of `wanted` that are free (inside a write transaction).

    `wanted` maps a case id to None (to run it, it must not be stored) or to the
    number of attempts of its stored failure (to retry it, it must still be a
    failure with that many attempts: nobody retried it meanwhile).

    Returns
    -------
    claimed : list of str
        Ids now claimed by `owner` (including those it held already).
    held : list of str
        Ids still to do but claimed by another live run.
    """
    reap(conn)
    ids = list(wanted)
    stored: dict[str, tuple[str, int]] = {}
    holders: dict[str, str] = {}
    for start in range(0, len(ids), 500):
        chunk = ids[start : start + 500]
        marks = ",".join("?" * len(chunk))
        query = f"SELECT id, status, attempts FROM cases WHERE id IN ({marks})"
        stored.update((cid, (s, n)) for cid, s, n in conn.execute(query, chunk))
        query = f"SELECT id, owner FROM claims WHERE id IN ({marks})"
        holders.update(conn.execute(query, chunk))
    claimed, held = [], []
    for cid, attempts in wanted.items():
        row = stored.get(cid)
        if row is not None and (attempts is None or row != ("failed", attempts)):
            continue  # finished (by another run) since this run planned it
        holder = holders.get(cid)
        if holder is None or holder == owner.token:
            claimed.append(cid)
        else:
            held.append(cid)
    conn.executemany(
        "INSERT OR REPLACE INTO claims (id, owner) VALUES (?, ?)",
        [(cid, owner.token) for cid in claimed],
    )
    return claimed, held


class Heartbeat:
    """A daemon thread refreshing `owner`'s heartbeat in the store at `path`."""

    def __init__(self, path: Path, owner: Owner, period: float = HEARTBEAT) -> None:
        self._path, self._owner, self._period = path, owner, period
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._beat, name="cbopt-heartbeat", daemon=True)

    def __enter__(self) -> Heartbeat:
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join(timeout=30)

    def _beat(self) -> None:
        o = self._owner
        while not self._stop.wait(self._period):
            try:
                conn = sqlite3.connect(self._path, timeout=30, isolation_level=None)
                try:
                    conn.execute(
                        "INSERT INTO runs (owner, host, pid, birth, started, heartbeat) "
                        "VALUES (?, ?, ?, ?, ?, ?) "
                        "ON CONFLICT (owner) DO UPDATE SET heartbeat = excluded.heartbeat",
                        (o.token, o.host, o.pid, birth(o.pid), time.time(), time.time()),
                    )
                finally:
                    conn.close()
            except sqlite3.Error:
                continue  # a busy or vanished store: the runner itself reports that
