"""Markdown stability reports with figures (`cbopt stability --report`).

A report states, for every equilibrium of every component: whether it exists
(and if not, which condition fails for which agent), its values and stations,
the eigenvalues in rescaled time tau and in real time t (at a stated reference
length), the neutral modes and why, a damping table, the verdict, and beside the
numeric eigenvalues of each branch agent the closed-form prediction (the
general branch block, docs: theory). Figures (PNG) are written beside the Markdown file: the
eigenvalue plane of each existing equilibrium and the alpha-locus of each
branch agent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ._side import side_executor, side_result
from .continuation import AlphaLocus, sweep_alpha
from .equilibria import Equilibrium
from .stability import StabilityReport, closed_form_branch_eigenvalues
from .system import CBSystem

__all__ = [
    "MIN_SIDE_FIGURES",
    "draw_loci",
    "write_stability_report",
]


def _c(v: complex) -> str:
    return f"{v.real:+.6f} {'+' if v.imag >= 0 else '-'} {abs(v.imag):.6f}j"


def _deg(rad: float | None) -> str:
    return "" if rad is None else f"{math.degrees(rad):.3f}"


def _name(e: Equilibrium) -> str:
    parts = ([] if e.k is None else [f"k = {e.k}"]) + (
        [f"component {e.component}"] if e.component else []
    )
    return e.kind + (f" ({', '.join(parts)})" if parts else "")


def _slug(e: Equilibrium) -> str:
    return f"c{e.component}_{e.kind}" + ("" if e.k is None else f"_k{e.k}")


def write_stability_report(
    system: CBSystem,
    pairs: Sequence[tuple[Equilibrium, StabilityReport | None]],
    path: Path | str,
    locus_points: int = 181,
    progress: Callable[[int, int], object] | None = None,
) -> Path:
    """Write the Markdown report and its figures; returns the report's path.

    Parameters
    ----------
    system : CBSystem
        The analysed system.
    pairs : sequence of (Equilibrium, StabilityReport or None)
        From `cbopt.stability.stability_all`.
    path : path-like
        The Markdown file; figures go beside it as ``<stem>_*.png``.
    locus_points : int
        Alpha values per branch-agent locus sweep.
    progress : callable, optional
        Called as ``progress(done, total)`` after each figure is written.
    """
    from .linear import damping_table, linearize
    from .plotting import alpha_locus_writer, background_png, save_eigenvalue_plane

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    g = system.graph
    lines = [f"# Stability report: `{g.to_string()}`", ""]
    lines += [
        "Eigenvalues come from exact CasADi Jacobians of the pure-shape dynamics in rescaled "
        "time tau (d tau = dt / rho_ref), the cycle in similarity coordinates (closure by "
        "construction) and each branch agent in its own (theta, rho_tilde) block. Real-time "
        f"eigenvalues assume rho_ref = {pairs[0][1].rho_ref if pairs and pairs[0][1] else 1.0:g}."
        " Verdicts use the non-neutral spectrum.",
        "",
        "| agent | pursues | tier | alpha (rad) | alpha (deg) | mu |",
        "|---|---|---|---|---|---|",
    ]
    for i, lab in enumerate(g.labels):
        a = system.alpha[i]
        lines.append(
            f"| {lab} | {g.label(g.targets[i])} | {g.tier[i]} | {a:.6f} | "
            f"{math.degrees(a):.3f} | {system.mu[i]:g} |"
        )
    lines.append("")
    summary = [
        "| equilibrium | exists | verdict | max Re (tau) | neutral |",
        "|---|---|---|---|---|",
    ]
    body: list[str] = []
    loci = _sweeps(pairs, path, locus_points)
    planes = sum(e.exists for e, _ in pairs)
    total, done = planes + len(loci), 0

    def saved(fig: Path) -> Path:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)
        return fig

    # the last loci are drawn in a forked worker (if forking is safe) while this process
    # draws the eigenvalue planes and the other loci, each figure compressed in the background
    count = min(len(loci), total // 2) if total >= MIN_SIDE_FIGURES else 0
    here = loci[: len(loci) - count]
    beside = [(locus, fig, current) for _, locus, fig, current in loci[len(loci) - count :]]
    with side_executor() as side:
        drawn = side.submit(draw_loci, beside) if beside else None
        with background_png():
            for e, r in pairs:
                verdict = r.verdict if r else "-"
                max_re = f"{r.max_real:+.6g}" if r else "-"
                neutral = str(r.neutral_modes) if r else "-"
                summary.append(
                    f"| {_name(e)} | {'yes' if e.exists else 'no'} | {verdict} | {max_re} | "
                    f"{neutral} |"
                )
                body += _section(e, r, path, save_eigenvalue_plane, damping_table, linearize, saved)
            write = alpha_locus_writer()
            for _, locus, fig, current in here:
                saved(write(locus, fig, current))
        for fig in side_result(drawn, draw_loci, beside) if drawn else ():
            saved(fig)
    lines += ["## Summary", "", *summary, "", *body]
    for e, locus, fig, _ in loci:
        lines += [f"## Alpha-locus of agent {locus.label} on the {_name(e)} equilibrium", ""]
        lines += [f"- {ev.description}" for ev in locus.events] or ["- no events"]
        lines += ["", f"![locus]({fig.name})", ""]
    path.write_text("\n".join(lines) + "\n")
    return path


MIN_SIDE_FIGURES = 4
"""Reports with fewer figures draw them all in one process (a fork would not pay)."""


def draw_loci(items: Sequence[tuple[AlphaLocus, Path, float]]) -> list[Path]:
    """Write the locus figures ``(locus, path, current alpha)`` (one reused figure); their paths."""
    from .plotting import alpha_locus_writer, background_png

    write = alpha_locus_writer()
    with background_png():
        return [write(locus, fig, current) for locus, fig, current in items]


def _section(e, r, path, save_plane, damping_table, linearize, saved) -> list[str]:
    out = [f"## {_name(e)}", ""]
    if not e.exists:
        return [*out, f"Does not exist: {e.reason}.", ""]
    if e.kind == "pure_shape":
        out.append(
            f"tau = {e.tau:+.6f} rad; growth rate d rho_ref/dt = {e.lambda_dot:+.6f}"
            + (" (this is the circling equilibrium)" if e.details.get("same_as_circling") else "")
            + "."
        )
    elif e.kind == "circling":
        d = e.details
        out.append(
            f"All agents on one circle of radius {d['radius_tilde']:.6f} rho_ref, "
            f"turning {d['sense']} at {d['turn_rate_tau']:+.6f} rad per unit tau "
            f"(winding number {d['winding']})."
        )
    else:
        d = e.details
        shape = "collinear" if d["collinear"] else "non-collinear"
        out.append(
            f"All headings aligned; side lengths form a continuum of dimension "
            f"{d['continuum_dim']} besides the scale ({shape} bearings); one "
            "representative is shown."
        )
    out += [
        "",
        "| agent | pursues | theta | rho_tilde | lag (deg) | lag behind ref (deg) |",
        "|---|---|---|---|---|---|",
    ]
    for st in e.stations.values():
        out.append(
            f"| {st.label} | {st.pursues} | {st.theta:+.6f} | {st.rho_tilde:.6f} | "
            f"{_deg(st.lag)} | {_deg(st.lag_ref)} |"
        )
    out += [
        "",
        f"**Verdict: {r.verdict}** (largest non-neutral real part {r.max_real:+.6g} "
        f"in tau, tolerance {r.tol:g}).",
        "",
        f"Neutral modes: {r.neutral_modes}; {r.neutral_reason}.",
        "",
    ]
    out += [
        "| block | eigenvalue (tau) | eigenvalue (t) | closed form (tau) |",
        "|---|---|---|---|",
    ]
    for v in r.cycle_eigenvalues_tau:
        out.append(f"| cycle | {_c(v)} | {_c(v / r.rho_ref)} | |")
    for lab, modes in r.agents.items():
        closed = np.sort_complex(closed_form_branch_eigenvalues(e, lab))
        for v, cf in zip(np.sort_complex(modes.eigenvalues_tau), closed, strict=True):
            out.append(f"| agent {lab} | {_c(v)} | {_c(v / r.rho_ref)} | {_c(cf)} |")
    rows = damping_table(linearize(e), time="tau").rows() if r.eigenvalues_tau.size else []
    if rows:
        out += [
            "",
            "| pole (tau) | natural frequency | damping ratio | time constant |",
            "|---|---|---|---|",
        ]
        for row in rows:
            if abs(row["pole"]) <= r.tol:  # a neutral mode: no frequency or damping
                out.append(f"| {_c(row['pole'])} | 0 | neutral | inf |")
                continue
            out.append(
                f"| {_c(row['pole'])} | {row['wn']:.6f} | {row['zeta']:+.6f} | "
                f"{row['time_constant']:.6g} |"
            )
    else:
        out += ["", "No shape state to linearise (a lone 2-cycle: its pure shape is a point)."]
    fig = saved(save_plane(r, path.parent / f"{path.stem}_{_slug(e)}_eigenvalues.png"))
    out += ["", f"![eigenvalues]({fig.name})", ""]
    return out


def _has_loci(e: Equilibrium, r: StabilityReport | None) -> bool:
    """Whether the report draws the alpha-locus of each branch agent of `e`."""
    return not (
        r is None
        or e.kind == "rectilinear"
        or (e.kind == "pure_shape" and e.details.get("same_as_circling"))
    )


def _sweeps(pairs, path: Path, points: int) -> list[tuple[Equilibrium, AlphaLocus, Path, float]]:
    """Every locus the report draws: (equilibrium, locus, figure path, current alpha)."""
    out = []
    for e, r in pairs:
        if not _has_loci(e, r):
            continue
        for lab in r.agents:
            kind, k = ("circling", None) if e.kind == "circling" else ("pure_shape", e.k)
            sub = e.system
            alphas = np.linspace(-math.pi + 1e-3, math.pi - 1e-3, points)
            locus = sweep_alpha(sub, lab, alphas, kind=kind, k=k)
            fig = path.parent / f"{path.stem}_{_slug(e)}_locus_{lab}.png"
            out.append((e, locus, fig, sub.alpha[sub.graph.index(lab)]))
    return out
