"""One reused locus figure draws what a new figure draws, and PNGs written in the background."""

from __future__ import annotations

import math

import numpy as np
import pytest
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image

from cbopt import cb_system
from cbopt.continuation import sweep_alpha
from cbopt.plotting import alpha_locus_writer, background_png, save_alpha_locus
from cbopt.plotting._style import save_figure

SYSTEM = cb_system(
    "1>2,2>3,3>1,4>1,5>2,6>4",
    [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6, 0.4, 2.0],
)
ALPHAS = np.linspace(-math.pi + 1e-3, math.pi - 1e-3, 61)


def _figure():
    fig = Figure(figsize=(2, 2))  # no layout engine: every draw lays it out the same
    FigureCanvasAgg(fig)
    return fig


def _pixels(path):
    return np.asarray(Image.open(path))


@pytest.fixture(scope="module")
def loci():
    """Loci that differ in limits, events, kind, agent and the size of the spectrum."""
    return [
        (sweep_alpha(SYSTEM, 4, ALPHAS), 0.5),
        (sweep_alpha(SYSTEM, 5, ALPHAS, kind="pure_shape", k=2), None),
        (sweep_alpha(SYSTEM, 6, ALPHAS[20:40]), 2.0),
        (sweep_alpha(SYSTEM, 2, ALPHAS[::3], "pure_shape", 1), 0.8),  # a cycle agent: all modes
        (sweep_alpha(SYSTEM, 4, ALPHAS[30:]), -0.2),
        (sweep_alpha(SYSTEM, 6, ALPHAS[:25]), -1.0),  # nowhere an equilibrium: autoscaled
        (sweep_alpha(SYSTEM, 5, ALPHAS[::2]), 0.4),
    ]


def test_a_reused_figure_draws_each_locus_as_a_new_one(loci, tmp_path):
    write = alpha_locus_writer()
    for j, (locus, current) in enumerate(loci):
        reused = write(locus, tmp_path / f"reused{j}.png", current)
        fresh = save_alpha_locus(locus, tmp_path / f"fresh{j}.png", current=current)
        a, b = _pixels(reused), _pixels(fresh)
        assert a.shape == b.shape
        assert np.array_equal(a, b), f"locus {j} differs in {(a != b).any(axis=-1).sum()} pixels"
    # the loci really differ, so the comparison is not of one picture with itself
    assert not np.array_equal(_pixels(tmp_path / "fresh0.png"), _pixels(tmp_path / "fresh4.png"))


def test_background_writing_gives_the_same_files(loci, tmp_path):
    locus, current = loci[0]
    direct = save_alpha_locus(locus, tmp_path / "direct.png", current=current)
    with background_png():
        later = save_alpha_locus(locus, tmp_path / "later.png", current=current)
        with background_png():  # nested blocks share the outer worker
            inner = save_alpha_locus(locus, tmp_path / "inner.png", current=current)
    assert direct.read_bytes() == later.read_bytes() == inner.read_bytes()


def test_a_transparent_figure_is_copied_before_the_canvas_draws_again(tmp_path):
    fig = _figure()
    fig.patch.set_alpha(0.0)
    ax = fig.add_subplot()
    line = ax.plot([0, 1], [0, 1], lw=8)[0]
    with background_png():
        first = save_figure(fig, tmp_path / "first.png")
        line.set_color("red")
        second = save_figure(fig, tmp_path / "second.png")
    expected = save_figure(fig, tmp_path / "expected.png")  # red, drawn in the foreground
    assert _pixels(first).shape[-1] == 4  # written with its alpha channel
    assert not np.array_equal(_pixels(first), _pixels(second))
    assert np.array_equal(_pixels(second), _pixels(expected))


def test_a_failed_background_write_is_raised_on_leaving(tmp_path):
    fig = _figure()
    fig.add_subplot().plot([0, 1])
    (tmp_path / "taken.png").mkdir()  # a folder where the file should go
    with pytest.raises(OSError), background_png():
        save_figure(fig, tmp_path / "taken.png")
