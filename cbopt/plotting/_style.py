"""Shared private helpers of the run figures (`trajectories`, `animation`).

Holds the per-agent colours (``tab10`` up to 10 agents, ``tab20`` up to 20, a sampled
``turbo`` map up to `MANY_AGENTS` and ``viridis`` beyond), the line styles and greys
shared by static figures and GIFs, the `tail` time window, output-path checking, the
pyplot-free figure factory, `save_figure`, which every figure writer of
`cbopt.plotting` uses, and the frame helpers of the GIF writers. Only `MANY_AGENTS`
is public (re-exported by `cbopt.plotting.trajectories`).
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Iterator, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from contextlib import contextmanager
from contextvars import ContextVar
from typing import TYPE_CHECKING

import matplotlib as mpl
import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba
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

DPI = 150
PNG_LEVEL = 1
"""zlib level of written PNGs: 1 encodes 1.8x faster than Pillow's 6, files ~13 % larger."""
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
PURSUIT_GREY = "0.55"
DASHES = (0, (5.0, 2.5))


# ------------------------------------------------------------------- helpers
def agent_colors(n: int) -> np.ndarray:
    """One RGBA colour per agent index, shape (n, 4)."""
    if n <= 10:
        return colormaps["tab10"](np.arange(n))
    if n <= 20:
        return colormaps["tab20"](np.arange(n))
    if n <= MANY_AGENTS:
        return colormaps["turbo"](np.linspace(0.05, 0.95, n))
    return colormaps["viridis"](np.linspace(0.0, 1.0, n))


def labelled(n: int) -> list[int]:
    """Indices of the agents a figure labels: all up to `LABEL_AGENTS`, else every k-th."""
    if n <= LABEL_AGENTS:
        return list(range(n))
    return list(range(0, n, math.ceil(n / LABEL_AGENTS)))


def tail_start(time: np.ndarray, tail: float | None) -> int:
    """First sample index of the last `tail` time units (0 for the whole run)."""
    if tail is None:
        return 0
    if not (math.isfinite(tail) and tail > 0):
        raise ValueError(f"tail must be a finite time > 0 (or None for the whole run), got {tail}")
    return int(np.searchsorted(time, time[-1] - tail, side="left"))


def xy_span(xy: np.ndarray) -> float:
    """Largest extent of a point cloud (..., 2), never zero."""
    pts = xy.reshape(-1, 2)
    extent = float(np.max(np.ptp(pts, axis=0)))
    return extent if extent > 0 else 1.0


def collision_point(traj: Trajectory) -> np.ndarray | None:
    """Midpoint of the colliding pair at the end of a collision run."""
    if traj.status != "collision" or traj.collision is None:
        return None
    g = traj.graph
    i, j = (g.index(label) for label in traj.collision.agents)
    return 0.5 * (traj.positions[-1, i] + traj.positions[-1, j])


def target_path(path: str | pathlib.Path, default: str, allowed: Sequence[str]) -> pathlib.Path:
    """Output path with a checked suffix (default added if none); parent dirs created."""
    out = pathlib.Path(path)
    if not out.suffix:
        out = out.with_suffix(default)
    if out.suffix.lower() not in allowed:
        raise ValueError(f"cannot write {out.name!r}: use a file ending in {', '.join(allowed)}")
    out.parent.mkdir(parents=True, exist_ok=True)
    return out


