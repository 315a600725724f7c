"""Tests for cbopt.plotting: figures and GIFs of real simulated runs."""

from __future__ import annotations

import pathlib

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from PIL import Image

from cbopt import cb_system, classify, cycle, random_state, simulate
from cbopt.plotting import (
    animate_trajectory,
    fig2_panel,
    plot_shape,
    plot_trajectory,
    save_trajectory_figure,
)

FIG2B = ("1>2,2>3,3>1,4>1", [np.pi / 3, np.pi / 4, 5 * np.pi / 12, np.pi / 6])


def _run(spec, alpha, t_end, samples, seed=0):
    s = cb_system(spec, alpha)
    return simulate(s, random_state(s.graph, seed=seed), np.linspace(0.0, t_end, samples))


@pytest.fixture(scope="module")
def circling():
    """The paper's Fig 2b: a 3-cycle with one branch agent, circling."""
    return _run(*FIG2B, 60.0, 601)


@pytest.fixture(scope="module")
def named():
    """String labels, one branch agent."""
    return _run("a>b,b>a,c>a", [1.0, 2.5, 0.5], 20.0, 201, seed=3)


@pytest.fixture(scope="module")
def collided():
    """Mutual pursuit with cos(a1) + cos(a2) > 0 contracts and collides."""
    traj = _run("1>2,2>1", [0.2, 0.3], 30.0, 301, seed=1)
    assert traj.status == "collision"
    return traj


@pytest.fixture(scope="module")
def many():
    traj = simulate(
        cb_system(cycle(200), [1.4] * 200),
        random_state(cycle(200), seed=0),
        np.linspace(0.0, 10.0, 101),
    )
    assert traj.status == "success"
    return traj


def _axes() -> plt.Axes:
    return Figure().subplots()


def _paths(ax):
    return [line for line in ax.lines if line.get_gid() == "path"]


def _png(path: pathlib.Path) -> Image.Image:
    assert path.is_file() and path.stat().st_size > 0
    image = Image.open(path)
    image.verify()
    return Image.open(path)


# ------------------------------------------------------------- plot_trajectory
def test_one_path_per_agent_equal_to_positions(circling):
    ax = plot_trajectory(circling, _axes())
    paths = _paths(ax)
    assert len(paths) == circling.graph.n
    for i, line in enumerate(paths):
        np.testing.assert_array_equal(line.get_xdata(), circling.positions[:, i, 0])
        np.testing.assert_array_equal(line.get_ydata(), circling.positions[:, i, 1])


def test_cycle_solid_branch_dashed_distinct_colours(circling):
    paths = _paths(plot_trajectory(circling, _axes()))
    styles = [line.get_linestyle() for line in paths]
    assert styles[:3] == ["-"] * 3
    assert styles[3] == "--"
    colours = {to_rgba(line.get_color()) for line in paths}
    assert len(colours) == circling.graph.n


def test_labels_are_graph_labels(circling, named):
    for traj in (circling, named):
        ax = plot_trajectory(traj, _axes())
        assert [t.get_text() for t in ax.texts] == [str(lab) for lab in traj.graph.labels]
    assert [t.get_text() for t in plot_trajectory(named, _axes()).texts] == ["a", "b", "c"]


def test_labels_sit_at_final_positions(circling):
    ax = plot_trajectory(circling, _axes())
    for text, p in zip(ax.texts, circling.positions[-1], strict=True):
        np.testing.assert_allclose(text.xy, p)


def test_arrows_one_heading_and_one_pursuit_per_agent(circling):
    ax = plot_trajectory(circling, _axes())
    gids = [p.get_gid() for p in ax.patches]
    assert gids.count("heading") == gids.count("pursuit") == circling.graph.n
    bare = plot_trajectory(circling, _axes(), arrows=False, legend=False)
    assert not bare.patches
    assert bare.get_legend() is None


def test_tail_draws_only_last_time_units(circling):
    ax = plot_trajectory(circling, _axes(), tail=10.0)
    keep = circling.time >= circling.t_final - 10.0
    for i, line in enumerate(_paths(ax)):
        np.testing.assert_array_equal(line.get_xdata(), circling.positions[keep, i, 0])
    with pytest.raises(ValueError, match="tail"):
        plot_trajectory(circling, _axes(), tail=0.0)


def test_axes_labels_aspect_and_title(circling):
    outcome = classify(circling)
    ax = plot_trajectory(circling, _axes(), title="Fig 2b", outcome=outcome)
    assert (ax.get_xlabel(), ax.get_ylabel()) == ("x", "y")
    assert ax.get_aspect() == 1.0
    assert ax.get_title() == f"Fig 2b — {outcome.kind}"
    assert not [line for line in ax.lines if line.get_gid() == "collision"]


def test_collision_marked_with_red_x(collided):
    ax = plot_trajectory(collided, _axes(), outcome=classify(collided))
    (marker,) = [line for line in ax.lines if line.get_gid() == "collision"]
    assert marker.get_marker() == "x"
    assert to_rgba(marker.get_color()) == to_rgba("red")
    i, j = (collided.graph.index(a) for a in collided.collision.agents)
    expected = 0.5 * (collided.positions[-1, i] + collided.positions[-1, j])
    np.testing.assert_allclose(np.ravel(marker.get_xydata()), expected)
    title = ax.get_title()
    assert "collision" in title and title.count("collision") == 1
    assert f"{collided.collision.time:.3g}" in title


