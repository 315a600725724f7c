"""``report.md`` of a study: parameters, counts, figures, cases, failures.

Extra sections come from *report generators* named in the study's
``[report] generators = [...]``: functions ``fn(context) -> list of Markdown
lines``, the built-in ``paper``, ``steering_figures`` and ``failures`` and those
registered with `register_report_generator` (from Python, or by the module of a
task's entry point, see `cbopt.study.registry`). An unknown generator name is
skipped with a `StudyWarning` and a note in the report; it never fails the report.
"""

from __future__ import annotations

import functools
import warnings
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import Executor, Future
from contextlib import contextmanager, nullcontext
from dataclasses import dataclass, field
from pathlib import Path

from .._side import discard, side_executor
from . import manifest
from ._named import NamedTable
from .errors import StudyWarning
from .export import Record, collect
from .figures import draw
from .fractions import MAX_CATEGORIES as MAX_CATEGORIES
from .fractions import outcome_fractions
from .plan import Plan, plan_study
from .records import select
from .runner import DEFAULT_RESULTS, study_folder
from .spec import PartSpec, StudySpec

__all__ = [
    "MAX_CASE_ROWS",
    "MAX_CATEGORIES",
    "Generator",
    "Prepared",
    "ReportContext",
    "register_report_generator",
    "report_generators",
    "report_preparation",
    "write_report",
]

MAX_CASE_ROWS = 40


@dataclass(frozen=True)
class ReportContext:
    """What a report generator gets: the study, its records and where to write.

    ``started`` holds the futures of work `report_preparation` started for the
    generator before the parts were drawn (or before the study's cases ran).
    """

    spec: StudySpec
    plan: Plan
    records: dict[str, list[Record]]
    folder: Path
    figures: Path
    options: dict = field(default_factory=dict)
    started: Mapping[str, Future] = field(default_factory=dict)


Generator = Callable[[ReportContext], list[str]]


Preparation = Callable[[StudySpec, Path, Executor, bool], dict[str, Future]]
"""``prepare(spec, folder, side, early) -> {name: future}``: a generator's work that
needs no record of the store, submitted to `side`; `early` when the study's cases
are still to run (so more of the work may go beside them)."""


def _preparations() -> dict[Generator, Preparation]:
    from .paper import paper_report, prepare_paper

    return {paper_report: prepare_paper}


@dataclass(frozen=True)
class Prepared:
    """What `report_preparation` started: futures by name, and the executor they run on."""

    started: Mapping[str, Future]
    side: Executor

    def discard(self) -> None:
        """Stop the work (its report will not be written)."""
        discard(self.side)


@contextmanager
def report_preparation(
    spec: StudySpec, results: str | Path = DEFAULT_RESULTS, *, early: bool = False
) -> Iterator[Prepared]:
    """Start the study's report generators' store-independent work beside the caller.

    Yields what was started (pass it to `write_report`); on leaving, waits for it
    (or, if the block fails, stops it). The work runs in one forked worker
    (`cbopt._side.side_executor`) when this process may fork, else inline at once.
    With `early` (the cases are still to run), the paper generator also computes
    its claims there.
    """
    folder = study_folder(spec, results)
    with side_executor() as side:
        started: dict[str, Future] = {}
        for name in spec.report.generators:
            prepare = _preparations().get(_generators().get(name))
            if prepare is not None:
                started.update(prepare(spec, folder, side, early))
        yield Prepared(started, side)


def _builtin_generators() -> dict[str, Generator]:
    from ..robust.study import robustness_report
    from .design import steering_figures
    from .paper import paper_report

    return {
        "paper": paper_report,
        "steering_figures": steering_figures,
        "failures": _failures,
        "robustness": robustness_report,
    }


@functools.cache
def _generators() -> NamedTable[Generator]:
    """The one table of report generators: built-in ones, then registered ones."""
    return NamedTable(_builtin_generators)


def register_report_generator(name: str, fn: Generator) -> None:
    """Make `fn` available as ``[report] generators = ["name"]``."""
    _generators().add(name, fn)


def report_generators() -> dict[str, Generator]:
    """The report generators by name, built-in ones first (a copy)."""
    return _generators().items()


def _fmt(value: object) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    text = "" if value is None else str(value)
    text = text.replace("|", "\\|").replace("\n", " ")
    return text if len(text) <= 80 else text[:77] + "..."


