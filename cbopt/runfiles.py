"""Runs to and from files: explicit initial states in, whole trajectories out.

Initial states (`read_initial_state`) are full states, one row per agent: position
``x``, ``y`` (world frame) and heading ``phi`` (radians, any real; the model only
uses its sine and cosine). Three formats, chosen by the suffix:

- ``.csv``: a header ``agent,x,y,phi`` and one row per agent, labels as in the graph;
- ``.json``: ``{"label": [x, y, phi], ...}``;
- ``.npy``: an ``(n, 3)`` float array in graph order (`PursuitGraph.labels`).

Every agent exactly once, finite values, and no arc starting shorter than the
collision distance; otherwise a `ParameterError` names the agent.

Trajectories (`run_table`, `save_run`) are written as one table over every agent
that takes part in a run (with events, agents join and leave: their rows are NaN
while absent). ``phi`` is the heading as integrated, **unwrapped** (continuous in
time, so it grows by 2 pi per turn); ``heading`` beside it is the same angle wrapped
to (-pi, pi]. ``kappa``, ``theta`` (radians, wrapped) and ``rho`` are the shape
variables of each agent's arc to its current target (paper eqs. 2-3).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ._results import freeze_arrays
from .angles import wrap
from .errors import GraphError, OutputError, ParameterError
from .graph import Label, PursuitGraph

__all__ = [
    "COLUMNS",
    "INITIAL_SUFFIXES",
    "SAVE_SUFFIXES",
    "RunTable",
    "event_line",
    "event_records",
    "long_columns",
    "parquet_available",
    "read_initial_state",
    "run_table",
    "save_run",
]

INITIAL_SUFFIXES = (".csv", ".json", ".npy")
SAVE_SUFFIXES = (".npz", ".csv", ".parquet")
COLUMNS = ("t", "agent", "x", "y", "phi", "heading", "kappa", "theta", "rho")
"""Columns of the long (``.csv``, ``.parquet``) trajectory tables, in order."""


# ------------------------------------------------------------------ initial states
def read_initial_state(path: Path | str, graph: PursuitGraph, min_distance: float = 0.0):
    """A full initial state ``(n, 3)`` in graph order from a file.

    Parameters
    ----------
    path : path-like
        A ``.csv``, ``.json`` or ``.npy`` file (module docstring).
    graph : PursuitGraph
        The graph whose agents the file gives.
    min_distance : float
        Every arc must start longer than this (the collision distance; 0: only
        coincident endpoints are refused).

    Returns
    -------
    ndarray, shape (n, 3)

    Raises
    ------
    ParameterError
        On a missing, unknown or repeated agent, a malformed row, non-finite
        values, or an arc starting at or below `min_distance`.

    Examples
    --------
    >>> import json, tempfile, pathlib
    >>> g = PursuitGraph.from_string("1>2,2>1")
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "x0.json"
    >>> _ = f.write_text(json.dumps({"2": [1, 0, 0], "1": [0, 0, 1.5]}))
    >>> read_initial_state(f, g).tolist()
    [[0.0, 0.0, 1.5], [1.0, 0.0, 0.0]]
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in INITIAL_SUFFIXES:
        raise ParameterError(
            f"--initial {path}: cannot read a {suffix or 'suffix-less'} file; use "
            f"{', '.join(INITIAL_SUFFIXES)}"
        )
    if not path.is_file():
        raise ParameterError(f"--initial {path}: no such file")
    if suffix == ".npy":
        x0 = _from_npy(path, graph)
    else:
        rows = _csv_rows(path) if suffix == ".csv" else _json_rows(path)
        x0 = _from_rows(rows, graph, path)
    _check_state(x0, graph, min_distance, path)
    return x0


def _csv_rows(path: Path) -> list[tuple[str, list[str]]]:
    with path.open(newline="", encoding="utf-8") as fh:
        reader = csv.reader(row for row in fh if row.strip() and not row.startswith("#"))
        header = [h.strip().lower() for h in next(reader, [])]
        if header[:4] != ["agent", "x", "y", "phi"]:
            raise ParameterError(
                f"--initial {path}: the first line must be the header agent,x,y,phi "
                f"(got {','.join(header) or 'nothing'})"
            )
        return [(row[0].strip(), row[1:]) for row in reader if row]


