"""Shared private helpers of the run figures (`trajectories`, `animation`).

Holds the per-agent colours (``tab10`` up to 10 agents, ``tab20`` up to 20, a sampled
``turbo`` map up to `MANY_AGENTS` and ``viridis`` beyond), the line styles and greys
shared by static figures and GIFs, the `tail` time window, output-path checking, the
pyplot-free figure factory and `_save_figure`, which every figure writer of
`cbopt.plotting` uses. Public names are re-exported by `cbopt.plotting.trajectories`;
nothing here is part of the public API.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import matplotlib as mpl
import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image
from PIL.PngImagePlugin import PngInfo

if TYPE_CHECKING:
    from ..simulate import Trajectory

MANY_AGENTS = 50
"""Above this many agents, figures drop heading arrows and draw thin paths."""

LABEL_AGENTS = 20
"""Up to this many agents every agent is labelled and named in the legend; beyond,
every k-th agent in graph order (k = ceil(n / LABEL_AGENTS)) is labelled, a colour
bar maps colours to agents, and pursuit arcs are drawn as light lines."""

_DPI = 150
_FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
_PURSUIT_GREY = "0.55"
_DASHES = (0, (5.0, 2.5))


# ------------------------------------------------------------------- helpers
def _agent_colors(n: int) -> np.ndarray:
    """One RGBA colour per agent index, shape (n, 4)."""
    if n <= 10:
        return colormaps["tab10"](np.arange(n))
    if n <= 20:
        return colormaps["tab20"](np.arange(n))
    if n <= MANY_AGENTS:
        return colormaps["turbo"](np.linspace(0.05, 0.95, n))
    return colormaps["viridis"](np.linspace(0.0, 1.0, n))


def _labelled(n: int) -> list[int]:
    """Indices of the agents a figure labels: all up to `LABEL_AGENTS`, else every k-th."""
    if n <= LABEL_AGENTS:
        return list(range(n))
    return list(range(0, n, math.ceil(n / LABEL_AGENTS)))


def _window(time: np.ndarray, tail: float | None) -> int:
    """First sample index of the last `tail` time units (0 for the whole run)."""
    if tail is None:
        return 0
    if not (math.isfinite(tail) and tail > 0):
        raise ValueError(f"tail must be a finite time > 0 (or None for the whole run), got {tail}")
    return int(np.searchsorted(time, time[-1] - tail, side="left"))


def _span(xy: np.ndarray) -> float:
    """Largest extent of a point cloud (..., 2), never zero."""
    pts = xy.reshape(-1, 2)
    extent = float(np.max(np.ptp(pts, axis=0)))
    return extent if extent > 0 else 1.0


def _collision_point(traj: Trajectory) -> np.ndarray | None:
    """Midpoint of the colliding pair at the end of a collision run."""
    if traj.status != "collision" or traj.collision is None:
        return None
    g = traj.graph
    i, j = (g.index(label) for label in traj.collision.agents)
    return 0.5 * (traj.positions[-1, i] + traj.positions[-1, j])


def _target_path(path: str | pathlib.Path, default: str, allowed: Sequence[str]) -> pathlib.Path:
    """Output path with a checked suffix (default added if none); parent dirs created."""
    out = pathlib.Path(path)
    if not out.suffix:
        out = out.with_suffix(default)
    if out.suffix.lower() not in allowed:
        raise ValueError(f"cannot write {out.name!r}: use a file ending in {', '.join(allowed)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def _new_figure(figsize: tuple[float, float], dpi: float = 100) -> Figure:
    """A pyplot-free figure with an Agg canvas."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save_figure(fig: Figure, out: pathlib.Path, dpi: float = _DPI) -> pathlib.Path:
    """Write `fig` to `out` at `dpi` (PNG, PDF or SVG, by the suffix); returns `out`.

    A PNG comes from one draw of the Agg canvas (layout and rendering in one pass,
    then Pillow's encoder): ``Figure.savefig`` draws a figure with a layout engine
    twice, once without rendering. Opaque figures are written as RGB. Other formats
    go through ``Figure.savefig``.
    """
    if out.suffix.lower() != ".png":
        fig.savefig(out, dpi=dpi)
        return out
    fig.set_dpi(dpi)
    canvas = fig.canvas
    canvas.draw()
    image = Image.frombuffer(
        "RGBA", canvas.get_width_height(), canvas.buffer_rgba(), "raw", "RGBA", 0, 1
    )
    if image.getextrema()[3][0] == 255:  # no transparent pixel
        image = image.convert("RGB")
    info = PngInfo()
    info.add_text("Software", f"Matplotlib version{mpl.__version__}, https://matplotlib.org/")
    image.save(out, format="png", dpi=(dpi, dpi), pnginfo=info)
    return out


def _check_trajectory(traj: Trajectory) -> None:
    if traj.time.size < 1 or traj.states.ndim != 3:
        raise ValueError("the trajectory holds no samples")