def _table(header: list[str], rows: list[list[object]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in rows]
    return [*out, ""]


def _counts(part: PartSpec, records: list[Record]) -> list[str]:
    lines = []
    for key, fractions in outcome_fractions(part, records).items():
        rows = [
            [k, f.count, f"{f.fraction:.1%}", f"{f.low:.1%} - {f.high:.1%}"]
            for k, f in fractions.items()
        ]
        header = ["value", "cases", "fraction", "95 % interval (Wilson)"]
        lines += [f"`{key}`:", "", *_table(header, rows)]
    return lines


def _cases(part: PartSpec, records: list[Record]) -> list[str]:
    done = [r for r in records if r.status is not None]
    if not done or len(done) > MAX_CASE_ROWS:
        return []
    varying = [k for k in done[0].params if len({str(r.params.get(k)) for r in done}) > 1]
    if "tag" in done[0].params and "tag" not in varying:
        varying.insert(0, "tag")
    metrics = part.metrics or ("outcome",)
    keys = list(dict.fromkeys(k for r in done for k in select(r.flat, metrics)))
    rows = [
        [
            r.id,
            *(r.params.get(k) for k in varying),
            r.status,
            *(select(r.flat, metrics).get(k) for k in keys),
        ]
        for r in done
    ]
    return ["### Cases", "", *_table(["id", *varying, "case", *keys], rows)]


def _part(part: PartSpec, records: list[Record], figures: Path, folder: Path) -> list[str]:
    task = part.task
    n = len(records)
    done = sum(r.status == "done" for r in records)
    failed = sum(r.status == "failed" for r in records)
    lines = [f"## Part `{part.name}`: task `{task.name}` (version {task.version})", ""]
    if part.description:
        lines += [part.description, ""]
    lines += ["### Parameters", ""]
    if part.fixed:
        lines += _table(["fixed", "as written"], [[k, v.raw] for k, v in part.fixed])
    if part.sweep.axes:
        seed = (
            "" if part.sweep.sampler_seed is None else f", sampler seed {part.sweep.sampler_seed}"
        )
        lines += [f"Sweep: `{part.sweep.mode}`, {part.sweep.size} rows{seed}.", ""]
        lines += _table(["swept", "values"], [list(a) for a in part.sweep.axes])
    lines += [f"Cases: {n} ({done} done, {failed} failed, {n - done - failed} pending).", ""]
    counts = _counts(part, records)
    if counts:
        lines += ["### Counts", "", *counts]
    drawn = [draw(part, records, p, i, figures) for i, p in enumerate(part.plots)]
    if drawn:
        lines += ["### Figures", ""]
        for f in drawn:
            if f.path is None:
                lines += [f"- {f.title}: not drawn ({f.note})", ""]
            else:
                rel = f.path.relative_to(folder).as_posix()
                note = f" ({f.note})" if f.note else ""
                lines += [f"![{f.title}]({rel})", "", f"*{f.title}*{note}", ""]
    lines += _cases(part, records)
    fails = [r for r in records if r.status == "failed"]
    if fails:
        lines += [
            "### Failures",
            "",
            *_table(["id", "error"], [[r.id, r.error] for r in fails[:10]]),
        ]
    return lines


def write_report(
    spec: StudySpec, results: str | Path = DEFAULT_RESULTS, prepared: Prepared | None = None
) -> Path:
    """Write ``<results>/<study>/report.md`` and its figures; returns its path.

    `prepared`: a `report_preparation` made before the cases ran; without it, the
    generators' preparations start here, beside the parts' figures.
    """
    from ..plotting import background_png

    plan = plan_study(spec)
    folder = study_folder(spec, results)
    figures = folder / "figures"
    records = collect(plan, results)
    info = manifest.read(folder / "manifest.json")
    version = (info.get("versions") or manifest.versions()).get("cbopt")
    lines = [f"# Study `{spec.name}`{' (tiny)' if spec.tiny else ''}", ""]
    if spec.description:
        lines += [spec.description, ""]
    lines += [
        f"- study file: `{spec.source}` (sha256 `{spec.sha256[:16]}`)",
        f"- results: `{folder}` (store `store.sqlite`, manifest `manifest.json`)",
        f"- cbopt {version} (git commit, package versions and run times: `manifest.json`)",
        "",
    ]
    summary = []
    for part in spec.parts:
        recs = records[part.name]
        done = sum(r.status == "done" for r in recs)
        failed = sum(r.status == "failed" for r in recs)
        summary.append(
            [part.name, part.task.name, len(recs), done, failed, len(recs) - done - failed]
        )
    lines += [
        "## Summary",
        "",
        *_table(["part", "task", "cases", "done", "failed", "pending"], summary),
    ]
    options = dict(spec.report.options)
    preparing = report_preparation(spec, results) if prepared is None else nullcontext(prepared)
    with preparing as ready:  # the generators' own work, beside the parts' figures
        with background_png():
            for part in spec.parts:
                lines += _part(part, records[part.name], figures, folder)
        for name in spec.report.generators:
            fn = _generators().get(name)
            if fn is None:
                warnings.warn(
                    f"{spec.source}: report generator {name!r} is unknown; skipped",
                    StudyWarning,
                    stacklevel=2,
                )
                lines += [f"> report generator `{name}` is not registered; skipped", ""]
                continue
            context = ReportContext(
                spec, plan, records, folder, figures, options.get(name, {}), started=ready.started
            )
            lines += fn(context)
    path = folder / "report.md"
    folder.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines).rstrip() + "\n")
    return path


def _failures(context: ReportContext) -> list[str]:
    lines = ["## Failures with tracebacks", ""]
    for part, recs in context.records.items():
        for r in recs:
            if r.status == "failed":
                tb = (r.traceback or "").rstrip()
                lines += [f"### `{part}` case `{r.id}`: {r.error}", "", "```", tb, "```", ""]
    return lines if len(lines) > 2 else [*lines, "No failed cases.", ""]
