"""Figures: the only part of cbopt that imports matplotlib (Agg, no screen needed).

`cbopt.plotting.trajectories` draws runs (paper Fig 2 style) and
`cbopt.plotting.animation` writes GIF animations of them;
`cbopt.plotting.analysis` draws eigenvalue planes, alpha-loci and phase portraits
(paper Figs 3 and 4).
"""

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
