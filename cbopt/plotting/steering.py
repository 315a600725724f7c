"""Figures of station placement (part of `cbopt.plotting`), and the two steering demos.

- `plot_steering` / `save_steering_figure`: a `cbopt.steering.SteeringResult` in six
  panels: the path in the frame turning with the circle, the ``alpha_b(t)``
  schedule, ``|u_b|`` against ``u_max``, arc lengths and clearance against the
  safety distance, the station error, and the lag behind the target.
- `plot_feedback` / `save_feedback_figure`: one or more
  `cbopt.steering.FeedbackResult` (closed loops) against their open loop: station
  error, commanded ``alpha_b`` and the paths near the station.
- `transient_demo` / `feedback_demo`: run `cbopt.steering.transient_example` and
  `feedback_example`, write the figure and a JSON summary (the tasks of the
  ``studies/transient.toml`` and ``studies/feedback.toml`` studies).

Solid lines are the independent simulation, dots the NLP's prediction. Angles are
drawn in degrees, times in real time (= rescaled time, reference arc 1). Figures are
`matplotlib.figure.Figure` objects with an Agg canvas: no pyplot state.
"""

from __future__ import annotations

import math
import pathlib
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ..steering import (
    corotating_positions,
    feedback_example,
    station_error,
    transient_example,
    write_summary,
)
from ._style import save_figure

__all__ = [
    "feedback_demo",
    "plot_feedback",
    "plot_steering",
    "save_feedback_figure",
    "save_steering_figure",
    "transient_demo",
]

if TYPE_CHECKING:
    from ..steering import BranchStation, FeedbackResult, SteeringResult

_STEER = "tab:blue"
_NLP = "tab:orange"
_LIMIT = "tab:red"


def _figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path) -> pathlib.Path:
    path = pathlib.Path(path)
    if path.suffix.lower() != ".png":
        raise ValueError(f"cannot write {path.name!r}: steering figures are PNG files")
    path.parent.mkdir(parents=True, exist_ok=True)
    return save_figure(fig, path)


def _draw_circle_frame(ax: Axes, station: BranchStation, safety: float | None = None) -> None:
    """The circle, the other agents at their stations and the target station."""
    eq = station.equilibrium
    g = eq.system.graph
    pos = corotating_positions(station, eq.full_state())[0]
    radius = float(np.hypot(*pos[g.index(station.pursues)]))
    ax.add_patch(Circle((0.0, 0.0), radius, fill=False, color="0.75", lw=1.0, ls="--"))
    b = g.index(station.label)
    for i, lab in enumerate(g.labels):
        if i == b:
            continue
        ax.plot(*pos[i], "o", color="0.25", ms=6, zorder=4)
        ax.annotate(str(lab), pos[i], xytext=(5, 5), textcoords="offset points", fontsize=9)
        if safety:
            ax.add_patch(Circle(pos[i], safety, color=_LIMIT, alpha=0.12, lw=0))
    ax.plot(*pos[b], "*", color="tab:green", ms=14, zorder=5, label="station")
    ax.set_aspect("equal")
    ax.set_xlabel("x (co-rotating, target on +x)")
    ax.set_ylabel("y")


