"""GIF animations of CB pursuit runs (part of `cbopt.plotting`).

`animate_trajectory` writes an animated GIF using the same per-agent colours and
line styles as the static figures in `cbopt.plotting.trajectories` (see its
Conventions); the frame helpers it shares with them (interpolated frame states,
square axes limits, the clock's format, shortened pursuit lines) live in
`cbopt.plotting._style`.

How a GIF is made (fast enough for the command line: ~10 ms a frame): `_scene`
builds the figure once and marks the moving artists animated, so one full draw
renders the static background (axes, ticks, labels); each frame then restores that
background, draws only the moving artists (blitting) and copies the canvas pixels.
`_write_gif` maps every frame exactly onto one palette taken from a sample of the
frames, merges identical frames into one longer frame, marks the pixels a frame
leaves unchanged transparent, and lets Pillow store each frame as the rectangle that
changed.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from matplotlib import font_manager
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.font_manager import FontProperties
from PIL import Image, ImageDraw, ImageFont

from ._style import (
    DASHES,
    MANY_AGENTS,
    PURSUIT_GREY,
    agent_colors,
    check_trajectory,
    collision_point,
    frame_states,
    pursuit_segments,
    square_limits,
    tail_start,
    target_path,
    time_format,
)

__all__ = [
    "animate_trajectory",
]

if TYPE_CHECKING:
    from ..simulate import Trajectory


# --------------------------------------------------------------------- scene
_Stamp = tuple[str, tuple[float, float], str]
"""A text drawn by Pillow on a frame: (text, display position in pixels, Pillow anchor)."""


@dataclass(frozen=True)
class _Scene:
    """An animation's figure, its moving artists (in drawing order) and their setter.

    ``update(f)`` moves the artists to frame `f` and returns the frame's texts (the
    agent labels and the clock), which Pillow draws on the rendered pixels: text is
    the slowest thing matplotlib draws. A full ``fig.canvas.draw()`` of the artists
    then `_stamp` renders frame `f` the slow way (what `_blitter` does by blitting).
    """

    fig: Figure
    ax: Axes
    artists: tuple[Artist, ...]
    update: Callable[[int], list[_Stamp]]
    frames: int


def _axes(xlim: tuple, ylim: tuple) -> tuple[Figure, Axes]:
    """The fixed 400 x 400 pixel figure (5 x 5 inches at 80 dpi) with square axes."""
    fig = Figure(figsize=(5.0, 5.0), dpi=80)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.12, 0.1, 0.84, 0.82))
    ax.set(xlim=xlim, ylim=ylim, xlabel="x", ylabel="y")
    ax.set_aspect("equal", adjustable="box")
    return fig, ax


def _scene(traj: Trajectory, frames: int, tail: float | None) -> _Scene:
    """Build the figure of an animation of `frames` frames evenly spaced over the run."""
    g = traj.graph
    n, many = g.n, g.n > MANY_AGENTS
    times = np.linspace(traj.time[0], traj.time[-1], frames)
    at = frame_states(traj, times)
    xlim, ylim = square_limits(traj.positions)
    span = xlim[1] - xlim[0]
    colors = agent_colors(n)
    targets = np.asarray(g.targets)
    fmt = time_format(times)
    hit = collision_point(traj)
    fig, ax = _axes(xlim, ylim)
    points = fig.dpi / 72.0  # pixels per point
    lw = 0.5 if many else 1.5
    paths = [
        ax.plot([], [], color=colors[i], lw=lw, ls=DASHES if g.tier[i] else "-")[0]
        for i in range(n)
    ]
    pursuit = LineCollection([], colors=PURSUIT_GREY, linewidths=0.8, zorder=1)
    ax.add_collection(pursuit, autolim=False)
    dots = ax.scatter(*at[0, :, :2].T, s=6 if many else 30, c=colors, edgecolors="k", zorder=4)
    quiver = None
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
    marker = ax.plot([], [], ls="", marker="x", ms=10, mew=2.5, color="red", zorder=6)[0]
    labels = [] if many else [str(lab) for lab in g.labels]

    def update(f: int) -> list[_Stamp]:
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
        done = hit is not None and f == len(times) - 1
        marker.set_visible(done)
        if done:
            marker.set_data([hit[0]], [hit[1]])
        # labels 6 pt up and right of each agent (left-baseline), the clock 6 pt above
        # the axes (centre-baseline), as matplotlib's annotations and titles sit
        anchors = ax.transData.transform(state[:, :2]) + 6.0 * points
        stamps = [(lab, tuple(p), "ls") for lab, p in zip(labels, anchors, strict=False)]
        top = ax.transAxes.transform((0.5, 1.0)) + np.array([0.0, 6.0 * points])
        clock = fmt.format(t) + ("  (collision)" if done else "")
        return [*stamps, (clock, tuple(top), "ms")]

    for artist in (*paths, pursuit, dots, *([quiver] if quiver else []), marker):
        artist.set_animated(True)  # left out of the full draw: the static background
    # the order a full draw uses: by zorder, ties in the axes' own order
    moving = sorted((a for a in ax.get_children() if a.get_animated()), key=lambda a: a.zorder)
    return _Scene(fig, ax, tuple(moving), update, frames)


# ---------------------------------------------------------------- rendering
def _font(fig: Figure) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    """Pillow's copy of matplotlib's default font at its default size on `fig`."""
    prop = FontProperties()  # rcParams: family and size (points)
    size = prop.get_size_in_points() * fig.dpi / 72.0
    try:
        return ImageFont.truetype(font_manager.findfont(prop), size)
    except OSError:  # a font format Pillow cannot read
        return ImageFont.load_default(size)


def _stamp(image: Image.Image, stamps: list[_Stamp], font) -> Image.Image:
    """Draw `stamps` (display positions, y up) in black on `image`."""
    draw, height = ImageDraw.Draw(image), image.height
    for text, (x, y), anchor in stamps:
        draw.text((x, height - y), text, fill="black", font=font, anchor=anchor)
    return image


def _blitter(scene: _Scene) -> Callable[[int], Image.Image]:
    """A renderer of `scene`'s frames: ``render(f)`` is frame `f` as an RGBA image.

    The static background (the moving artists are animated: left out) is drawn once,
    here; each frame restores it and draws only the moving artists and the texts.
    """
    canvas = scene.fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(scene.fig.bbox)
    size, font = canvas.get_width_height(), _font(scene.fig)

    def render(f: int) -> Image.Image:
        stamps = scene.update(f)
        canvas.restore_region(background)
        for artist in scene.artists:
            scene.ax.draw_artist(artist)
        image = Image.frombuffer("RGBA", size, canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
        return _stamp(image.copy(), stamps, font)

    return render


def _keys(image: Image.Image) -> np.ndarray:
    """Colours (H, W) of an RGBA image as 24-bit integers ``0xBBGGRR`` (alpha dropped)."""
    return np.asarray(image).view("<u4")[..., 0] & 0xFFFFFF


def _unpacked(keys: np.ndarray) -> np.ndarray:
    """The RGB triples (k, 3) of 24-bit colours ``0xBBGGRR``."""
    return np.stack([keys & 255, (keys >> 8) & 255, keys >> 16], axis=-1)


def _palette(
    render: Callable[[int], Image.Image], frames: int, samples: int = 4, exact: int = 64
) -> np.ndarray:
    """One palette (k <= 255 colours, uint8 (k, 3)) for all `frames` frames of `render`.

    Taken from frames spread over the run: their `exact` most frequent colours
    (background, axes, text, line cores) as they are, and Pillow's octree
    quantisation of the other pixels (anti-aliased edges, blends of crossing lines)
    for the rest (median cut misses rare blends by far more). At most 255 colours leave one palette
    entry free: `_CLEAR`, the transparent index of unchanged pixels.
    """
    pick = np.unique(np.linspace(0, frames - 1, min(samples, frames)).round())
    keys = np.concatenate([_keys(render(int(f))).ravel() for f in pick])
    values, counts = np.unique(keys, return_counts=True)
    kept = values if values.size <= 255 else values[np.argsort(counts)[::-1][:exact]]
    colours = _unpacked(kept).astype(np.uint8)
    rest = _unpacked(keys[~np.isin(keys, kept)]).astype(np.uint8)
    if rest.size:
        cut = Image.fromarray(rest.reshape(-1, 1, 3)).quantize(
            255 - kept.size, method=Image.Quantize.FASTOCTREE, dither=Image.Dither.NONE
        )
        extra = np.asarray(cut.getpalette()[: 3 * (255 - kept.size)], dtype=np.uint8)
        colours = np.concatenate([colours, extra.reshape(-1, 3)])
    return colours


_CLEAR = 255
"""Palette index of a pixel a frame leaves as it was (transparent; palettes have <= 255)."""


def _indexer(colours: np.ndarray) -> Callable[[np.ndarray], np.ndarray]:
    """Map colour keys (`_keys`) to the index (uint8) of their nearest palette colour.

    Exact (Euclidean in RGB; a palette colour maps to itself), memoised per colour in
    a 2^24 table, so each new colour is searched once per GIF. (Pillow's own mapping
    goes through a coarse 6-bit cache and turns white into a palette neighbour.)
    """
    table = np.full(1 << 24, 255, dtype=np.uint8)  # 255 (no palette index): not looked up yet
    c = colours.astype(np.int64)
    table[c[:, 0] | (c[:, 1] << 8) | (c[:, 2] << 16)] = np.arange(len(colours))
    palette = colours.astype(np.float32)  # integer sums below 2^24: exact in float32
    norms = (palette**2).sum(axis=1)

    def index(key: np.ndarray) -> np.ndarray:
        found = table[key]
        if (found == 255).any():
            fresh = np.unique(key[found == 255])
            rgb = _unpacked(fresh).astype(np.float32)
            table[fresh] = (norms - 2.0 * rgb @ palette.T).argmin(axis=1)  # |x - p|^2 - |x|^2
            found = table[key]
        return found

    return index


def _write_gif(
    scene: _Scene,
    out: pathlib.Path,
    fps: float,
    progress: Callable[[int, int], object] | None = None,
) -> None:
    """Render every frame of `scene` onto one palette and write the GIF.

    A frame identical to the one before lengthens it instead; in every other frame
    the pixels that did not change get the free palette index `_CLEAR`, transparent
    (the frame before shows through), which Pillow crops to the changed rectangle
    and LZW packs into almost nothing.
    """
    render = _blitter(scene)
    colours = _palette(render, scene.frames)
    index, step = _indexer(colours), 1000.0 / fps
    shown: list[np.ndarray] = []
    durations: list[float] = []
    previous = None
    for f in range(scene.frames):
        current = index(_keys(render(f)))
        if previous is not None and np.array_equal(current, previous):
            durations[-1] += step
        else:
            same = np.zeros(current.shape, bool) if previous is None else current == previous
            shown.append(np.where(same, _CLEAR, current))
            durations.append(step)
            previous = current
        if progress is not None:
            progress(f + 1, scene.frames)
    flat = colours.reshape(-1).tolist()
    images = []
    for pixels in shown:
        image = Image.fromarray(pixels, mode="P")
        image.putpalette(flat)
        images.append(image)
    images[0].save(
        out,
        save_all=True,
        append_images=images[1:],
        duration=[round(d) for d in durations],
        loop=0,
        disposal=1,  # keep each frame under the next one's transparent pixels
        transparency=_CLEAR,
        optimize=False,  # Pillow's would give each frame its own palette
    )


# ------------------------------------------------------------------ animation
def animate_trajectory(
    traj: Trajectory,
    path: str | pathlib.Path,
    *,
    frames: int = 120,
    fps: int = 20,
    tail: float | None = None,
    progress: Callable[[int, int], object] | None = None,
) -> pathlib.Path:
    """Write an animated GIF of a run (Pillow's GIF writer, no ffmpeg needed).

    Frames are evenly spaced in time over the whole run (states linearly interpolated
    between samples). Each shows the paths so far, the agents with heading arrows and
    labels, and grey pursuit lines; the axes limits are fixed from the whole run.
    The GIF is 400 x 400 pixels, loops forever and has one adaptive palette; frames
    identical to the one before are merged into one longer frame.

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
    progress : callable, optional
        Called as ``progress(done, frames)`` after each frame is drawn.

    Returns
    -------
    pathlib.Path
        The file written.

    Examples
    --------
    >>> animate_trajectory(traj, tmp / "run.gif", frames=60)  # doctest: +SKIP
    """
    check_trajectory(traj)
    if int(frames) != frames or frames < 1:
        raise ValueError(f"frames must be a positive integer, got {frames}")
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be > 0, got {fps}")
    if tail is not None:
        tail_start(traj.time, tail)  # validates tail
    out = target_path(path, ".gif", (".gif",))
    _write_gif(_scene(traj, int(frames), tail), out, fps, progress)
    return out