def test_many_agents_quick_and_plain(many):
    ax = plot_trajectory(many, _axes())
    ax.figure.canvas.draw()
    assert len(_paths(ax)) == 200
    # every 10th agent labelled (at most 20 labels), no per-agent patches (issue 15)
    assert [t.get_text() for t in ax.texts] == [str(k) for k in range(1, 201, 10)]
    assert not ax.patches
    # one line per agent; start markers, end markers and the light arcs one collection each
    assert len(ax.lines) == 200 and len(ax.collections) <= 3
    assert all(line.get_linewidth() < 1.0 for line in _paths(ax))


# -------------------------------------------------------------------- saving
def test_save_trajectory_figure_png(circling, tmp_path):
    before = plt.get_fignums()
    out = save_trajectory_figure(circling, tmp_path / "deep" / "dir" / "fig", title="b")
    assert out == tmp_path / "deep" / "dir" / "fig.png"
    image = _png(out)
    assert image.format == "PNG"
    assert image.size == (1050, 825)  # (7, 5.5) inches at 150 dpi
    assert plt.get_fignums() == before


def test_save_many_agents(many, tmp_path):
    out = save_trajectory_figure(many, tmp_path / "many.png")
    assert _png(out).format == "PNG"


def test_save_rejects_unknown_suffix(circling, tmp_path):
    with pytest.raises(ValueError, match=r"\.png"):
        save_trajectory_figure(circling, tmp_path / "fig.jpeg")


# ---------------------------------------------------------------- plot_shape
def test_plot_shape_two_axes(circling):
    ax = plot_shape(circling, Figure().subplots(2, 1, sharex=True))
    ax_rho, ax_dev = ax.figure.axes
    assert ax is ax_rho
    assert len(ax_rho.lines) == len(ax_dev.lines) == circling.graph.n
    for i, line in enumerate(ax_rho.lines):
        np.testing.assert_array_equal(line.get_ydata(), circling.rho[:, i])
    dev = np.abs(circling.kappa - np.asarray(circling.system.alpha))
    dev = np.minimum(dev, 2 * np.pi - dev)
    for i, line in enumerate(ax_dev.lines):
        np.testing.assert_allclose(line.get_ydata(), np.maximum(dev[:, i], 1e-16), atol=1e-12)
    assert ax_dev.get_yscale() == "log"  # from O(1) down to the solver tolerance
    spread = circling.rho.max() / circling.rho.min()
    assert ax_rho.get_yscale() == ("log" if spread > 100 else "linear")


def test_plot_shape_twin_axes(named):
    fig = Figure()
    ax = plot_shape(named, fig.subplots())
    assert len(fig.axes) == 2
    assert len(ax.lines) == named.graph.n


def test_plot_shape_marks_collision(collided):
    ax = plot_shape(collided, Figure().subplots(2, 1))
    assert any(np.allclose(line.get_xdata(), collided.collision.time) for line in ax.lines)


# ----------------------------------------------------------------- animation
@pytest.mark.parametrize("frames", [1, 7])
def test_animate_gif_frame_count(circling, tmp_path, frames):
    before = plt.get_fignums()
    out = animate_trajectory(circling, tmp_path / "anim.gif", frames=frames, fps=10, tail=10.0)
    image = _png(out)
    assert image.format == "GIF"
    assert image.n_frames == frames
    assert image.size == (400, 400)  # (5, 5) inches at 80 dpi
    assert plt.get_fignums() == before


def test_animate_more_frames_than_samples(collided, tmp_path):
    short = _run("1>2,2>3,3>1", [1.0, 1.0, 1.0], 2.0, 5)
    for traj, name in ((short, "short"), (collided, "collided")):
        out = animate_trajectory(traj, tmp_path / name, frames=7)
        assert out.suffix == ".gif"
        assert _png(out).n_frames == 7


def test_animate_many_agents(many, tmp_path):
    assert _png(animate_trajectory(many, tmp_path / "many.gif", frames=3)).n_frames == 3


def test_animate_rejects_bad_input(circling, tmp_path):
    with pytest.raises(ValueError, match="frames"):
        animate_trajectory(circling, tmp_path / "a.gif", frames=0)
    with pytest.raises(ValueError, match="fps"):
        animate_trajectory(circling, tmp_path / "a.gif", fps=0)
    with pytest.raises(ValueError, match="gif"):
        animate_trajectory(circling, tmp_path / "a.mp4")


# ---------------------------------------------------------------- fig2_panel
def test_fig2_panel_grid(circling, named, collided, tmp_path):
    trajs = [circling, named, collided, circling]
    out = fig2_panel(trajs, ["b", "named", "collision", "tail"], tmp_path / "fig2.png")
    wide = fig2_panel(trajs[:3], ["1", "2", "3"], tmp_path / "row.png", tail=5.0)
    square, row = _png(out).size, _png(wide).size
    assert square[0] < 1.2 * square[1]  # 2 x 2
    assert row[0] > 2 * row[1]  # 1 x 3


def test_fig2_panel_checks_lengths(circling, tmp_path):
    with pytest.raises(ValueError, match="titles"):
        fig2_panel([circling, circling], ["only one"], tmp_path / "x.png")
    with pytest.raises(ValueError, match="at least one"):
        fig2_panel([], [], tmp_path / "x.png")


# ------------------------------------------------------------------- layering
def test_default_axes_use_a_pyplot_figure(circling):
    before = set(plt.get_fignums())
    for ax in (plot_trajectory(circling), plot_shape(circling)):
        assert set(plt.get_fignums()) - before
        plt.close(ax.figure)
    assert set(plt.get_fignums()) == before
