"""The ``paper`` report generator: the paper reproduction inside ``studies/paper.toml``.

It draws the paper's figures (Figs 2 a-d, 3 a-b, 4) into the study folder and
appends the claim-by-claim comparison of `cbopt.paper` to the study's report, so
``cbopt study run studies/paper.toml`` regenerates ``results/paper/``.
"""

from __future__ import annotations

from ..paper import all_claims, claims_markdown, paper_figures
from .report import ReportContext

__all__ = [
    "paper_report",
]


def paper_report(context: ReportContext) -> list[str]:
    """Figures into the study folder, then the claims as Markdown lines."""
    tiny = context.spec.folder.endswith("-tiny")
    if not tiny:
        paper_figures(context.folder)
    figures = (
        "Figures of the paper (regenerated): [Fig 2](fig2.png) (a-d: [a](fig2a.png), "
        "[b](fig2b.png), [c](fig2c.png), [d](fig2d.png)), [Fig 3a](fig3a.png), "
        "[Fig 3b](fig3b.png), [Fig 4](fig4.png)."
    )
    lines = [] if tiny else [figures, "", "![Fig 2](fig2.png)", ""]
    return lines + claims_markdown(all_claims(quick=tiny), context.folder)