# --------------------------------------------------------------- steering
def plot_steering(result: SteeringResult, fig: Figure) -> Figure:
    """Draw a steering result into `fig` (six panels, see the module docstring)."""
    st, sim = result.station, result.simulated_samples()
    b = result.system.graph.index(result.label)
    axes = fig.subplots(2, 3)
    ax = axes[0, 0]
    _draw_circle_frame(ax, st, result.safety_distance)
    path = corotating_positions(st, sim["states"])[:, b]
    pred = corotating_positions(st, result.predicted_states)[:, b]
    ax.plot(path[:, 0], path[:, 1], color=_STEER, lw=1.4, label=f"agent {result.label}")
    ax.plot(pred[:, 0], pred[:, 1], ".", color=_NLP, ms=3, label="NLP grid")
    ax.plot(*path[0], "s", color=_STEER, ms=6, label="start")
    ax.legend(fontsize=7, loc="best")
    ax.set_title(f"path to the {math.degrees(st.lag):.0f} deg station")

    ax = axes[0, 1]
    t_seg = result.segment_times
    ax.stairs(np.degrees(result.alpha), t_seg, baseline=None, color=_STEER, lw=1.6,
              label=r"$\alpha_b$ schedule")  # fmt: skip
    kappa = sim["error"][:, 2] + st.alpha
    ax.plot(sim["time"], np.degrees(kappa), color="0.5", lw=0.9, label=r"flown $\kappa_b$")
    ax.axhline(math.degrees(st.alpha), color="tab:green", ls="--", lw=1, label=r"$\alpha^*$")
    ax.set_xlabel("t")
    ax.set_ylabel("deg")
    ax.set_title(r"bearing schedule $\alpha_b(t)$")
    ax.legend(fontsize=7)

    ax = axes[0, 2]
    ax.plot(sim["time"], np.abs(sim["u"]), color=_STEER, lw=1.2, label="simulation")
    ax.plot(result.predicted_time, np.abs(result.predicted_u), ".", color=_NLP, ms=3,
            label="NLP")  # fmt: skip
    ax.axhline(result.u_max, color=_LIMIT, lw=1.2, label=r"$u_{max}$")
    ax.set_xlabel("t")
    ax.set_ylabel(r"$|u_b|$ (rad / time)")
    ax.set_title("steering rate")
    ax.legend(fontsize=7)

    ax = axes[1, 0]
    ax.plot(sim["time"], sim["rho"][:, b], color=_STEER, lw=1.2,
            label=rf"arc $\rho_{{{result.label}}}$")  # fmt: skip
    ax.plot(sim["time"], sim["rho"].min(axis=1), color="0.5", lw=0.9, ls=":", label="shortest arc")
    ax.plot(sim["time"], sim["clearance"], color="tab:purple", lw=1.0, ls="--",
            label=f"clearance of agent {result.label}")  # fmt: skip
    ax.axhline(result.safety_distance, color=_LIMIT, lw=1.2, label="safety distance")
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("t")
    ax.set_ylabel("distance")
    ax.set_title("separation")
    ax.legend(fontsize=7)

    ax = axes[1, 1]
    err = np.hypot(sim["error"][:, 0], sim["error"][:, 1])
    ax.semilogy(sim["time"], err, color=_STEER, lw=1.2, label="simulation")
    pred_err = np.hypot(*station_error(st, result.predicted_states)[:, :2].T)
    ax.semilogy(result.predicted_time, pred_err, ".", color=_NLP, ms=3, label="NLP")
    ax.axhline(result.tol, color=_LIMIT, lw=1.2, label="tol")
    ax.plot([result.t_final], [result.open_loop_error], "x", color="k", ms=8,
            label=r"constant $\alpha^*$ at $t_f$")  # fmt: skip
    ax.set_xlabel("t")
    ax.set_ylabel(r"$|(\Delta\theta_b, \Delta\tilde\rho_b)|$")
    ax.set_title(f"station error (final {result.simulated_error:.1e})")
    ax.legend(fontsize=7)

    ax = axes[1, 2]
    lag = np.degrees(np.mod(-np.arctan2(path[:, 1], path[:, 0]) * _sign(st), 2 * np.pi))
    ax.plot(sim["time"], lag, color=_STEER, lw=1.2)
    ax.axhline(math.degrees(st.lag), color="tab:green", ls="--", lw=1, label="station lag")
    ax.set_xlabel("t")
    ax.set_ylabel("deg")
    ax.set_title(f"lag of agent {result.label} behind agent {st.pursues}")
    ax.legend(fontsize=7)
    for a in axes.flat:
        a.grid(alpha=0.25)
    fig.suptitle(
        f"{'success' if result.success else 'FAILED'}: agent {result.label} to "
        f"{math.degrees(st.lag):.0f} deg behind agent {st.pursues} (margin {st.margin:+.3f}) "
        f"by t = {result.t_final:g} in {len(result.alpha)} segments; simulated error "
        f"{result.simulated_error:.2e} (NLP {result.predicted_error:.2e}), max |u| "
        f"{result.max_abs_u:.3f}, min clearance {result.min_clearance:.4f}",
        fontsize=9,
    )
    return fig


def _sign(station: BranchStation) -> float:
    return 1.0 if station.sense == "ccw" else -1.0


def save_steering_figure(result: SteeringResult, path) -> pathlib.Path:
    """Write `plot_steering` to a PNG file; returns the path."""
    return _save(plot_steering(result, _figure((14.0, 8.0))), path)


# --------------------------------------------------------------- feedback
_DESIGN_COLORS = ("tab:orange", "tab:purple", "tab:cyan", "tab:brown")