def _json_rows(path: Path) -> list[tuple[str, list]]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ParameterError(f"--initial {path}: not JSON ({exc})") from None
    if not isinstance(data, dict):
        raise ParameterError(f'--initial {path}: give an object {{"label": [x, y, phi], ...}}')
    return [(str(k), v if isinstance(v, list) else [v]) for k, v in data.items()]


def _from_rows(rows, graph: PursuitGraph, path: Path) -> np.ndarray:
    x0 = np.full((graph.n, 3), np.nan)
    seen: set[int] = set()
    for key, values in rows:
        try:
            i = graph.index(key)
        except GraphError:
            raise ParameterError(
                f"--initial {path}: agent {key!r} is not in the graph (agents "
                f"{', '.join(map(str, graph.labels[:10]))}{', ...' if graph.n > 10 else ''})"
            ) from None
        if i in seen:
            raise ParameterError(f"--initial {path}: agent {key} is given twice")
        if len(values) < 3:
            raise ParameterError(f"--initial {path}: agent {key} needs x, y and phi")
        try:
            x0[i] = [float(v) for v in values[:3]]
        except (TypeError, ValueError):
            raise ParameterError(
                f"--initial {path}: agent {key} has a value that is not a number: {values[:3]}"
            ) from None
        seen.add(i)
    missing = [graph.label(i) for i in range(graph.n) if i not in seen]
    if missing:
        shown = ", ".join(map(str, missing[:10])) + (", ..." if len(missing) > 10 else "")
        raise ParameterError(f"--initial {path}: agent {shown} missing: give every agent once")
    return x0


def _from_npy(path: Path, graph: PursuitGraph) -> np.ndarray:
    try:
        x0 = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise ParameterError(f"--initial {path}: not a numeric .npy array ({exc})") from None
    if x0.shape != (graph.n, 3) or not np.issubdtype(x0.dtype, np.number):
        raise ParameterError(
            f"--initial {path}: needs a numeric ({graph.n}, 3) array (x, y, phi per agent in "
            f"graph order), got shape {x0.shape}"
        )
    return np.asarray(x0, dtype=float)


def _check_state(x0: np.ndarray, graph: PursuitGraph, min_distance: float, path: Path) -> None:
    bad = np.flatnonzero(~np.all(np.isfinite(x0), axis=1))
    if bad.size:
        raise ParameterError(
            f"--initial {path}: agent {graph.label(int(bad[0]))} has a non-finite value "
            f"{x0[bad[0]].tolist()}"
        )
    targets = np.asarray(graph.targets)
    dist = np.hypot(*(x0[targets, :2] - x0[:, :2]).T)
    short = np.flatnonzero(dist <= min_distance)
    if short.size:
        i = int(short[0])
        what = "starts on" if dist[i] == 0 else f"starts {dist[i]:.3g} from"
        raise ParameterError(
            f"--initial {path}: agent {graph.label(i)} {what} its target "
            f"{graph.label(int(targets[i]))} (at most the collision distance "
            f"{min_distance:g}); move them apart"
        )


# ------------------------------------------------------------------ trajectories out
@dataclass(frozen=True)
class RunTable:
    """A whole run over every agent that takes part (read-only arrays).

    Attributes
    ----------
    t : ndarray (K,)
        Sample times (real time), strictly increasing. At an event time the row
        holds the values just before the event, and a joining agent's joining pose.
    labels : tuple of Label
        Every agent of the run, in order of appearance.
    states : ndarray (K, n, 3)
        ``x``, ``y``, ``phi`` (heading, radians, unwrapped); NaN while absent.
    kappa, theta, rho : ndarray (K, n)
        Shape variables of each agent's arc to its target then (NaN while absent).
    """

    t: np.ndarray
    labels: tuple[Label, ...]
    states: np.ndarray
    kappa: np.ndarray
    theta: np.ndarray
    rho: np.ndarray

    def __post_init__(self) -> None:
        freeze_arrays(self, "t", "states", "kappa", "theta", "rho")

    @property
    def heading(self) -> np.ndarray:
        """``phi`` wrapped to (-pi, pi], shape (K, n)."""
        return wrap(self.states[:, :, 2])


