"""The 0.6.0 GIF writer: only the baseline of the ``latency_*`` rows of `cbopt.bench`.

cbopt 0.6.0 wrote GIFs with matplotlib's `FuncAnimation` and `PillowWriter`: every
frame re-draws the whole figure (ticks, labels and all), twice (once by the
animation, once when the frame is grabbed), and Pillow picks a palette per frame.
`animate_trajectory_060` is that code, kept only so `cbopt.bench.latency` can time
it against `cbopt.plotting.animate_trajectory`; `main` runs the command line with
it. Nothing else uses it. It lives here because only `cbopt.plotting` imports
matplotlib.
"""

from __future__ import annotations

import numpy as np
from matplotlib.animation import FuncAnimation, PillowWriter
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure

from ._style import (
    DASHES,
    MANY_AGENTS,
    PURSUIT_GREY,
    agent_colors,
    collision_point,
    frame_states,
    pursuit_segments,
    square_limits,
    target_path,
    time_format,
)


def animate_trajectory_060(traj, path, *, frames=120, fps=20, tail=None, progress=None):
    """cbopt 0.6.0's `animate_trajectory` (`progress` is accepted and ignored)."""
    out = target_path(path, ".gif", (".gif",))
    g = traj.graph
    n, many = g.n, g.n > MANY_AGENTS
    times = np.linspace(traj.time[0], traj.time[-1], int(frames))
    at = frame_states(traj, times)
    xlim, ylim = square_limits(traj.positions)
    span = xlim[1] - xlim[0]
    colors = agent_colors(n)
    targets = np.asarray(g.targets)
    fmt = time_format(times)
    hit = collision_point(traj)
    fig = Figure(figsize=(5.0, 5.0), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.12, 0.1, 0.84, 0.82))
    ax.set(xlim=xlim, ylim=ylim, xlabel="x", ylabel="y")
    ax.set_aspect("equal", adjustable="box")
    lw = 0.5 if many else 1.5
    paths = [
        ax.plot([], [], color=colors[i], lw=lw, ls=DASHES if g.tier[i] else "-")[0]
        for i in range(n)
    ]
    pursuit = LineCollection([], colors=PURSUIT_GREY, linewidths=0.8, zorder=1)
    ax.add_collection(pursuit, autolim=False)
    dots = ax.scatter(*at[0, :, :2].T, s=6 if many else 30, c=colors, edgecolors="k", zorder=4)
    quiver, labels = None, []
    if not many:
        quiver = ax.quiver(
            *at[0, :, :2].T,
            np.cos(at[0, :, 2]),
            np.sin(at[0, :, 2]),
            color=colors,
            angles="xy",
            scale_units="xy",
            scale=1.0 / (0.06 * span),
            width=0.006,
            zorder=5,
        )
        labels = [
            ax.annotate(str(lab), xy=(0, 0), xytext=(6, 6), textcoords="offset points")
            for lab in g.labels
        ]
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
            pursuit.set_segments(pursuit_segments(state[:, :2], targets, 0.025 * span))
            for text, p in zip(labels, state[:, :2], strict=True):
                text.xy = tuple(p)
        done = hit is not None and f == len(times) - 1
        marker.set_data(*([[hit[0]], [hit[1]]] if done else [[], []]))
        clock.set_text(fmt.format(t) + ("  (collision)" if done else ""))
        return [*paths, dots, pursuit, marker, clock, *labels]

    anim = FuncAnimation(fig, update, frames=len(times), blit=False, repeat=False)
    anim.save(out, writer=PillowWriter(fps=fps), dpi=80)
    return out


def main(argv: list[str]) -> int:
    """``cbopt argv`` with every GIF written by `animate_trajectory_060`."""
    from .. import plotting
    from ..cli import main as cli

    plotting.animate_trajectory = animate_trajectory_060
    return cli(argv)
