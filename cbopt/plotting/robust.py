"""Figures of a robustness study: outcome fractions vs noise, lag error distributions.

Inputs are the per-level summaries of `cbopt.robust.study.by_level`.
"""

from __future__ import annotations

import pathlib

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ._style import save_figure

__all__ = ["robust_figures"]


def robust_figures(levels: list[dict], folder: pathlib.Path, name: str) -> list[pathlib.Path]:
    """Write ``<name>_fractions.png`` and ``<name>_lag_errors.png``; return their paths."""
    noise = np.array([lv["noise"] for lv in levels])
    fig = Figure(figsize=(5.0, 3.4))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.13, 0.15, 0.82, 0.75))
    for key, label in (("within", "all agents hold"), ("collided", "collision")):
        f = np.array([lv[key]["fraction"] for lv in levels])
        lo = np.array([lv[key]["low"] for lv in levels])
        hi = np.array([lv[key]["high"] for lv in levels])
        ax.errorbar(noise, f, yerr=[f - lo, hi - f], marker="o", capsize=3, label=label)
    ax.set(
        xlabel="bearing noise σ (rad)", ylabel="fraction of runs (95 % Wilson)", ylim=(-0.05, 1.05)
    )
    ax.set_title(f"{name}: outcomes vs noise")
    ax.legend(loc="center right", fontsize=8)
    paths = [save_figure(fig, folder / f"{name}_fractions.png")]
    fig = Figure(figsize=(5.0, 3.4))
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0.13, 0.15, 0.82, 0.75))
    data = [np.asarray(lv["lag_errors"], dtype=float) for lv in levels]
    ax.boxplot(data, positions=np.arange(len(levels)), widths=0.5)
    ax.set_xticks(np.arange(len(levels)), [f"{v:.3g}" for v in noise])
    ax.set(xlabel="bearing noise σ (rad)", ylabel="worst lag error per run (rad)")
    ax.set_title(f"{name}: lag error distribution")
    paths.append(save_figure(fig, folder / f"{name}_lag_errors.png"))
    return paths