def plot_feedback(results: FeedbackResult | Sequence[FeedbackResult], fig: Figure) -> Figure:
    """Closed loops against the open loop (four panels).

    Station error (dotted: the envelopes ``e(0) exp(max Re(p) t)`` of each closed
    loop's poles with the heading lag, `FeedbackResult.heading_poles`, and of the
    open loop's own eigenvalues), commanded ``alpha_b``, and the agent's path in
    the co-rotating frame: whole (the open loop leaves) and near the station.
    """
    results = [results] if not isinstance(results, Sequence) else list(results)
    first = results[0]
    st = first.station
    b = st.equilibrium.system.graph.index(st.label)
    colors = _DESIGN_COLORS[: len(results)]
    ax_err, ax_alpha, ax_path, ax_zoom = fig.subplots(1, 4)
    t_open = first.open_loop.time
    e_open = np.hypot(*first.open_error[:, :2].T)
    ax_err.semilogy(t_open, e_open, color="k", lw=1.2, label=r"open loop (constant $\alpha^*$)")
    grow = float(first.open_loop_eigenvalues.real.max())
    ax_err.semilogy(t_open, first.initial_error * np.exp(grow * t_open), "k:", lw=0.9)
    for c, res in zip(colors, results, strict=True):
        e = np.maximum(np.hypot(*res.closed_error[:, :2].T), 1e-16)
        ax_err.semilogy(res.time, e, color=c, lw=1.3, label=f"closed loop, {res.design} design")
        rate = float(res.heading_poles.real.max())
        ax_err.semilogy(res.time, res.initial_error * np.exp(rate * res.time), ":", color=c,
                        lw=0.9)  # fmt: skip
        ax_alpha.plot(res.time, np.degrees(res.closed_alpha), color=c, lw=1.2,
                      label=f"{res.design} design")  # fmt: skip
    ax_err.axhline(first.tol, color=_LIMIT, lw=1.0, label="tol")
    ax_err.set_ylim(1e-11, 10.0)
    ax_err.set_xlabel("t")
    ax_err.set_ylabel(r"$|(\Delta\theta_b, \Delta\tilde\rho_b)|$")
    ax_err.set_title(f"station error, {math.degrees(st.lag):.0f} deg behind agent {st.pursues}")
    ax_err.legend(fontsize=7, loc="lower left")
    ax_alpha.axhline(math.degrees(st.alpha), color="tab:green", lw=1.0, ls="--",
                     label=r"$\alpha^*$")  # fmt: skip
    lo, hi = (math.degrees(v) for v in first.alpha_limits)
    ax_alpha.set_xlabel("t")
    ax_alpha.set_ylabel("deg")
    ax_alpha.set_title(rf"commanded $\alpha_b(t)$ (limits {lo:.0f}, {hi:.0f} deg)")
    ax_alpha.legend(fontsize=7)
    op = corotating_positions(st, first.open_loop.states)[:, b]
    for ax in (ax_path, ax_zoom):
        _draw_circle_frame(ax, st)
        ax.plot(op[:, 0], op[:, 1], color="k", lw=0.8, label="open loop")
        for c, res in zip(colors, results, strict=True):
            cp = corotating_positions(st, res.closed_states)[:, b]
            ax.plot(cp[:, 0], cp[:, 1], color=c, lw=1.4, label=f"closed, {res.design}")
        ax.plot(*op[0], "s", color="k", ms=5, label="start")
    ax_path.set_title(f"agent {st.label}, co-rotating frame")
    centre = corotating_positions(st, st.equilibrium.full_state())[0, b]
    half = 4.0 * float(np.hypot(*(op[0] - centre)))
    ax_zoom.set_xlim(centre[0] - half, centre[0] + half)
    ax_zoom.set_ylim(centre[1] - half, centre[1] + half)
    ax_zoom.set_title("near the station")
    ax_zoom.legend(fontsize=7, loc="best")
    for a in (ax_err, ax_alpha, ax_path, ax_zoom):
        a.grid(alpha=0.25)
    fig.suptitle(
        f"alpha* = {math.degrees(st.alpha):.0f} deg, margin at constant alpha* {st.margin:+.4f}; "
        + "; ".join(
            f"{r.design} design: poles max Re {r.closed_loop_poles.real.max():+.3f}, "
            f"with heading lag {r.heading_poles.real.max():+.3f}, final error {r.final_error:.1e}"
            for r in results
        ),
        fontsize=9,
    )
    return fig


def save_feedback_figure(results: FeedbackResult | Sequence[FeedbackResult], path) -> pathlib.Path:
    """Write `plot_feedback` to a PNG file; returns the path."""
    return _save(plot_feedback(results, _figure((18.0, 4.8))), path)


# ------------------------------------------------------------------- demos
def transient_demo(out_dir) -> dict:
    """Run `cbopt.steering.transient_example`; write ``transient.png`` and ``.json``.

    Returns ``{"figure": path, "summary": path, "success": bool}``.
    """
    out = pathlib.Path(out_dir)
    result = transient_example()
    return {
        "figure": str(save_steering_figure(result, out / "transient.png")),
        "summary": str(write_summary(result, out / "transient.json")),
        "success": result.success,
    }


def feedback_demo(out_dir) -> dict:
    """Run `cbopt.steering.feedback_example` for both designs; write a PNG and JSONs.

    Returns ``{"figure": path, "summaries": [paths], "success": bool}``.
    """
    out = pathlib.Path(out_dir)
    results = [feedback_example(design) for design in ("shape", "heading")]
    summaries = [str(write_summary(r, out / f"feedback_{r.design}.json")) for r in results]
    return {
        "figure": str(save_feedback_figure(results, out / "feedback.png")),
        "summaries": summaries,
        "success": all(r.success for r in results),
    }
