"""Tests of the fast paths behind the interactive commands (no wall-clock asserts).

- GIFs: frame count, size, timing; each frame equals, up to the palette, the same
  state drawn the slow way (a full matplotlib draw of the scene plus its texts);
  the exact palette keeps solid colours exact.
- PNGs: the one-draw writer gives the pixels of ``Figure.savefig``.
- Imports: the command line's help and a plain simulation load no matplotlib,
  python-control or scipy; run figures load no python-control.
- Progress: the callbacks' protocol, on and off a terminal; report figures counted.
- Bench: the latency rows' JSON keys, and the 0.6.0 GIF writer they compare against.
"""

from __future__ import annotations

import io
import json
import math
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from cbopt import cb_system, random_state, simulate
from cbopt._progress import progress_reporter
from cbopt.plotting import animation
from cbopt.plotting._style import new_figure, save_figure
from cbopt.plotting.trajectories import plot_trajectory

FIG2B = ("1>2,2>3,3>1,4>1", [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6])


@pytest.fixture(scope="module")
def circling():
    s = cb_system(*FIG2B)
    return simulate(s, random_state(s.graph, seed=0), np.linspace(0.0, 30.0, 301))


@pytest.fixture(scope="module")
def collided():
    s = cb_system("1>2,2>1", [0.2, 0.3])
    traj = simulate(s, random_state(s.graph, seed=1), np.linspace(0.0, 30.0, 301))
    assert traj.status == "collision"
    return traj


def _frames(path: Path) -> list[np.ndarray]:
    with Image.open(path) as gif:
        out = []
        for f in range(gif.n_frames):
            gif.seek(f)
            out.append(np.asarray(gif.convert("RGB")).astype(int))
        return out


def _reference(scene, f: int) -> np.ndarray:
    """Frame `f` drawn the slow way: every artist in one full draw, then the texts."""
    for artist in scene.artists:
        artist.set_animated(False)
    canvas = scene.fig.canvas
    canvas.draw()  # fixes the axes' aspect, so the texts' positions are final
    stamps = scene.update(f)
    canvas.draw()
    size = canvas.get_width_height()
    rgba = Image.frombuffer("RGBA", size, canvas.buffer_rgba(), "raw", "RGBA", 0, 1)
    image = animation._stamp(rgba.copy(), stamps, animation._font(scene.fig))
    return np.asarray(image.convert("RGB")).astype(int)


# ------------------------------------------------------------------------ GIFs
@pytest.mark.parametrize("frames, fps", [(1, 20), (5, 10)])
def test_gif_has_the_frames_size_and_timing_asked(circling, tmp_path, frames, fps):
    out = animation.animate_trajectory(circling, tmp_path / "a.gif", frames=frames, fps=fps)
    with Image.open(out) as gif:
        assert (gif.format, gif.size, gif.n_frames) == ("GIF", (400, 400), frames)
        if frames > 1:
            assert gif.info["loop"] == 0
            assert gif.info["duration"] == 1000 / fps


@pytest.mark.parametrize("case, tail", [("circling", None), ("circling", 8.0), ("collided", None)])
def test_gif_frames_equal_a_full_redraw_of_the_same_state(request, tmp_path, case, tail):
    traj = request.getfixturevalue(case)
    frames = 4
    got = _frames(animation.animate_trajectory(traj, tmp_path / "a.gif", frames=frames, tail=tail))
    scene = animation._scene(traj, frames, tail)
    for f in range(frames):
        want = _reference(scene, f)
        diff = np.abs(got[f] - want).max(axis=2)
        # palette rounding of anti-aliased edges only: no pixel far off, tiny mean
        assert diff.mean() < 0.5, (f, diff.mean())
        assert np.count_nonzero(diff > 64) <= 5, (f, np.count_nonzero(diff > 64))
        # ... while the neighbouring frame (another state) is far off: the check can fail
        other = np.abs(got[(f + 1) % frames] - want).max(axis=2)
        assert np.count_nonzero(other > 64) > 100


def test_gif_palette_keeps_solid_colours_exact(circling, tmp_path):
    (frame,) = _frames(animation.animate_trajectory(circling, tmp_path / "a.gif", frames=1))
    assert (frame[3, 3] == 255).all()  # figure background
    colours = {tuple(c) for c in frame.reshape(-1, 3)}
    assert (0, 0, 0) in colours  # text and edges


def test_gif_collision_frame_is_marked(collided, tmp_path):
    scene = animation._scene(collided, 3, None)
    assert [scene.update(f)[-1][0].endswith("(collision)") for f in range(3)] == [
        False,
        False,
        True,
    ]
    marker = [a for a in scene.artists if getattr(a, "get_marker", lambda: None)() == "x"]
    assert len(marker) == 1 and marker[0].get_visible()


def test_identical_frames_are_merged_into_longer_frames(tmp_path):
    # a run of 1e-9 time units: nothing moves a pixel and the clock (9 decimals at
    # most) shows 0.000000000 or 0.000000001, so the 40 frames are two pictures
    s = cb_system("1>2,2>1", [1.0, 1.0])
    blink = simulate(s, random_state(s.graph, seed=0), np.linspace(0.0, 1e-9, 2))
    out = animation.animate_trajectory(blink, tmp_path / "a.gif", frames=40, fps=10)
    with Image.open(out) as gif:
        durations = []
        for f in range(gif.n_frames):
            gif.seek(f)
            durations.append(gif.info["duration"])
    assert len(durations) == 2
    assert sum(durations) == 40 * 100


def test_gif_progress_counts_every_frame(circling, tmp_path):
    calls = []
    animation.animate_trajectory(
        circling, tmp_path / "a.gif", frames=3, progress=lambda *a: calls.append(a)
    )
    assert calls == [(1, 3), (2, 3), (3, 3)]


