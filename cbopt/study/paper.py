"""The ``paper`` report generator: the paper reproduction inside ``studies/paper.toml``.

It draws the paper's figures (Figs 2 a-d, 3 a-b, 4) into the study folder and
appends the claim-by-claim comparison of `cbopt.paper` to the study's report, so
``cbopt study run studies/paper.toml`` regenerates ``results/paper/``.
"""

from __future__ import annotations

from .._side import side_result
from ..paper import all_claims, claims_markdown, paper_figures
from .report import ReportContext

__all__ = [
    "paper_report",
    "start_paper_figures",
]

FIGURES = "paper_figures"
"""Key of `ReportContext.started` under which `start_paper_figures` leaves its future."""


def start_paper_figures(context: ReportContext) -> None:
    """Submit `paper_figures` to ``context.side`` (drawn beside the study's parts)."""
    if not _tiny(context):
        context.started[FIGURES] = context.side.submit(paper_figures, context.folder)


def paper_report(context: ReportContext) -> list[str]:
    """Figures into the study folder, then the claims as Markdown lines.

    The claims are computed while the figures are drawn, when `start_paper_figures`
    started them; the Markdown is made once both are there (it links only figures
    that exist).
    """
    tiny = _tiny(context)
    claims = all_claims(quick=tiny)
    if not tiny:
        started = context.started.get(FIGURES)
        if started is None:
            paper_figures(context.folder)
        else:
            side_result(started, paper_figures, context.folder)
    figures = (
        "Figures of the paper (regenerated): [Fig 2](fig2.png) (a-d: [a](fig2a.png), "
        "[b](fig2b.png), [c](fig2c.png), [d](fig2d.png)), [Fig 3a](fig3a.png), "
        "[Fig 3b](fig3b.png), [Fig 4](fig4.png)."
    )
    lines = [] if tiny else [figures, "", "![Fig 2](fig2.png)", ""]
    return lines + claims_markdown(claims, context.folder)


def _tiny(context: ReportContext) -> bool:
    return context.spec.folder.endswith("-tiny")