def run_table(segments) -> RunTable:
    """The `RunTable` of consecutive `Trajectory` segments (a `ScheduledRun`'s).

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system, manifold_state, simulate
    >>> s = cb_system("1>2,2>1", [1.0, 2.0])
    >>> tab = run_table([simulate(s, manifold_state(s), np.linspace(0, 1, 11))])
    >>> tab.states.shape, tab.labels
    ((11, 2, 3), (1, 2))
    """
    labels: list[Label] = []
    for seg in segments:
        labels.extend(lab for lab in seg.graph.labels if lab not in labels)
    column = {lab: j for j, lab in enumerate(labels)}
    times, parts = [], []
    for seg in segments:
        block = np.full((4, len(seg.time), len(labels), 3), np.nan)
        cols = [column[lab] for lab in seg.graph.labels]
        block[0][:, cols] = seg.states
        for q, name in enumerate(("kappa", "theta", "rho")):
            block[1 + q][:, cols, 0] = getattr(seg, name)
        if times and math.isclose(times[-1][-1], seg.time[0]):  # an event's two samples
            last = parts[-1][:, -1]
            joined = np.isnan(last[0, :, 0]) & ~np.isnan(block[0, 0, :, 0])
            last[:, joined] = block[:, 0, joined]
            block = block[:, 1:]
        times.append(seg.time[len(seg.time) - block.shape[1] :])
        parts.append(block)
    whole = np.concatenate(parts, axis=1)
    return RunTable(
        t=np.concatenate(times),
        labels=tuple(labels),
        states=whole[0],
        kappa=whole[1, :, :, 0],
        theta=whole[2, :, :, 0],
        rho=whole[3, :, :, 0],
    )


