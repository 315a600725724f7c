"""Figures of the analysis: eigenvalue planes, alpha-loci, phase portraits.

Eigenvalues are in rescaled time tau unless a plot says otherwise. Functions
that write files build a `matplotlib.figure.Figure` directly (no pyplot state)
and return the written path. Axis labels use Unicode Greek letters (mathtext only
for subscripted names): each new figure parses its mathtext afresh, which costs
more than drawing the plain text.
"""

from __future__ import annotations

import math
import pathlib
from typing import TYPE_CHECKING

import matplotlib as mpl
import numpy as np
from matplotlib import ticker
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._style import save_figure

__all__ = [
    "alpha_locus_writer",
    "plot_alpha_locus",
    "plot_eigenvalue_plane",
    "plot_phase_portrait",
    "save_alpha_locus",
    "save_eigenvalue_plane",
    "save_phase_portrait",
]

_ROBUST_MIN = 4
"""Fewest finite values `_robust_limits` sets limits from (else matplotlib autoscales)."""

if TYPE_CHECKING:
    from ..continuation import AlphaLocus
    from ..stability import StabilityReport


def _figure(size=(5.5, 4.2)) -> tuple[Figure, Axes]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def _save(fig: Figure, path) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path)


def plot_eigenvalue_plane(report: StabilityReport, ax: Axes) -> Axes:
    """Eigenvalues of one equilibrium in the complex plane (tau), by block.

    The cycle block is drawn as black squares, each branch agent's own block in
    its own colour, neutral modes as hollow circles; the imaginary axis is the
    stability boundary.
    """
    ax.axvline(0.0, color="0.4", lw=0.8)
    ax.axhline(0.0, color="0.85", lw=0.6)
    cyc = report.cycle_eigenvalues_tau
    if cyc.size:
        ax.plot(cyc.real, cyc.imag, "s", color="k", ms=6, label="cycle block")
    colors = _colors(len(report.agents))
    for c, (lab, modes) in zip(colors, report.agents.items(), strict=True):
        ev = modes.eigenvalues_tau
        ax.plot(ev.real, ev.imag, "o", color=c, ms=6, label=f"agent {lab}")
    if report.neutral_eigenvalues.size:
        nv = report.neutral_eigenvalues
        ax.plot(
            nv.real,
            nv.imag,
            "o",
            mfc="none",
            mec="tab:gray",
            ms=11,
            mew=1.2,
            label="neutral (continuum)",
        )
    e = report.equilibrium
    name = e.kind + ("" if e.k is None else f" k={e.k}")
    ax.set_title(f"{name}: {report.verdict}")
    ax.set_xlabel("Re λ (rescaled time τ)")
    ax.set_ylabel("Im λ")
    _pad(ax)
    if ax.get_legend_handles_labels()[1]:  # a report with no eigenvalues draws none
        ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.25)
    return ax


def save_eigenvalue_plane(report: StabilityReport, path) -> pathlib.Path:
    """Write `plot_eigenvalue_plane` to a PNG file.

    Fixed margins, as in `save_alpha_locus` (room for five-character tick labels).
    """
    fig = Figure(figsize=(5.5, 4.2))
    FigureCanvasAgg(fig)
    fig.subplots_adjust(left=0.14, right=0.975, bottom=0.125, top=0.925)
    plot_eigenvalue_plane(report, fig.add_subplot())
    return _save(fig, path)


def plot_alpha_locus(locus: AlphaLocus, axes: tuple[Axes, Axes], current: float | None = None):
    """Root locus in alpha: the agent's eigenvalues (left) and max real part (right).

    The left panel traces the swept agent's own eigenvalues (the whole spectrum
    for cycle agents) coloured by alpha; the right panel shows the largest
    non-neutral real part against alpha with the events (stability changes,
    existence boundaries) marked.
    """
    _draw_locus(locus, axes, current, None)
    return axes


def _plotted(locus: AlphaLocus) -> np.ndarray:
    """The eigenvalues a locus figure draws: the agent's own block, else the whole spectrum."""
    return locus.agent_eigenvalues if locus.agent_eigenvalues.shape[1] else locus.eigenvalues


