"""Study figures: categorical outcome maps, stability maps, histograms, loss matrices.

Inputs are plain arrays (one entry per case); several cases in one map cell
(e.g. different seeds) are summarised by the most frequent category or the
median value. Points that fill a full grid are drawn as cells, anything else
as a scatter. A closed-form boundary ``f(x, y) = 0`` can be overlaid. Every
function builds a `matplotlib.figure.Figure` directly and returns the written path.
"""

from __future__ import annotations

import pathlib
from collections import Counter
from collections.abc import Callable, Mapping, Sequence

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import BoundaryNorm, ListedColormap
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Patch

from ..stats import wilson_interval
from ._style import save_figure

__all__ = [
    "CATEGORY_COLORS",
    "Boundary",
    "category_colors",
    "plot_category_map",
    "save_category_map",
    "save_histogram",
    "save_line",
    "save_loss_matrix",
    "save_stability_map",
]

CATEGORY_COLORS = {
    "rectilinear": "#1f77b4",
    "circling": "#2ca02c",
    "pure_shape": "#ff7f0e",
    "periodic": "#9467bd",
    "collision": "#d62728",
    "undetermined": "#7f7f7f",
    "stable": "#2ca02c",
    "unstable": "#d62728",
    "marginal": "#e6c200",
    "absent": "#d9d9d9",
    "failed": "#000000",
    "pending": "#ffffff",
}
_EXTRA = ("#17becf", "#bcbd22", "#e377c2", "#8c564b", "#aec7e8", "#98df8a", "#ffbb78")
Boundary = tuple[Callable[[np.ndarray, np.ndarray], np.ndarray], str]


def _figure(size=(6.0, 4.6), ncols: int = 1) -> tuple[Figure, list[Axes]]:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, [fig.add_subplot(1, ncols, i + 1) for i in range(ncols)]


def _save(fig: Figure, path) -> pathlib.Path:
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path)


