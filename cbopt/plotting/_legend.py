"""Agent keys of run figures: legend entries, the colour bar, light arcs, label stacking.

Private helpers of `cbopt.plotting.trajectories` for figures that must stay readable
from a few agents to a hundred (`cbopt.plotting._style.LABEL_AGENTS`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.cm import ScalarMappable
from matplotlib.collections import LineCollection
from matplotlib.colors import ListedColormap, Normalize
from matplotlib.lines import Line2D

from ._style import DASHES, PURSUIT_GREY

if TYPE_CHECKING:
    from ..simulate import Trajectory


def agent_handles(traj: Trajectory, colors) -> list[Line2D]:
    """Legend proxies naming each agent's colour, ``pursuer → target``."""
    g = traj.graph
    return [
        Line2D([], [], color=colors[i], lw=1.6, ls=DASHES if g.tier[i] > 0 else "-",
               label=f"{g.label(i)} → {g.label(g.targets[i])}")
        for i in range(g.n)
    ]  # fmt: skip


def agent_colorbar(ax: Axes, traj: Trajectory, colors, shown: list[int]) -> None:
    """A colour bar from agent colour to agent (graph order), ticked at the labelled agents."""
    n = traj.graph.n
    mappable = ScalarMappable(norm=Normalize(-0.5, n - 0.5), cmap=ListedColormap(colors))
    bar = ax.figure.colorbar(mappable, ax=ax, location="right", fraction=0.04, pad=0.02)
    bar.set_ticks(shown, labels=[str(traj.graph.labels[i]) for i in shown])
    bar.ax.tick_params(labelsize="x-small")
    bar.set_label(f"agent ({n}, graph order)", fontsize="small")


def draw_light_arcs(ax: Axes, final: np.ndarray, targets) -> None:
    """Every pursuit arc at the end as one light grey line collection (many agents)."""
    segments = np.stack([final, final[np.asarray(targets)]], axis=1)
    arcs = LineCollection(segments, colors=PURSUIT_GREY, linewidths=0.4, alpha=0.35, zorder=1)
    arcs.set_gid("pursuit")
    ax.add_collection(arcs, autolim=False)


def stacking(final: np.ndarray, span: float, near: float = 0.04) -> np.ndarray:
    """How many earlier agents end within `near` * `span` of each agent (label stacking)."""
    d = np.hypot(*(final[:, None, :] - final[None, :, :]).transpose(2, 0, 1))
    close = np.tril(d < near * span, k=-1)
    return close.sum(axis=1)