def _draw_locus(locus, axes, current, colorbar):
    """`plot_alpha_locus` onto `axes`, updating `colorbar` if given; returns the colour bar."""
    ax_plane, ax_re = axes
    alphas = locus.alphas
    ev = _plotted(locus)
    for j in range(ev.shape[1]):
        sc = ax_plane.scatter(
            ev[:, j].real, ev[:, j].imag, c=np.degrees(alphas), s=7, cmap="viridis"
        )
    ax_plane.axvline(0.0, color="0.4", lw=0.8)
    if current is not None:
        i = int(np.argmin(np.abs(alphas - current)))
        ax_plane.plot(ev[i].real, ev[i].imag, "r*", ms=11, label="current alpha")
        ax_plane.legend(fontsize=8)
    _robust_limits(ax_plane, ev)
    ax_plane.set_xlabel("Re λ (τ)")
    ax_plane.set_ylabel("Im λ")
    ax_plane.set_title(f"agent {locus.label}: eigenvalues as alpha varies")
    ax_plane.grid(alpha=0.25)
    symbol = rf"$\alpha_{{{locus.label}}}$ (deg)"
    if ev.shape[1] and colorbar is None:
        colorbar = ax_plane.figure.colorbar(sc, ax=ax_plane, label=symbol)
    elif ev.shape[1]:
        colorbar.update_normal(sc)
        colorbar.set_label(symbol)
    ax_re.plot(np.degrees(alphas), locus.max_real, color="tab:blue", lw=1.5)
    ax_re.axhline(0.0, color="0.4", lw=0.8)
    for e in locus.events:
        style = "--" if e.kind == "stability_change" else ":"
        ax_re.axvline(math.degrees(e.alpha), color="tab:red", ls=style, lw=1)
    if current is not None:
        ax_re.axvline(math.degrees(current), color="r", lw=0.8, alpha=0.5)
    ax_re.set_yscale("symlog", linthresh=1.0)
    ax_re.yaxis.set_major_formatter(ticker.FuncFormatter(_plain_number))
    ax_re.set_xlabel(symbol)
    ax_re.set_ylabel("max Re λ (τ)")
    ax_re.set_title(
        f"{locus.kind}" + ("" if locus.k is None else f" k={locus.k}") + ": stable below 0"
    )
    ax_re.grid(alpha=0.25)
    return colorbar


def save_alpha_locus(locus: AlphaLocus, path, current: float | None = None) -> pathlib.Path:
    """Write `plot_alpha_locus` (two panels) to a PNG file.

    The margins are fixed, not computed by a layout engine (whose pass cost more
    than drawing this figure, which stability reports write once per branch agent):
    they leave room for tick labels of up to five characters, which the robust
    limits of the left panel and the plain labels of the right one keep to.
    """
    return alpha_locus_writer()(locus, path, current)


def alpha_locus_writer():
    """A `save_alpha_locus` that draws every locus it is given into one reused figure.

    Returns a function ``write(locus, path, current=None) -> Path`` that writes the
    same image as `save_alpha_locus` (a test compares the pixels) at about two thirds
    of its cost: the figure, its axes, their ticks and the colour bar are made once
    and only the data artists are replaced. For writing many loci, as a stability
    report does; not for use from two threads at once.

    Examples
    --------
    >>> import math, tempfile, pathlib
    >>> from cbopt import cb_system
    >>> from cbopt.continuation import sweep_alpha
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> write = alpha_locus_writer()
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     paths = [write(sweep_alpha(s, 4, [0.2 * j, 0.2 * j + 1, 3.0]), f"{tmp}/l{j}.png")
    ...              for j in range(2)]
    ...     [p.stat().st_size > 0 for p in paths]
    [True, True]
    """
    state: dict = {}

    def write(locus: AlphaLocus, path, current: float | None = None) -> pathlib.Path:
        ev = _plotted(locus)
        has_bar = bool(ev.shape[1])
        # a new figure on first use, for a colour bar to add or drop, and around a locus
        # with too few values for robust limits (matplotlib's autoscaling then decides)
        degenerate = np.isfinite(ev).sum() < _ROBUST_MIN
        if degenerate or state.get("has_bar") is not has_bar:
            fig = Figure(figsize=(10, 4))
            FigureCanvasAgg(fig)
            fig.subplots_adjust(left=0.065, right=0.985, bottom=0.13, top=0.92, wspace=0.33)
            state.update(fig=fig, axes=tuple(fig.subplots(1, 2)), bar=None, has_bar=has_bar)
        state["axes"][1].set_yscale("linear")  # as a new axes: the data come before the scale
        for ax in state["axes"]:  # back to a new axes' state: no data, limits (0, 1), autoscaled
            for artist in [*ax.lines, *ax.collections]:
                artist.remove()
            if ax.legend_ is not None:
                ax.legend_.remove()
            ax.relim()
            ax.set_xlim(0.0, 1.0)
            ax.set_ylim(0.0, 1.0)
            ax.set_autoscale_on(True)
        state["bar"] = _draw_locus(locus, state["axes"], current, state["bar"])
        if degenerate:
            state["has_bar"] = None
        return _save(state["fig"], path)

    return write


