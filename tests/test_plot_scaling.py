"""Run figures that scale: agent legend or colour bar, the labelling rule, light arcs.

Checks: up to 20 agents the legend names every agent with its path's colour and
every agent is labelled; beyond, every k-th agent (k = ceil(n / 20)) is labelled
and a colour bar maps colours to agents, ticked at the labelled ones; above 20
agents the pursuit arcs are one light collection joining each agent to its target.
"""

import math

import numpy as np
import pytest
from matplotlib.collections import LineCollection
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from cbopt import cb_system, random_graph
from cbopt.plotting import plot_trajectory
from cbopt.trajectory import Trajectory


def synthetic(n, seed=0, samples=30):
    """A run of n agents on straight random paths (figures need no dynamics)."""
    rng = np.random.default_rng(seed)
    graph = random_graph(n, 3, rng)
    system = cb_system(graph, [0.5] * n)
    t = np.linspace(0.0, 1.0, samples)
    start, velocity = rng.normal(size=(n, 2)) * 5, rng.normal(size=(n, 2))
    xy = start[None] + t[:, None, None] * velocity[None]
    phi = np.broadcast_to(np.arctan2(velocity[:, 1], velocity[:, 0]), (samples, n))
    states = np.concatenate([xy, phi[..., None]], axis=2)
    return Trajectory(system, t, states, "success", "synthetic")


def paths(ax):
    return [line for line in ax.lines if line.get_gid() == "path"]


@pytest.mark.parametrize("n", [4, 9, 20])
def test_every_agent_labelled_and_in_the_legend(n):
    traj = synthetic(n)
    ax = plot_trajectory(traj, Figure().subplots())
    labels = [str(lab) for lab in traj.graph.labels]
    assert [t.get_text() for t in ax.texts] == labels
    legend = ax.get_legend()
    entries = dict(zip((t.get_text() for t in legend.texts), legend.legend_handles, strict=True))
    g = traj.graph
    for i, line in enumerate(paths(ax)):
        key = f"{g.label(i)} → {g.label(g.targets[i])}"
        assert to_rgba(entries[key].get_color()) == to_rgba(line.get_color())
    assert len(ax.figure.axes) == 1  # no colour bar


@pytest.mark.parametrize("n", [21, 57, 100])
def test_beyond_20_every_kth_agent_and_a_colour_bar(n):
    traj = synthetic(n)
    fig = Figure()
    ax = plot_trajectory(traj, fig.subplots())
    k = math.ceil(n / 20)
    shown = [str(traj.graph.labels[i]) for i in range(0, n, k)]
    assert [t.get_text() for t in ax.texts] == shown and len(shown) <= 20
    (bar,) = [a for a in fig.axes if a is not ax]
    ticks = bar.get_yticks()
    assert np.array_equal(ticks, np.arange(0, n, k))
    assert [t.get_text() for t in bar.get_yticklabels()] == shown
    # the colour bar's colour at agent i is agent i's path colour
    colorbar = bar._colorbar
    for i in range(n):
        colour = colorbar.cmap(colorbar.norm(i))
        assert np.allclose(colour, to_rgba(paths(ax)[i].get_color()))


def test_light_arcs_join_each_agent_to_its_target():
    traj = synthetic(100)
    ax = plot_trajectory(traj, Figure().subplots())
    (arcs,) = [c for c in ax.collections if c.get_gid() == "pursuit"]
    assert isinstance(arcs, LineCollection) and arcs.get_alpha() <= 0.4
    assert max(arcs.get_linewidths()) < 0.5
    final = traj.positions[-1]
    segments = np.array(arcs.get_segments())
    assert np.allclose(segments[:, 0], final)
    assert np.allclose(segments[:, 1], final[np.asarray(traj.graph.targets)])
    assert not ax.patches  # no per-agent arrows at 100 agents


def test_labels_of_agents_ending_together_are_stacked():
    traj = synthetic(5)
    states = np.array(traj.states)
    states[-1, 1, :2] = states[-1, 0, :2] + 1e-3  # agents 1 and 2 end together
    close = Trajectory(traj.system, traj.time, states, "success", "synthetic")
    fig = Figure()
    ax = plot_trajectory(close, fig.subplots())
    fig.canvas.draw()
    offsets = [np.hypot(*t.xyann) for t in ax.texts]
    assert offsets[1] > offsets[0] + 5  # points: the second label sits further out