def category_colors(categories: Sequence[str]) -> dict[str, str]:
    """A fixed colour per known category (outcome kinds, verdicts), others cycled."""
    extra = iter(_EXTRA * (1 + len(categories) // len(_EXTRA)))
    return {c: CATEGORY_COLORS.get(c) or next(extra) for c in categories}


def _grid(x: np.ndarray, y: np.ndarray):
    ux, uy = np.unique(x), np.unique(y)
    pairs = {(a, b) for a, b in zip(x.tolist(), y.tolist(), strict=True)}
    full = len(pairs) == ux.size * uy.size and ux.size > 1 and uy.size > 1
    return full, ux, uy


def _edges(centers: np.ndarray) -> np.ndarray:
    if centers.size == 1:
        return np.array([centers[0] - 0.5, centers[0] + 0.5])
    mid = 0.5 * (centers[1:] + centers[:-1])
    return np.concatenate([[2 * centers[0] - mid[0]], mid, [2 * centers[-1] - mid[-1]]])


def _cells(x, y, values, reduce) -> dict:
    groups: dict = {}
    for a, b, v in zip(x.tolist(), y.tolist(), values, strict=True):
        groups.setdefault((a, b), []).append(v)
    return {k: reduce(v) for k, v in groups.items()}


def _mode(values: list) -> str:
    return Counter(values).most_common(1)[0][0]


def _median(values: list) -> float:
    finite = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(finite)) if finite else np.nan


def _overlay(ax: Axes, boundary: Boundary | None, handles: list) -> None:
    if boundary is None:
        return
    f, label = boundary
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    gx, gy = np.meshgrid(np.linspace(x0, x1, 400), np.linspace(y0, y1, 400))
    ax.contour(gx, gy, f(gx, gy), levels=[0.0], colors="k", linewidths=1.6)
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    handles.append(Line2D([], [], color="k", lw=1.6, label=label))


def plot_category_map(
    ax: Axes,
    x: Sequence[float],
    y: Sequence[float],
    values: Sequence[str],
    *,
    categories: Sequence[str] | None = None,
    boundary: Boundary | None = None,
) -> list:
    """Draw a categorical map on `ax`; returns legend handles."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    values = [str(v) for v in values]
    cats = list(categories) if categories else sorted(set(values), key=values.index)
    cats += [v for v in dict.fromkeys(values) if v not in cats]
    colors = category_colors(cats)
    code = {c: i for i, c in enumerate(cats)}
    cells = _cells(x, y, values, _mode)
    full, ux, uy = _grid(x, y)
    if full:
        z = np.full((uy.size, ux.size), np.nan)
        for (a, b), v in cells.items():
            z[np.searchsorted(uy, b), np.searchsorted(ux, a)] = code[v]
        cmap = ListedColormap([colors[c] for c in cats])
        norm = BoundaryNorm(np.arange(len(cats) + 1) - 0.5, len(cats))
        ax.pcolormesh(_edges(ux), _edges(uy), z, cmap=cmap, norm=norm)
    else:
        pts = np.array(list(cells))
        ax.scatter(
            pts[:, 0], pts[:, 1], c=[colors[v] for v in cells.values()], s=18, edgecolors="none"
        )
    present = [c for c in cats if c in set(cells.values())]
    handles = [Patch(facecolor=colors[c], edgecolor="0.5", label=c) for c in present]
    _overlay(ax, boundary, handles)
    return handles


def save_category_map(
    x: Sequence[float],
    y: Sequence[float],
    values: Sequence[str],
    path,
    *,
    xlabel: str = "x",
    ylabel: str = "y",
    title: str = "",
    categories: Sequence[str] | None = None,
    boundary: Boundary | None = None,
) -> pathlib.Path:
    """Write a categorical map (outcome kinds, verdicts) over two swept parameters.

    Examples
    --------
    >>> x, y = [0, 1, 0, 1], [0, 0, 1, 1]
    >>> save_category_map(x, y, ["a", "b", "b", "a"], "map.png")  # doctest: +SKIP
    """
    fig, (ax,) = _figure()
    handles = plot_category_map(ax, x, y, values, categories=categories, boundary=boundary)
    ax.set(xlabel=xlabel, ylabel=ylabel, title=title)
    ax.legend(
        handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, frameon=False
    )
    return _save(fig, path)


def save_stability_map(
    x: Sequence[float],
    y: Sequence[float],
    verdicts: Sequence[str],
    max_real: Sequence[float | None],
    path,
    *,
    xlabel: str = "x",
    ylabel: str = "y",
    title: str = "",
    boundary: Boundary | None = None,
) -> pathlib.Path:
    """Write a two-panel stability map: verdict, and the largest real part (tau).

    The right panel uses a diverging colour map centred on zero (blue stable,
    red unstable); absent equilibria are blank.
    """
    fig, (ax0, ax1) = _figure((11.0, 4.6), ncols=2)
    cats = ["stable", "marginal", "unstable", "absent"]
    handles = plot_category_map(ax0, x, y, verdicts, categories=cats, boundary=boundary)
    ax0.set(xlabel=xlabel, ylabel=ylabel, title=f"{title}: verdict" if title else "verdict")
    ax0.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.14),
        ncol=3,
        fontsize=7,
        frameon=False,
    )
    xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    vals = [np.nan if v is None else float(v) for v in max_real]
    cells = _cells(xa, ya, vals, _median)
    full, ux, uy = _grid(xa, ya)
    finite = np.array([v for v in cells.values() if np.isfinite(v)])
    lim = float(np.quantile(np.abs(finite), 0.95)) if finite.size else 1.0
    lim = lim or 1.0
    if full:
        z = np.full((uy.size, ux.size), np.nan)
        for (a, b), v in cells.items():
            z[np.searchsorted(uy, b), np.searchsorted(ux, a)] = v
        art = ax1.pcolormesh(_edges(ux), _edges(uy), z, cmap="RdBu_r", vmin=-lim, vmax=lim)
    else:
        pts = np.array(list(cells))
        art = ax1.scatter(
            pts[:, 0], pts[:, 1], c=list(cells.values()), cmap="RdBu_r", vmin=-lim, vmax=lim, s=18
        )
    fig.colorbar(art, ax=ax1, label="max Re λ (tau), clipped")
    extra: list = []
    _overlay(ax1, boundary, extra)
    ax1.set(xlabel=xlabel, ylabel=ylabel, title="largest real part of the spectrum")
    return _save(fig, path)


def save_histogram(
    groups: Mapping[str, Mapping[str, int]],
    path,
    *,
    title: str = "",
    xlabel: str = "outcome",
    categories: Sequence[str] | None = None,
) -> pathlib.Path:
    """Write a bar chart of category counts, one bar group per entry of `groups`.

    `groups` maps a group name (a part) to ``{category: count}``; bars show
    fractions, labelled with the counts, with their 95 % Wilson intervals as
    error bars (`cbopt.stats.wilson_interval`).
    """
    cats = list(categories or [])
    for counts in groups.values():
        cats += [c for c in counts if c not in cats]
    colors = category_colors(cats)
    fig, (ax,) = _figure((max(5.0, 1.2 * len(cats) * max(1, len(groups)) ** 0.5 + 2), 4.2))
    width = 0.8 / max(1, len(groups))
    for g, (name, counts) in enumerate(groups.items()):
        total = sum(counts.values()) or 1
        pos = np.arange(len(cats)) + (g - (len(groups) - 1) / 2) * width
        frac = [counts.get(c, 0) / total for c in cats]
        bars = ax.bar(
            pos,
            frac,
            width,
            color=[colors[c] for c in cats],
            edgecolor="k",
            hatch=["", "//", "..", "xx"][g % 4],
            label=f"{name} (n = {total})",
        )
        ax.bar_label(bars, [str(counts.get(c, 0)) for c in cats], fontsize=7, padding=6)
        if sum(counts.values()):
            ci = np.array([wilson_interval(counts.get(c, 0), total) for c in cats]).T
            err = np.clip([np.asarray(frac) - ci[0], ci[1] - np.asarray(frac)], 0.0, None)
            ax.errorbar(pos, frac, yerr=err, fmt="none", ecolor="k", elinewidth=1, capsize=3)
    ax.set_xticks(np.arange(len(cats)), cats, rotation=20)
    ax.set(ylabel="fraction of cases (95 % Wilson interval)", xlabel=xlabel, title=title,
           ylim=(0, 1.15))  # fmt: skip
    if len(groups) > 1:
        ax.legend(fontsize=8)
    return _save(fig, path)


def save_loss_matrix(
    lost: Sequence[str],
    agents: Sequence[str],
    fraction: np.ndarray,
    path,
    *,
    title: str = "agent loss",
    runs: Sequence[int] | None = None,
) -> pathlib.Path:
    """Write a matrix: row = lost agent, column = agent, value = fraction changed.

    NaN entries (the lost agent itself) are hatched grey. With `runs` (the number of
    runs behind each row) every cell also shows its 95 % Wilson interval.
    """
    frac = np.asarray(fraction, dtype=float)
    wide = 1.6 if runs is not None else 1.0
    fig, (ax,) = _figure((1.0 + 0.7 * wide * len(agents) + 1.5, 1.0 + 0.6 * wide * len(lost)))
    ax.set_facecolor("0.85")
    art = ax.imshow(np.ma.masked_invalid(frac), cmap="viridis", vmin=0, vmax=1, aspect="auto")
    for i in range(frac.shape[0]):
        for j in range(frac.shape[1]):
            text = "lost" if np.isnan(frac[i, j]) else f"{frac[i, j]:.2f}"
            if runs is not None and not np.isnan(frac[i, j]):
                lo, hi = wilson_interval(round(frac[i, j] * runs[i]), runs[i])
                text += f"\n[{lo:.2f}, {hi:.2f}]"
            ax.text(
                j,
                i,
                text,
                ha="center",
                va="center",
                fontsize=8,
                color="k" if np.isnan(frac[i, j]) or frac[i, j] > 0.5 else "w",
            )
    ax.set_xticks(range(len(agents)), [str(a) for a in agents])
    rows = [str(a) if runs is None else f"{a} (n = {runs[i]})" for i, a in enumerate(lost)]
    ax.set_yticks(range(len(lost)), rows)
    ax.set(xlabel="agent", ylabel="lost agent", title=title)
    fig.colorbar(art, ax=ax, label="fraction of runs changed")
    return _save(fig, path)


def save_line(xs, ys, path, *, title: str = "", xlabel: str = "", ylabel: str = ""):
    """Write a line plot with markers of one metric against one parameter."""
    fig, (ax,) = _figure((6.0, 4.0))
    ax.plot(xs, ys, "o-", color="tab:blue", lw=1.5, ms=5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return _save(fig, path)