def plot_phase_portrait(portrait: dict, ax: Axes, title: str | None = None) -> Axes:
    """Phase portrait of a branch agent with alpha_b = +-pi/2 (paper Figs 3 and 4).

    ``portrait`` is the dict of `cbopt.periodic.phase_portrait`: direction field
    (grey), orbits (coloured; librations closed, rotations winding in theta),
    nullclines (theta' = 0 red dashed, rho_tilde' = 0 blue dashed), the E = 0
    separatrix (dotted) and the centre (star).
    """
    th, rh = np.asarray(portrait["theta"]), np.asarray(portrait["rho_tilde"])
    tt, rr = np.meshgrid(th, rh)
    dth, drh = np.asarray(portrait["dtheta"]), np.asarray(portrait["drho"])
    # direction field scaled to the axes' aspect so arrows show true directions
    sx, sy = np.ptp(th), np.ptp(rh)
    u, v = dth / sx, drh / sy
    norm = np.hypot(u, v) + 1e-300
    cell = 0.4 / len(th)  # arrow length as a fraction of the axes
    ax.quiver(
        tt,
        rr,
        u / norm * sx * cell,
        v / norm * sy * cell,
        color="0.7",
        angles="xy",
        pivot="mid",
        scale_units="xy",
        scale=1.0,
        width=0.0028,
    )
    for orbit in portrait.get("orbits", ()):
        theta = np.asarray(orbit.theta, dtype=float).copy()
        rho = np.asarray(orbit.rho_tilde, dtype=float).copy()
        jumps = np.nonzero(np.abs(np.diff(theta)) > np.pi)[0]
        theta, rho = np.insert(theta, jumps + 1, np.nan), np.insert(rho, jumps + 1, np.nan)
        ax.plot(theta, rho, lw=1.3, label=f"{orbit.kind}, E = {orbit.energy:.3g}")
    null = portrait["nullclines"]
    ax.plot(
        null["theta_dot_zero"]["theta"],
        null["theta_dot_zero"]["rho_tilde"],
        color="tab:red",
        ls="--",
        lw=1.4,
        label=r"$\theta' = 0$",
    )
    for k, x in enumerate(null["rho_dot_zero"]):
        ax.axvline(
            x, color="tab:blue", ls="--", lw=1.2, label=r"$\tilde\rho' = 0$" if k == 0 else None
        )
    sep = portrait.get("separatrix")
    if sep is not None:
        ax.plot(sep["theta"], sep["rho_tilde"], color="k", ls=":", lw=1.2, label="E = 0")
    c = portrait.get("centre")
    if c is not None:
        ax.plot(c.theta, c.rho_tilde, "k*", ms=11, label="centre")
    ax.set_xlim(th.min(), th.max())
    ax.set_ylim(rh.min(), rh.max())
    ax.set_xlabel(r"$\theta_{1n}$ (rad)")
    ax.set_ylabel(r"$\tilde\rho_{n1}$")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    if title:
        ax.set_title(title)
    return ax


def save_phase_portrait(portrait: dict, path, title: str | None = None) -> pathlib.Path:
    """Write `plot_phase_portrait` to a PNG file."""
    fig, ax = _figure((7.2, 4.5))
    plot_phase_portrait(portrait, ax, title)
    return _save(fig, path)


def _plain_number(value: float, _pos=None) -> str:
    """Tick label ``100``, ``1``, ``−10`` (symlog's default is mathtext ``10^2``)."""
    text = f"{value:g}"
    return text.replace("-", "\N{MINUS SIGN}") if mpl.rcParams["axes.unicode_minus"] else text


def _robust_limits(ax: Axes, values: np.ndarray) -> None:
    """Axis limits from the central 90 % of finite values (loci blow up where
    a rho_tilde -> 0 at the existence boundary)."""
    v = values[np.isfinite(values)]
    if v.size < _ROBUST_MIN:
        return
    for get, part in ((ax.set_xlim, v.real), (ax.set_ylim, v.imag)):
        lo, hi = np.quantile(part, [0.05, 0.95])
        pad = 0.25 * max(hi - lo, 0.5)
        get(min(lo - pad, -0.1), max(hi + pad, 0.1))


def _colors(k: int):
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    return [cmap(i % 10) for i in range(k)]


def _pad(ax: Axes) -> None:
    x0, x1 = ax.get_xlim()
    span = max(x1 - x0, 0.5)
    ax.set_xlim(min(x0, -0.1 * span), max(x1, 0.1 * span))
