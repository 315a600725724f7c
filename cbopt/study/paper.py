"""The ``paper`` report generator: the paper reproduction inside ``studies/paper.toml``.

It draws the paper's figures (Figs 2 a-d, 3 a-b, 4) into the study folder and
appends the claim-by-claim comparison of `cbopt.paper` to the study's report, so
``cbopt study run studies/paper.toml`` regenerates ``results/paper/``.
"""

from __future__ import annotations

from concurrent.futures import Executor, Future
from pathlib import Path

from .._side import side_result
from ..paper import all_claims, claims_markdown, paper_figures
from .report import ReportContext
from .spec import StudySpec

__all__ = [
    "paper_report",
    "prepare_paper",
]

FIGURES, CLAIMS = "paper.figures", "paper.claims"
"""Keys of `ReportContext.started` under which `prepare_paper` leaves its futures."""


def prepare_paper(spec: StudySpec, folder: Path, side: Executor, early: bool) -> dict[str, Future]:
    """Submit `paper_figures` (and with `early`, `all_claims`) to `side`.

    Neither reads the study's store; the report generator then only waits for them.
    """
    tiny = _tiny(spec)
    started = {} if tiny else {FIGURES: side.submit(paper_figures, folder)}
    if early:
        started[CLAIMS] = side.submit(all_claims, quick=tiny)
    return started


def paper_report(context: ReportContext) -> list[str]:
    """Figures into the study folder, then the claims as Markdown lines.

    What `prepare_paper` started is waited for; the rest is computed here (the claims
    while the figures are drawn beside). The Markdown links only figures that exist.
    """
    tiny = _tiny(context.spec)
    claims = _result(context.started.get(CLAIMS), all_claims, quick=tiny)
    if not tiny:
        _result(context.started.get(FIGURES), paper_figures, context.folder)
    text = (
        "Figures of the paper (regenerated): [Fig 2](fig2.png) (a-d: [a](fig2a.png), "
        "[b](fig2b.png), [c](fig2c.png), [d](fig2d.png)), [Fig 3a](fig3a.png), "
        "[Fig 3b](fig3b.png), [Fig 4](fig4.png)."
    )
    lines = [] if tiny else [text, "", "![Fig 2](fig2.png)", ""]
    return lines + claims_markdown(claims, context.folder)


def _result(future: Future | None, fn, /, *args, **kwargs):
    """What `future` gives (or `fn` run here, when nothing was started or its worker died)."""
    return fn(*args, **kwargs) if future is None else side_result(future, fn, *args, **kwargs)


def _tiny(spec: StudySpec) -> bool:
    return spec.folder.endswith("-tiny")