def new_figure(figsize: tuple[float, float], dpi: float = 100) -> Figure:
    """A pyplot-free figure with an Agg canvas."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


_BACKGROUND: ContextVar[tuple[ThreadPoolExecutor, list[Future]] | None] = ContextVar(
    "cbopt_background_png", default=None
)


@contextmanager
def background_png() -> Iterator[None]:
    """Encode and write the PNGs `save_figure` makes within, on one worker thread.

    Pillow's encoder releases the GIL, so the next figure is drawn while the last
    one is compressed (about 20 ms of a 1500 x 600 figure, on a second core when
    there is one). On leaving, every file is written; the first failure to write
    one is raised there. Within the block a returned path may not exist yet.
    """
    if _BACKGROUND.get() is not None:  # nested: the outer block writes them
        yield
        return
    with ThreadPoolExecutor(1, thread_name_prefix="cbopt-png") as pool:
        futures: list[Future] = []
        token = _BACKGROUND.set((pool, futures))
        try:
            yield
        finally:
            _BACKGROUND.reset(token)
    for future in futures:
        future.result()


def save_figure(fig: Figure, out: pathlib.Path, dpi: float = DPI) -> pathlib.Path:
    """Write `fig` to `out` at `dpi` (PNG, PDF or SVG, by the suffix); returns `out`.

    A PNG comes from one draw of the Agg canvas (layout and rendering in one pass,
    then Pillow's encoder at zlib level `PNG_LEVEL`): ``Figure.savefig`` draws a
    figure with a layout engine twice, once without rendering. A figure whose
    background is opaque (every pixel then is) is written as RGB. Other formats go
    through ``Figure.savefig``. Within `background_png` the PNG is encoded and
    written on its worker thread.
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
    if to_rgba(fig.get_facecolor())[3] == 1.0 or image.getextrema()[3][0] == 255:
        image = image.convert("RGB")  # a copy
    background = _BACKGROUND.get()
    if background is None:
        _write_png(image, out, dpi)
        return out
    pool, futures = background
    if image.mode == "RGBA":
        image = image.copy()  # frombuffer shares the canvas's memory, which may draw again
    futures.append(pool.submit(_write_png, image, out, dpi))
    return out


def _write_png(image: Image.Image, out: pathlib.Path, dpi: float) -> None:
    info = PngInfo()
    info.add_text("Software", f"Matplotlib version{mpl.__version__}, https://matplotlib.org/")
    image.save(out, format="png", dpi=(dpi, dpi), pnginfo=info, compress_level=PNG_LEVEL)


def check_trajectory(traj: Trajectory) -> None:
    if traj.time.size < 1 or traj.states.ndim != 3:
        raise ValueError("the trajectory holds no samples")


# -------------------------------------------------------------- frame helpers
def frame_states(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """States (F, n, 3) linearly interpolated at `times` (headings are unwrapped)."""
    flat = traj.states.reshape(traj.time.size, -1)
    cols = [np.interp(times, traj.time, flat[:, c]) for c in range(flat.shape[1])]
    return np.stack(cols, axis=1).reshape(times.size, traj.graph.n, 3)


def square_limits(xy: np.ndarray, margin: float = 0.1) -> tuple[tuple, tuple]:
    """Equal x and y ranges around all points, with a relative margin."""
    pts = xy.reshape(-1, 2)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre, half = 0.5 * (lo + hi), 0.5 * xy_span(pts) * (1.0 + 2.0 * margin)
    return (centre[0] - half, centre[0] + half), (centre[1] - half, centre[1] + half)


def time_format(times: np.ndarray) -> str:
    """Format giving distinct text to consecutive frame times."""
    step = float(np.min(np.diff(times))) if times.size > 1 else 1.0
    decimals = max(0, math.ceil(-math.log10(step))) if step > 0 else 3
    return f"t = {{:.{min(decimals, 9)}f}}"


def pursuit_segments(pos: np.ndarray, targets: np.ndarray, gap: float) -> np.ndarray:
    """Segments (n, 2, 2) from each agent toward its target, shortened by `gap` at both ends."""
    d = pos[targets] - pos
    dist = np.linalg.norm(d, axis=1, keepdims=True)
    unit = np.divide(d, dist, out=np.zeros_like(d), where=dist > 0)
    cut = np.minimum(gap, 0.45 * dist)
    return np.stack([pos + cut * unit, pos[targets] - cut * unit], axis=1)