def save_run(table: RunTable, path: Path | str, parameters: dict | None = None) -> Path:
    """Write a `RunTable` to ``.npz``, ``.csv`` or ``.parquet`` (by the suffix).

    ``.npz`` holds arrays ``t`` (K,), ``states`` (K, n, 3), ``labels`` (n, str),
    ``kappa``, ``theta``, ``rho``, ``heading`` (K, n), and ``parameters`` (a JSON
    string, e.g. graph, alpha and mu per label, integrator). ``.csv`` and
    ``.parquet`` are long tables with the columns `COLUMNS`, one row per sample and
    agent present (parquet keeps `parameters` in its schema metadata under
    ``"cbopt"``). ``phi`` is unwrapped, ``heading`` wrapped (module docstring).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from cbopt import cb_system, manifold_state, simulate
    >>> s = cb_system("1>2,2>1", [1.0, 2.0])
    >>> tab = run_table([simulate(s, manifold_state(s), np.linspace(0, 1, 11))])
    >>> f = save_run(tab, pathlib.Path(tempfile.mkdtemp()) / "run.npz")
    >>> np.load(f)["states"].shape
    (11, 2, 3)
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SAVE_SUFFIXES:
        raise OutputError(f"--save {path}: use a name ending in {', '.join(SAVE_SUFFIXES)}")
    meta = json.dumps(parameters or {}, default=str)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".npz":
        with path.open("wb") as fh:
            np.savez_compressed(
                fh,
                t=table.t,
                states=table.states,
                labels=np.array([str(lab) for lab in table.labels]),
                kappa=table.kappa,
                theta=table.theta,
                rho=table.rho,
                heading=table.heading,
                parameters=np.array(meta),
            )
        return path
    columns = long_columns(table)
    if suffix == ".csv":
        _write_csv(columns, path)
    else:
        _write_parquet(columns, path, meta)
    return path


def long_columns(table: RunTable) -> dict[str, np.ndarray]:
    """The long table: `COLUMNS` -> one array each (rows: samples x agents present).

    Rows are ordered by time, then agent (order of `RunTable.labels`); an agent's
    rows are left out while it is absent. ``agent`` holds the labels as text.
    """
    k, n = table.t.size, len(table.labels)
    present = np.all(np.isfinite(table.states[:, :, :2]), axis=2).reshape(-1)
    cols = {
        "t": np.repeat(table.t, n),
        "agent": np.tile(np.array([str(lab) for lab in table.labels]), k),
        "x": table.states[:, :, 0].reshape(-1),
        "y": table.states[:, :, 1].reshape(-1),
        "phi": table.states[:, :, 2].reshape(-1),
        "heading": table.heading.reshape(-1),
        "kappa": table.kappa.reshape(-1),
        "theta": table.theta.reshape(-1),
        "rho": table.rho.reshape(-1),
    }
    return {name: cols[name][present] for name in COLUMNS}


def _write_csv(columns: dict[str, np.ndarray], path: Path) -> None:
    rows = len(columns["t"])
    with path.open("w", newline="", encoding="utf-8") as fh:
        fh.write(",".join(COLUMNS) + "\n")
        numbers = [c for c in COLUMNS if c != "agent"]
        values = np.column_stack([columns[c] for c in numbers]).tolist()
        agents = columns["agent"].tolist()
        for r in range(rows):
            row = values[r]
            fh.write(f"{row[0]!r},{agents[r]},{','.join(map(repr, row[1:]))}\n")


def parquet_available() -> bool:
    """Whether pyarrow can be imported (``.parquet`` output needs it)."""
    try:
        import pyarrow  # noqa: F401
    except ImportError:
        return False
    return True


def _write_parquet(columns: dict[str, np.ndarray], path: Path, meta: str) -> None:
    if not parquet_available():
        raise OutputError(
            f"--save {path}: writing .parquet needs pyarrow (pip install pyarrow, or the "
            "'dev' extra); or save .npz or .csv"
        )
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table({c: columns[c] for c in COLUMNS})
    table = table.replace_schema_metadata({"cbopt": meta})
    pq.write_table(table, path)


# ------------------------------------------------------------------ events
def event_records(run) -> list[dict]:
    """The events a `ScheduledRun` applied as JSON-ready objects, graphs around each.

    Each is ``{"time", "kind", "agent", ..., "graph_before", "graph_after"}`` with
    ``kind`` one of ``join``, ``lose``, ``leave`` (the ``--event`` words); a join
    adds ``target``, ``alpha`` (rad), ``mu``, ``pose`` and ``distance``, a loss
    ``retarget``. The graphs are ``"i>j"`` text just before and after the event.

    Examples
    --------
    >>> import numpy as np
    >>> from cbopt import cb_system, manifold_state
    >>> from cbopt.schedule import Loss, simulate_schedule
    >>> s = cb_system("1>2,2>1,3>1", [np.pi / 3, 2 * np.pi / 3, 0.4])
    >>> run = simulate_schedule(s, manifold_state(s), np.linspace(0, 2, 21), [Loss(1.0, 3)])
    >>> [(e["kind"], e["agent"], e["graph_before"], e["graph_after"]) for e in event_records(run)]
    [('lose', 3, '1>2,2>1,3>1', '1>2,2>1')]
    """
    from .schedule import Join

    system = run.segments[0].system
    out = []
    for e in run.events:
        before = system.graph.to_string()
        if isinstance(e, Join):
            system = system.with_agent(e.agent, e.target, e.alpha, e.mu)
            fields = {"target": e.target, "alpha": e.alpha, "mu": e.mu}
            fields |= {"pose": None if e.pose is None else list(e.pose), "distance": e.distance}
            kind = "join"
        else:
            system = system.without_agent(e.agent, retarget=e.retarget)
            fields, kind = {"retarget": e.retarget}, "lose" if e.reason == "lost" else "leave"
        record = {"time": e.time, "kind": kind, "agent": e.agent, **fields}
        out.append(record | {"graph_before": before, "graph_after": system.graph.to_string()})
    return out


def event_line(record: dict) -> str:
    """One line of the text timeline for an `event_records` entry."""
    what = {
        "join": f"agent {record['agent']} joins pursuing {record.get('target')} "
        f"(alpha {record.get('alpha', 0.0):.6g} rad)",
        "lose": f"agent {record['agent']} is lost (retarget={record.get('retarget')})",
        "leave": f"agent {record['agent']} leaves (retarget={record.get('retarget')})",
    }[record["kind"]]
    graphs = f"{record['graph_before']} -> {record['graph_after']}"
    return f"t = {record['time']:g}: {what}; graph {graphs}"
