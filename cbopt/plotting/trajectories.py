"""Static figures of CB pursuit runs (part of `cbopt.plotting`).

`plot_trajectory` and `save_trajectory_figure` draw a run's paths in the plane,
`plot_shape` its arc lengths and distance to the CB manifold over time, and
`fig2_panel` a grid of runs like the paper's Fig 2. The GIF animation
`animate_trajectory` lives in `cbopt.plotting.animation` and the shared colours,
styles and path helpers in `cbopt.plotting._style`.

Conventions
-----------
- Positions are world-frame, in the length unit of the run; axes use equal aspect.
- Each agent keeps one colour everywhere (`plot_trajectory`, `plot_shape`,
  `animate_trajectory`): ``tab10`` up to 10 agents, ``tab20`` up to 20, a sampled
  ``turbo`` map up to 50 and ``viridis`` by agent index beyond that.
- Cycle agents (tier 0) are drawn solid, branch agents (tier >= 1) dashed.
- Agents are named by the user's labels (see `cbopt.graph`). Up to `LABEL_AGENTS`
  (20) agents every agent is labelled and the legend names each colour
  (``pursuer → target``); beyond, every k-th agent in graph order is labelled
  (``k = ceil(n / 20)``, at most 20 labels), a colour bar maps colours to agents
  (ticked at the labelled ones) and pursuit arcs are light grey lines.
- Functions that write files build a `matplotlib.figure.Figure` directly and never
  touch pyplot's global state; only ``ax=None`` in the ``plot_*`` functions opens a
  pyplot figure, for interactive use (``plt.show()``).

Artist layout of `plot_trajectory` (useful in tests and for restyling): ``ax.lines``
holds the n path lines (gid ``"path"``, in graph order) and, after a collision, one
red ``x`` (gid ``"collision"``); ``ax.texts`` holds the agent labels; start and end
markers are collections; heading and pursuit arrows are patches (gids ``"heading"``
and ``"pursuit"``); above 20 agents the pursuit arcs are one light `LineCollection`
(gid ``"pursuit"``) and the colour bar is an extra axes of the figure.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch

from ..angles import wrap
from ._legend import agent_colorbar, agent_handles, draw_light_arcs, stacking
from ._style import (
    DASHES,
    FIGURE_SUFFIXES,
    LABEL_AGENTS,
    PURSUIT_GREY,
    agent_colors,
    check_trajectory,
    collision_point,
    labelled,
    new_figure,
    save_figure,
    tail_start,
    target_path,
    xy_span,
)
from ._style import MANY_AGENTS as MANY_AGENTS

__all__ = [
    "MANY_AGENTS",
    "fig2_panel",
    "plot_shape",
    "plot_trajectory",
    "save_trajectory_figure",
]

if TYPE_CHECKING:
    from ..classify import Outcome
    from ..simulate import Trajectory


# ------------------------------------------------------------------- helpers
def _title(traj: Trajectory, title: str | None, outcome: Outcome | None) -> str:
    """Panel title: the user's title, the outcome kind and any collision."""
    parts = [title] if title else []
    collided = traj.status == "collision" and traj.collision is not None
    if outcome is not None and not (collided and outcome.kind == "collision"):
        parts.append(outcome.kind.replace("_", " "))
    if collided:
        c = traj.collision
        parts.append(f"collision {c.agents[0]}→{c.agents[1]} at t = {c.time:.3g}")
    elif traj.status == "failed":
        parts.append(f"integration failed at t = {traj.t_final:.3g}")
    return " — ".join(parts)