def test_indexer_is_exact_on_palette_colours_and_nearest_elsewhere():
    colours = np.array([[255, 255, 255], [251, 251, 251], [0, 0, 0], [31, 119, 180]], np.uint8)
    index = animation._indexer(colours)
    pixels = np.array([[[255, 255, 255], [252, 252, 252], [30, 118, 181], [3, 0, 2]]], np.uint8)
    rgba = Image.fromarray(np.dstack([pixels, np.full((1, 4), 255, np.uint8)]), "RGBA")
    assert index(animation._keys(rgba)).tolist() == [[0, 1, 3, 2]]


# ------------------------------------------------------------------------ PNGs
def test_png_writer_gives_the_pixels_of_savefig(circling, tmp_path):
    def figure():
        fig = new_figure((7.0, 5.5))
        plot_trajectory(circling, fig.add_subplot(), title="Fig 2b")
        return fig

    figure().savefig(tmp_path / "savefig.png", dpi=150)
    out = save_figure(figure(), tmp_path / "fast.png")
    with Image.open(tmp_path / "savefig.png") as a, Image.open(out) as b:
        assert a.size == b.size == (1050, 825)
        assert round(b.info["dpi"][0]) == 150
        assert np.array_equal(np.asarray(a.convert("RGB")), np.asarray(b.convert("RGB")))


# --------------------------------------------------------------------- imports
def test_cli_help_and_a_plain_run_import_no_plotting_control_or_scipy():
    code = textwrap.dedent(
        """
        import contextlib, io, json, sys
        from cbopt.cli import main
        heavy = ("matplotlib", "control", "scipy")
        seen = {}
        sink = io.StringIO()
        for argv in (["--help"], ["simulate", "--help"], ["demo", "--help"],
                     ["stability", "--help"], ["bench", "--help"], ["study", "--help"],
                     ["simulate", "--graph", "1>2,2>1", "--alpha", "1,1", "--t-final", "1",
                      "--json"]):
            with contextlib.redirect_stdout(sink):
                try:
                    main(argv)
                except SystemExit:
                    pass
            seen[" ".join(argv[:2])] = [m for m in heavy if m in sys.modules]
        from cbopt.plotting import animate_trajectory, save_trajectory_figure
        seen["run figures"] = [m for m in ("control", "scipy") if m in sys.modules]
        print(json.dumps(seen))
        """
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=120
    )
    seen = json.loads(proc.stdout.strip().splitlines()[-1])
    assert seen == {name: [] for name in seen}, seen
    assert len(seen) == 8


# -------------------------------------------------------------------- progress
class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_progress_is_one_line_off_a_terminal_and_a_bar_on_one():
    plain = io.StringIO()
    report = progress_reporter("writing a.gif", "frame", stream=plain)
    for k in range(4):
        report(k + 1, 4)
    (line,) = plain.getvalue().splitlines()
    assert line.startswith("writing a.gif: 4 frames in ") and line.endswith(" s")
    quiet = io.StringIO()
    report = progress_reporter("x", stream=quiet, lines=False)
    report(1, 1)
    assert quiet.getvalue() == ""
    tty = _Terminal()
    report = progress_reporter("figures", "figure", stream=tty)
    for k in range(3):
        report(k + 1, 3)
    drawn = tty.getvalue()  # a tqdm bar, erased when the step ends (no line left)
    assert drawn.startswith("\rfigures:") and "\n" not in drawn and drawn.endswith("\r")


def test_report_progress_counts_every_figure(tmp_path, monkeypatch):
    import cbopt.plotting
    from cbopt.report import write_stability_report
    from cbopt.stability import stability_all

    def blank(_data, path, *_args, **_kw):  # the figures themselves: tests/test_report.py
        Image.new("RGB", (2, 2)).save(path)
        return path

    monkeypatch.setattr(cbopt.plotting, "alpha_locus_writer", lambda: blank)
    monkeypatch.setattr(cbopt.plotting, "save_eigenvalue_plane", blank)
    system = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, math.pi / 6])
    calls = []
    path = write_stability_report(
        system,
        stability_all(system),
        tmp_path / "r.md",
        locus_points=7,
        progress=lambda *a: calls.append(a),
    )
    figures = [line for line in path.read_text().splitlines() if line.startswith("![")]
    total = len(figures)
    assert total >= 2
    assert calls == [(k + 1, total) for k in range(total)]
    assert sorted(p.name for p in tmp_path.glob("*.png")) == sorted(
        line.split("(")[1].rstrip(")") for line in figures
    )


# ----------------------------------------------------------------------- bench
def test_latency_row_keys_and_failures(tmp_path):
    from cbopt.bench.core import BenchmarkError
    from cbopt.bench.latency import LatencyCase, bench_latency, run_command

    row = bench_latency(LatencyCase("latency_x", ("--version",), 600.0, 1, False), 1, True, False)
    d = row.as_dict()
    for key in ("name", "baseline", "n", "cbopt_s", "baseline_s", "ratio", "target", "met"):
        assert key in d
    assert (d["name"], d["baseline"], d["target"], d["met"]) == ("latency_x", "none", 600.0, True)
    assert d["cbopt_s"] > 0 and math.isnan(d["baseline_s"]) and math.isnan(d["ratio"])
    with pytest.raises(BenchmarkError, match="exited 2"):
        run_command(("simulate", "--graph", "1>2", "--alpha", "1"), tmp_path)


def test_the_060_gif_writer_baseline_still_writes_the_frames(circling, tmp_path):
    from cbopt.plotting._gif060 import animate_trajectory_060

    out = animate_trajectory_060(circling, tmp_path / "old.gif", frames=2)
    with Image.open(out) as gif:
        assert (gif.n_frames, gif.size) == (2, (400, 400))
