"""GIF animations of CB pursuit runs (part of `cbopt.plotting`).

`animate_trajectory` writes an animated GIF with matplotlib's PillowWriter, using the
same per-agent colours and line styles as the static figures in
`cbopt.plotting.trajectories` (see its Conventions), which also re-exports it. The
private helpers here interpolate frame states, fix square axes limits, format the
clock and shorten the pursuit lines.
"""

from __future__ import annotations

import math
import pathlib
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from ._style import (
    _DASHES,
    _PURSUIT_GREY,
    MANY_AGENTS,
    _agent_colors,
    _check_trajectory,
    _collision_point,
    _span,
    _target_path,
    _window,
)

if TYPE_CHECKING:
    from ..simulate import Trajectory


# ------------------------------------------------------------------ animation
def _frame_states(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """States (F, n, 3) linearly interpolated at `times` (headings are unwrapped)."""
    flat = traj.states.reshape(traj.time.size, -1)
    cols = [np.interp(times, traj.time, flat[:, c]) for c in range(flat.shape[1])]
    return np.stack(cols, axis=1).reshape(times.size, traj.graph.n, 3)


def _square_limits(xy: np.ndarray, margin: float = 0.1) -> tuple[tuple, tuple]:
    """Equal x and y ranges around all points, with a relative margin."""
    pts = xy.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * _span(pts) * (1.0 + 2.0 * margin)
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)


def _time_format(times: np.ndarray) -> str:
    """Format giving distinct text to consecutive frame times."""
    step = float(np.min(np.diff(times))) if times.size > 1 else 1.0
    decimals = max(0, math.ceil(-math.log10(step))) if step > 0 else 3
    return f"t = {{:.{min(decimals, 9)}f}}"


def _pursuit_segments(pos: np.ndarray, targets: np.ndarray, gap: float) -> np.ndarray:
    """Segments (n, 2, 2) from each agent toward its target, shortened by `gap` at both ends."""
    d = pos[targets] - pos
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    unit = np.divide(d, dist, out=np.zeros_like(d), where=dist > 0)
    cut = np.minimum(gap, 0.45 * dist)
    return np.stack([pos + cut * unit, pos[targets] - cut * unit], axis=1)


def _heading_artists(ax, state: np.ndarray, labels, colors, span: float):
    """Heading arrows and agent labels at `state` (n, 3), for small formations."""
    quiver = ax.quiver(
        *state[:, :2].T,
        np.cos(state[:, 2]),
        np.sin(state[:, 2]),
        color=colors,
        angles="xy",
        scale_units="xy",
        scale=1.0 / (0.06 * span),
        width=0.006,
        zorder=5,
    )
    texts = [
        ax.annotate(str(lab), xy=(0, 0), xytext=(6, 6), textcoords="offset points")
        for lab in labels
    ]
    return quiver, texts


def animate_trajectory(
    traj: Trajectory,
    path: str | pathlib.Path,
    *,
    frames: int = 120,
    fps: int = 20,
    tail: float | None = None,
) -> pathlib.Path:
    """Write an animated GIF of a run (matplotlib's PillowWriter, no ffmpeg needed).

    Frames are evenly spaced in time over the whole run (states linearly interpolated
    between samples). Each shows the paths so far, the agents with heading arrows and
    labels, and grey pursuit lines; the axes limits are fixed from the whole run.

    Parameters
    ----------
    traj : Trajectory
        A run from `cbopt.simulate`.
    path : str or pathlib.Path
        Output file ending in ``.gif`` (added when there is no suffix).
    frames : int
        Number of frames (>= 1).
    fps : int
        Frames per second (> 0).
    tail : float, optional
        Show only the last `tail` time units of each path.

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> animate_trajectory(traj, tmp / "run.gif", frames=60)  # doctest: +SKIP
    """
    _check_trajectory(traj)
    if int(frames) != frames or frames < 1:
        raise ValueError(f"frames must be a positive integer, got {frames}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0, got {fps}")
    if tail is not None:
        _window(traj.time, tail)  # validates tail
    out = _target_path(path, ".gif", (".gif",))
    g = traj.graph
    n, many = g.n, g.n > MANY_AGENTS
    times = np.linspace(traj.time[0], traj.time[-1], int(frames))
    at = _frame_states(traj, times)
    xlim, ylim = _square_limits(traj.positions)
    span = xlim[1] - xlim[0]
    colors = _agent_colors(n)
    targets = np.asarray(g.targets)
    fmt = _time_format(times)
    hit = _collision_point(traj)

    fig = Figure(figsize=(5.0, 5.0), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.12, 0.1, 0.84, 0.82))
    ax.set(xlim=xlim, ylim=ylim, xlabel="x", ylabel="y")
    ax.set_aspect("equal", adjustable="box")
    lw = 0.5 if many else 1.5
    paths = [
        ax.plot([], [], color=colors[i], lw=lw, ls=_DASHES if g.tier[i] else "-")[0]
        for i in range(n)
    ]
    pursuit = LineCollection([], colors=_PURSUIT_GREY, linewidths=0.8, zorder=1)
    ax.add_collection(pursuit, autolim=False)
    dots = ax.scatter(*at[0, :, :2].T, s=6 if many else 30, c=colors, edgecolors="k", zorder=4)
    quiver, labels = (None, []) if many else _heading_artists(ax, at[0], g.labels, colors, span)
    marker = ax.plot([], [], ls="", marker="x", ms=10, mew=2.5, color="red", zorder=6)[0]
    clock = ax.set_title("", fontsize="medium")

    def update(f: int) -> list:
        t, state = times[f], at[f]
        k = int(np.searchsorted(traj.time, t, side="right"))
        k0 = 0 if tail is None else int(np.searchsorted(traj.time, t - tail, side="left"))
        k0 = min(k0, k)
        for i, line in enumerate(paths):
            xs = np.append(traj.positions[k0:k, i, 0], state[i, 0])
            ys = np.append(traj.positions[k0:k, i, 1], state[i, 1])
            line.set_data(xs, ys)
        dots.set_offsets(state[:, :2])
        if quiver is not None:
            quiver.set_offsets(state[:, :2])
            quiver.set_UVC(np.cos(state[:, 2]), np.sin(state[:, 2]))
            pursuit.set_segments(_pursuit_segments(state[:, :2], targets, 0.025 * span))
            for text, p in zip(labels, state[:, :2], strict=True):
                text.xy = tuple(p)
        done = hit is not None and f == len(times) - 1
        marker.set_data(*([[hit[0]], [hit[1]]] if done else [[], []]))
        clock.set_text(fmt.format(t) + ("  (collision)" if done else ""))
        return [*paths, dots, pursuit, marker, clock, *labels]

    anim = FuncAnimation(fig, update, frames=len(times), blit=False, repeat=False)
    anim.save(out, writer=PillowWriter(fps=fps), dpi=80)
    return out
