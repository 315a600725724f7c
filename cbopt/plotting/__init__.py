"""Figures: the only part of cbopt that imports matplotlib (Agg, no screen needed).

`cbopt.plotting.trajectories` draws runs (paper Fig 2 style) and
`cbopt.plotting.animation` writes GIF animations of them;
`cbopt.plotting.analysis` draws eigenvalue planes, alpha-loci and phase portraits
(paper Figs 3 and 4); `cbopt.plotting.maps` the study figures and
`cbopt.plotting.steering` the placement and steering figures.

The names below are loaded on first use (PEP 562): ``from cbopt.plotting import
animate_trajectory`` imports matplotlib but not the steering figures' python-control.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from .._lazy import lazy_names

_NAMES = {
    "analysis": (
        "alpha_locus_writer",
        "plot_alpha_locus",
        "plot_eigenvalue_plane",
        "plot_phase_portrait",
        "save_alpha_locus",
        "save_eigenvalue_plane",
        "save_phase_portrait",
    ),
    "animation": ("animate_trajectory",),
    "_style": ("background_png",),
    "maps": (
        "plot_category_map",
        "save_category_map",
        "save_histogram",
        "save_line",
        "save_loss_matrix",
        "save_stability_map",
    ),
    "steering": (
        "feedback_demo",
        "plot_feedback",
        "plot_steering",
        "save_feedback_figure",
        "save_steering_figure",
        "transient_demo",
    ),
    "trajectories": (
        "MANY_AGENTS",
        "fig2_panel",
        "plot_shape",
        "plot_trajectory",
        "save_trajectory_figure",
    ),
}
__getattr__, __dir__, __all__ = lazy_names(__name__, _NAMES)


if TYPE_CHECKING:
    from ._style import background_png as background_png
    from .analysis import alpha_locus_writer as alpha_locus_writer
    from .analysis import plot_alpha_locus as plot_alpha_locus
    from .analysis import plot_eigenvalue_plane as plot_eigenvalue_plane
    from .analysis import plot_phase_portrait as plot_phase_portrait
    from .analysis import save_alpha_locus as save_alpha_locus
    from .analysis import save_eigenvalue_plane as save_eigenvalue_plane
    from .analysis import save_phase_portrait as save_phase_portrait
    from .animation import animate_trajectory as animate_trajectory
    from .maps import plot_category_map as plot_category_map
    from .maps import save_category_map as save_category_map
    from .maps import save_histogram as save_histogram
    from .maps import save_line as save_line
    from .maps import save_loss_matrix as save_loss_matrix
    from .maps import save_stability_map as save_stability_map
    from .steering import feedback_demo as feedback_demo
    from .steering import plot_feedback as plot_feedback
    from .steering import plot_steering as plot_steering
    from .steering import save_feedback_figure as save_feedback_figure
    from .steering import save_steering_figure as save_steering_figure
    from .steering import transient_demo as transient_demo
    from .trajectories import MANY_AGENTS as MANY_AGENTS
    from .trajectories import fig2_panel as fig2_panel
    from .trajectories import plot_shape as plot_shape
    from .trajectories import plot_trajectory as plot_trajectory
    from .trajectories import save_trajectory_figure as save_trajectory_figure
