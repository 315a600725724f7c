"""The paper reproduction's figures and Markdown (re-exported by `cbopt.paper`).

`paper_figures` draws Figs 2 a-d, 3 a-b and 4; `claims_markdown` writes the
claim-by-claim comparison of a list of `cbopt.paper.Claim`.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

from ._paper_text import NOT_IN_PAPER
from .demo import FIG2, run_scenarios
from .system import cb_system

if TYPE_CHECKING:
    from .paper import Claim

__all__ = ["claims_markdown", "paper_figures", "periodic_figures"]

PI = math.pi


def paper_figures(folder: Path | str, seed: int = 0) -> list[Path]:
    """The paper's Figs 2 a-d (simulations), 3 a-b (phase portraits) and 4 (nullclines)."""
    from .plotting import fig2_panel, save_trajectory_figure

    folder = Path(folder)
    files = []
    shown = []
    for r in run_scenarios([(sc, seed) for sc in FIG2]):
        sc = r.scenario
        traj = r.trajectory.window(0.0, 60.0)
        shown.append(traj)
        files.append(
            save_trajectory_figure(
                traj,
                folder / f"fig2{sc.key}.png",
                outcome=r.outcome,
                title=f"Fig 2{sc.key}: {sc.title}",
            )
        )
    files.append(fig2_panel(shown, [sc.title for sc in FIG2], folder / "fig2.png"))
    files.extend(periodic_figures(folder))
    return files


def periodic_figures(folder: Path | str) -> list[Path]:
    """The paper's Figs 3a, 3b (phase portraits, alpha_1 = -+pi/3) and 4 (nullclines)."""
    from .periodic import phase_portrait
    from .plotting import save_phase_portrait

    folder = Path(folder)
    files = []
    for name, a1 in (("fig3a", -PI / 3), ("fig3b", PI / 3)):
        s = cb_system("1>2,2>1,3>1", [a1, math.copysign(PI, a1) - a1, PI / 2])
        pp = phase_portrait(s, 3, theta_range=(-PI, PI), rho_range=(0.02, 3.0), n=23, orbits=7)
        title = f"Fig 3{name[-1]}: alpha_1 = {'-' if a1 < 0 else ''}pi/3"
        files.append(save_phase_portrait(pp, folder / f"{name}.png", title=title))
    s = cb_system("1>2,2>1,3>1", [PI / 3, 2 * PI / 3, PI / 2])
    pp = phase_portrait(s, 3, theta_range=(-PI, PI), rho_range=(0.02, 2.5), n=23, orbits=0)
    files.append(
        save_phase_portrait(pp, folder / "fig4.png", title="Fig 4: nullclines, alpha_1 = pi/3")
    )
    return files


def claims_markdown(claims: list[Claim], folder: Path | str) -> list[str]:
    """The claim-by-claim Markdown (summary table, then one section per claim).

    Figures are linked relative to `folder` and only if they exist there.
    """
    folder = Path(folder)
    held = sum(c.holds for c in claims)
    failed = [c.key for c in claims if not c.holds]
    lines = [
        "## The paper, claim by claim",
        "",
        "Each claim of K. S. Galloway and B. Dey, *Constant Bearing Pursuit on Branching "
        "Graphs*: what the paper says (**Paper**), the correction where the printed statement "
        "needs one, with its reason (**Correction**; a claim whose Paper line reads "
        f"{NOT_IN_PAPER} is a result beyond the paper), and what cbopt computes from "
        "scratch (**cbopt**: equilibria, exact-Jacobian stability, full-state simulation). "
        "Notation: agent i pursues target(i) with the constant bearing angle alpha_i; "
        "theta_i and rho_i are the angle and the length of the arc from i to its target "
        "(theta_i from the target's heading to the line of sight back to i); "
        "rho_tilde_i = rho_i / rho_12; tau is the rescaled time, d tau = dt / rho_12; the "
        "cycle has m agents, the paper's branch agent is n; lambda' = d ln rho_12 / d tau. "
        f"{held} of {len(claims)} statements, as corrected, hold in cbopt's computation"
        f"{'; not: ' + ', '.join(failed) if failed else ''}.",
        "",
        "| claim | holds | figures |",
        "|---|---|---|",
    ]
    for c in claims:
        figs = [f for f in c.figures if (folder / f).exists()]
        lines.append(
            f"| {c.key} | {'yes' if c.holds else '**no**'} | "
            f"{', '.join(f'[{f}]({f})' for f in figs)} |"
        )
    lines.append("")
    for c in claims:
        lines += [
            f"### {c.key}",
            "",
            f"- **Paper:** {c.paper}",
            f"- **Correction:** {c.correction}",
            f"- **cbopt:** {c.computed}",
            f"- **Holds:** {'yes' if c.holds else 'no'}",
            "",
        ]
        lines += [f"![{f}]({f})" for f in c.figures if (folder / f).exists()]
        lines.append("")
    return lines