def _label_offsets(pos: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Unit directions (n, 2) for label offsets: normal to the heading, away from the centroid.

    The path trails behind an agent and its heading arrow points ahead, so the normal
    side keeps a label clear of both.
    """
    normal = np.column_stack([-np.sin(heading), np.cos(heading)])
    outward = pos - pos.mean(axis=0)
    flip = np.einsum("ij,ij->i", normal, outward) < 0
    normal[flip] *= -1.0
    return normal


def _alignment(d: np.ndarray) -> tuple[str, str]:
    """Text alignment for a label placed in direction `d` from its anchor."""
    ha = "left" if d[0] > 0.35 else "right" if d[0] < -0.35 else "center"
    va = "bottom" if d[1] > 0.35 else "top" if d[1] < -0.35 else "center"
    return ha, va


def _style_handles(traj: Trajectory, many: bool) -> list[Line2D]:
    """Legend proxies explaining line styles and markers (not added to any axes)."""
    handles = [Line2D([], [], color="0.2", lw=1.6, label="cycle agent")]
    if any(t > 0 for t in traj.graph.tier):
        handles.append(Line2D([], [], color="0.2", lw=1.6, ls=DASHES, label="branch agent"))
    size = 4 if many else 7
    handles += [
        Line2D([], [], ls="", marker="o", ms=size, mfc="none", mec="0.2", label="start"),
        Line2D([], [], ls="", marker="o", ms=size, mfc="0.2", mec="k", label="end"),
    ]
    if not many:
        handles.append(Line2D([], [], color=PURSUIT_GREY, lw=0.9, label="pursues"))
    if collision_point(traj) is not None:
        handles.append(
            Line2D([], [], ls="", marker="x", ms=8, mew=2, color="red", label="collision")
        )
    return handles


# ---------------------------------------------------------- plot_trajectory
def plot_trajectory(
    traj: Trajectory,
    ax: Axes | None = None,
    *,
    title: str | None = None,
    outcome: Outcome | None = None,
    tail: float | None = None,
    arrows: bool = True,
    legend: bool = True,
) -> Axes:
    """Plot the agents' paths in the plane (like the paper's Fig 2).

    Each agent's path is a line in its own colour (cycle agents solid, branch agents
    dashed) from a hollow start marker to a filled end marker. At the final positions,
    a coloured arrow shows each agent's heading, a thin grey arrow points to the
    agent it pursues, and the agent's label sits beside it (labels of agents that end
    close together are stacked further out, so none hides another). The legend names
    every agent's colour up to `LABEL_AGENTS` agents; beyond, every k-th agent is
    labelled, a colour bar maps colours to agents and the pursuit arcs are light
    lines. Above `MANY_AGENTS` agents the paths are thin and heading arrows are left out.

    Parameters
    ----------
    traj : Trajectory
        A run from `cbopt.simulate`.
    ax : matplotlib.axes.Axes, optional
        Where to draw; default a new pyplot figure.
    title : str, optional
        Title text; the outcome kind and any collision are appended.
    outcome : Outcome, optional
        A classification of the run (`cbopt.classify`); its kind goes in the title.
    tail : float, optional
        Draw only the last `tail` time units of the paths (the start marker then
        marks the start of the drawn part). Default: the whole run.
    arrows : bool
        Draw heading and pursuit arrows.
    legend : bool
        Add a legend explaining line styles and markers.

    Returns
    -------
    matplotlib.axes.Axes

    Examples
    --------
    >>> import numpy as np
    >>> from matplotlib.figure import Figure
    >>> from cbopt import cb_system, random_state, simulate
    >>> s = cb_system("1>2,2>3,3>1", alpha=[1.0, 1.0, 1.0])
    >>> traj = simulate(s, random_state(s.graph, seed=0), np.linspace(0, 10, 101))
    >>> ax = plot_trajectory(traj, Figure().subplots())
    >>> len(ax.lines), [t.get_text() for t in ax.texts]
    (3, ['1', '2', '3'])
    """
    check_trajectory(traj)
    if ax is None:
        _, ax = plt.subplots(figsize=(7.0, 5.5), layout="constrained")
    g = traj.graph
    n = g.n
    many = n > MANY_AGENTS
    colors = agent_colors(n)
    k0 = tail_start(traj.time, tail)
    xy = traj.positions[k0:]
    final = traj.positions[-1]
    heading = traj.states[-1, :, 2]
    lw = 0.5 if many else 1.6
    for i in range(n):
        ax.plot(
            xy[:, i, 0],
            xy[:, i, 1],
            color=colors[i],
            lw=lw,
            ls=DASHES if g.tier[i] > 0 else "-",
            gid="path",
            zorder=2,
        )
    size = 6 if many else 36
    ax.scatter(*xy[0].T, s=size, facecolors="none", edgecolors=colors, lw=1.0, zorder=3)
    ax.scatter(*final.T, s=size, c=colors, edgecolors="k", lw=0.5 if many else 0.8, zorder=4)
    few = n <= LABEL_AGENTS
    if arrows and not many:
        _draw_arrows(ax, traj, final, heading, colors, xy_span(xy), pursuit=few)
    if arrows and not few:
        draw_light_arcs(ax, final, g.targets)
    shown = labelled(n)
    _draw_labels(ax, [g.labels[i] for i in shown], final[shown], heading[shown], xy_span(xy))
    hit = collision_point(traj)
    if hit is not None:
        ax.plot(*hit, ls="", marker="x", ms=11, mew=2.5, color="red", gid="collision", zorder=6)
    text = _title(traj, title, outcome)
    if text:
        ax.set_title(text, fontsize="medium")
    ax.set_aspect("equal", adjustable="datalim")
    ax.margins(0.08)
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if legend:
        handles = _style_handles(traj, many) + (agent_handles(traj, colors) if few else [])
        ax.legend(
            handles=handles,
            fontsize="small",
            loc="upper left",
            bbox_to_anchor=(1.02, 1.0),
            borderaxespad=0.0,
            frameon=False,
            ncols=2 if len(handles) > 16 else 1,
        )
        if not few:
            agent_colorbar(ax, traj, colors, shown)
    return ax


def _draw_arrows(
    ax: Axes, traj: Trajectory, final, heading, colors, span: float, pursuit: bool = True
) -> None:
    """Heading arrows (agent colour) and shortened grey pursuit arrows at the end."""
    length = 0.08 * span
    for i in range(traj.graph.n):
        tip = final[i] + length * np.array([np.cos(heading[i]), np.sin(heading[i])])
        arrow = FancyArrowPatch(
            final[i], tip, arrowstyle="-|>", mutation_scale=13, color=colors[i], lw=1.6
        )
        arrow.set_gid("heading")
        arrow.set_zorder(5)
        ax.add_patch(arrow)
    targets = traj.graph.targets if pursuit else ()
    for i, j in enumerate(targets):
        mutual = targets[j] == i
        arrow = FancyArrowPatch(
            final[i],
            final[j],
            arrowstyle="-|>",
            mutation_scale=8,
            color=PURSUIT_GREY,
            lw=0.8,
            shrinkA=6,
            shrinkB=7,
            connectionstyle="arc3,rad=0.15" if mutual else "arc3",
        )
        arrow.set_gid("pursuit")
        arrow.set_zorder(1)
        ax.add_patch(arrow)


def _draw_labels(ax: Axes, labels, final: np.ndarray, heading: np.ndarray, span: float) -> None:
    """Agent labels beside the final positions (offset in points, so zoom-proof).

    Labels of agents that end close together are pushed further out, one step per
    earlier close agent, so each stays readable.
    """
    offsets = _label_offsets(final, heading)
    stack = stacking(final, span)
    for label, p, d, k in zip(labels, final, offsets, stack, strict=True):
        ha, va = _alignment(d)
        ax.annotate(
            str(label),
            xy=p,
            xytext=(9.0 + 11.0 * k) * d,
            textcoords="offset points",
            ha=ha,
            va=va,
            fontsize="medium",
            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7},
            zorder=7,
        )


def save_trajectory_figure(traj: Trajectory, path: str | pathlib.Path, **kwargs) -> pathlib.Path:
    """Write `plot_trajectory` of a run to a file (PNG by default, 150 dpi).

    Parameters
    ----------
    traj : Trajectory
        A run from `cbopt.simulate`.
    path : str or pathlib.Path
        Output file; ``.png`` (added when there is no suffix), ``.pdf`` or ``.svg``.
        Missing parent directories are created.
    **kwargs
        Passed to `plot_trajectory` (``title``, ``outcome``, ``tail``, ...).

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> save_trajectory_figure(traj, tmp / "run.png")  # doctest: +SKIP
    """
    out = target_path(path, ".png", FIGURE_SUFFIXES)
    fig = new_figure((7.0, 5.5))
    plot_trajectory(traj, fig.add_subplot(), **kwargs)
    return save_figure(fig, out)


# ---------------------------------------------------------------- plot_shape
def _maybe_log(ax: Axes, values: np.ndarray, ratio: float = 100.0) -> None:
    """Log y scale when the positive values span more than `ratio`."""
    v = values[np.isfinite(values) & (values > 0)]
    if v.size and v.max() > ratio * v.min():
        ax.set_yscale("log")


def plot_shape(traj: Trajectory, ax: Axes | Sequence[Axes] | None = None) -> Axes:
    """Plot arc lengths and the distance to the CB manifold over time.

    Shows rho of every arc (log scale when it spans more than a factor 100) and
    ``|wrap(kappa - alpha)|`` of every arc, which decays to zero as the run converges
    to the CB manifold (paper eq. 6, Lambda_i = -1). Lines use the pursuer's colour.

    Parameters
    ----------
    traj : Trajectory
        A run from `cbopt.simulate`.
    ax : Axes or pair of Axes, optional
        Default: a new pyplot figure with rho above and the deviation below (shared
        time axis). A pair ``(ax_rho, ax_dev)`` draws into those. A single Axes holds
        rho and gets a twin y axis (``ax.twinx()``) for the deviation, dotted.

    Returns
    -------
    matplotlib.axes.Axes
        The axes holding rho (the deviation axes is in ``ax.figure.axes``).

    Examples
    --------
    >>> from matplotlib.figure import Figure
    >>> ax_rho, ax_dev = Figure().subplots(2, 1, sharex=True)
    >>> plot_shape(traj, (ax_rho, ax_dev))  # doctest: +SKIP
    """
    check_trajectory(traj)
    twin = isinstance(ax, Axes)
    if ax is None:
        _, (ax_rho, ax_dev) = plt.subplots(
            2, 1, sharex=True, figsize=(6.5, 5.5), layout="constrained"
        )
    elif twin:
        ax_rho, ax_dev = ax, ax.twinx()
    else:
        ax_rho, ax_dev = ax
    g = traj.graph
    n = g.n
    many = n > MANY_AGENTS
    colors = agent_colors(n)
    dev = np.abs(wrap(traj.kappa - np.asarray(traj.system.alpha)))
    floor = 1e-16
    lw = 0.5 if many else 1.4
    for i in range(n):
        arc = f"{g.label(i)}→{g.label(g.targets[i])}"
        ls = DASHES if g.tier[i] > 0 else "-"
        ax_rho.plot(traj.time, traj.rho[:, i], color=colors[i], lw=lw, ls=ls, label=arc)
        ax_dev.plot(
            traj.time,
            np.maximum(dev[:, i], floor),
            color=colors[i],
            lw=lw,
            ls=":" if twin else ls,
            label=arc,
        )
    _maybe_log(ax_rho, traj.rho)
    _maybe_log(ax_dev, np.maximum(dev, floor))
    ax_rho.set_ylabel("arc length ρ")
    ax_dev.set_ylabel("|κ − α| (rad)" + (", dotted" if twin else ""))
    ax_dev.set_xlabel("t")
    ax_rho.set_xlabel("t")
    if not twin:
        ax_rho.tick_params(labelbottom=False)
        ax_rho.set_xlabel("")
    if traj.status == "collision" and traj.collision is not None:
        for a in {ax_rho, ax_dev}:
            a.axvline(traj.collision.time, color="red", lw=1.0, ls="--")
    if n <= 10:
        ax_rho.legend(fontsize="small", ncols=2 if n > 5 else 1, framealpha=0.85)
    for a in (ax_rho, ax_dev):
        a.set_xlim(traj.time[0], traj.time[-1])
        a.grid(True, which="major", alpha=0.3)
    ax_rho.set_title("approach to the CB manifold", fontsize="medium")
    return ax_rho


# ----------------------------------------------------------------- fig2_panel
def _grid(count: int) -> tuple[int, int]:
    """Rows and columns for `count` panels: 2x2 for four, one row up to three."""
    if count == 4:
        return 2, 2
    if count <= 3:
        return 1, count
    return math.ceil(count / 3), 3


def fig2_panel(
    trajs: Sequence[Trajectory],
    titles: Sequence[str],
    path: str | pathlib.Path,
    *,
    outcomes: Sequence[Outcome | None] | None = None,
    tail: float | None = None,
) -> pathlib.Path:
    """Write a grid of `plot_trajectory` panels, like the paper's Fig 2 a-d.

    Four runs make a 2x2 grid, up to three a single row, more fill rows of three.
    Panels are lettered (a), (b), ... before their titles; one shared legend
    explains the line styles and markers.

    Parameters
    ----------
    trajs : sequence of Trajectory
        The runs, in panel order.
    titles : sequence of str
        One title per run.
    path : str or pathlib.Path
        Output file: ``.png`` (default, 150 dpi), ``.pdf`` or ``.svg``.
    outcomes : sequence of Outcome or None, optional
        Classifications whose kinds go in the panel titles.
    tail : float, optional
        Passed to `plot_trajectory` for every panel.

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> fig2_panel([a, b, c, d], ["rectilinear", "circling", "spiral", "periodic"],
    ...            tmp / "fig2.png")  # doctest: +SKIP
    """
    trajs, titles = list(trajs), list(titles)
    if not trajs:
        raise ValueError("fig2_panel needs at least one trajectory")
    if len(titles) != len(trajs):
        raise ValueError(f"got {len(trajs)} trajectories but {len(titles)} titles")
    outcomes = [None] * len(trajs) if outcomes is None else list(outcomes)
    if len(outcomes) != len(trajs):
        raise ValueError(f"got {len(trajs)} trajectories but {len(outcomes)} outcomes")
    out = target_path(path, ".png", FIGURE_SUFFIXES)
    rows, cols = _grid(len(trajs))
    fig = new_figure((4.3 * cols, 4.1 * rows + 0.5))
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    handles: dict[str, Line2D] = {}
    for k, (ax, traj, text, outcome) in enumerate(zip(axes, trajs, titles, outcomes, strict=False)):
        letter = f"({chr(ord('a') + k)})" if k < 26 else f"({k + 1})"
        plot_trajectory(
            traj, ax, title=f"{letter} {text}", outcome=outcome, tail=tail, legend=False
        )
        for h in _style_handles(traj, traj.graph.n > MANY_AGENTS):
            handles.setdefault(h.get_label(), h)
    for ax in axes[len(trajs) :]:
        ax.set_visible(False)
    order = ["cycle agent", "branch agent", "start", "end", "pursues", "collision"]
    shown = [handles[name] for name in order if name in handles]
    fig.legend(handles=shown, loc="outside lower center", ncols=len(shown), fontsize="small")
    return save_figure(fig, out)
