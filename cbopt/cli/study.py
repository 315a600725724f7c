"""``cbopt study``: run, inspect, report and export batch studies.

Sub-commands: ``run FILE`` (plan -> resumable run -> report), ``status FILE``,
``report FILE`` and ``export FILE --format parquet|csv``. Every one takes
``--tiny`` (the file's ``[tiny]`` overrides, results in ``<name>-tiny``) and
``--results DIR`` (default ``results``). ``run`` exits 0 when every case is
done, 1 when some failed (rerun with ``--retry-failed``), 130 when
interrupted (finished cases are kept: rerun to continue).
"""

from __future__ import annotations

import argparse
import os
import re
import sys
from pathlib import Path

from .._limits import short_text
from ..study.registry import BUILTIN_TASK_NAMES
from .common import count, output_folder, path_arg, print_json

__all__ = [
    "EXIT_FAILED_CASES",
    "EXIT_INTERRUPTED",
    "WORKERS_PER_CORE",
    "add_parser",
]


def _study_error(message: str) -> Exception:
    """A `cbopt.study.StudyError` (the study package is imported only by study commands)."""
    from ..study.errors import StudyError

    return StudyError(message)


EXIT_FAILED_CASES = 1
EXIT_INTERRUPTED = 130
WORKERS_PER_CORE = 8
"""Most ``--workers`` per core of this machine (each worker holds its own CasADi)."""
_ADDRESS = re.compile(
    r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:[A-Za-z0-9_-][A-Za-z0-9_.-]*|\[[0-9A-Fa-f:.]+\])"
    r":(?P<port>[0-9]{1,5})/?"
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "study",
        help="batch studies from TOML files: run, status, report, export",
        description="Batch studies: a TOML file names a task ("
        + ", ".join(BUILTIN_TASK_NAMES)
        + ", or one registered by an installed package) and a parameter sweep. Cases have "
        "stable ids hashed from their parameters; finished cases are stored in "
        "<results>/<name>/store.sqlite and skipped on rerun.",
    )
    commands = p.add_subparsers(dest="study_command", required=True, parser_class=type(p))

    run = commands.add_parser("run", help="run the cases not stored yet, then write the report")
    _common(run)
    run.add_argument(
        "--executor",
        choices=("serial", "process", "dask"),
        default=None,
        help="where cases run: this process, a process pool (default), or Dask",
    )
    run.add_argument(
        "--scheduler",
        metavar="ADDR",
        help="join a running Dask cluster, e.g. tcp://host:8786 (implies --executor dask)",
    )
    run.add_argument("--workers", type=count(1), help="worker processes (default: all cores)")
    run.add_argument("--retry-failed", action="store_true", help="rerun cases that failed")
    run.add_argument(
        "--engine",
        choices=("auto", "cvodes", "heyoka"),
        default="auto",
        help="simulation engine: heyoka batches when installed (auto, default), CVODES, heyoka",
    )
    run.set_defaults(run=_run)

    status = commands.add_parser("status", help="done / failed / pending cases per part")
    _common(status)
    status.set_defaults(run=_status)

    report = commands.add_parser("report", help="write report.md and the figures")
    _common(report)
    report.set_defaults(run=_report)

    export = commands.add_parser("export", help="flat table per part (parameters + metrics)")
    _common(export)
    export.add_argument("--format", choices=("parquet", "csv"), default="parquet")
    export.set_defaults(run=_export)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", type=path_arg, metavar="FILE", help="study file (TOML)")
    p.add_argument("--tiny", action="store_true", help="apply the file's [tiny] overrides")
    p.add_argument(
        "--results", type=path_arg, default=Path("results"), help="results root (default results)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")


def _load(args: argparse.Namespace):
    from ..study import load_study, study_folder

    if args.results.exists() and not args.results.is_dir():
        raise _study_error(f"--results {args.results} is a file: give the results folder")
    spec = load_study(args.file, tiny=args.tiny)
    folder = study_folder(spec, args.results)
    if folder.exists() and not folder.is_dir():
        raise _study_error(f"{folder} is a file, not the study's results folder: move it away")
    return spec


def _stored(spec, args: argparse.Namespace) -> None:
    """Refuse to report or export a study that has no results yet."""
    from ..study import load_study, store_path

    path = store_path(spec, args.results)
    if path.exists():
        return
    flag = " --tiny" if args.tiny else ""
    hint = f"run `cbopt study run {args.file}{flag}` first"
    other = store_path(load_study(args.file, tiny=not args.tiny), args.results)
    if other.exists():
        hint += f" (results {'without' if args.tiny else 'with'} --tiny are at {other.parent})"
    raise _study_error(f"no results at {path}: {hint}")


def _check_executor(args: argparse.Namespace) -> None:
    """The executor options, checked before anything is planned or stored."""
    if args.scheduler is not None:
        m = _ADDRESS.fullmatch(args.scheduler.strip())
        if not m or not 1 <= int(m["port"]) <= 65535:
            raise _study_error(
                f"--scheduler {short_text(args.scheduler)} is not a Dask scheduler address: "
                "write tcp://HOST:PORT, e.g. tcp://127.0.0.1:8786"
            )
        if args.executor not in (None, "dask"):
            raise _study_error("--scheduler joins a Dask cluster: use it with --executor dask")
    cores = os.cpu_count() or 1
    if args.workers is not None and not args.scheduler and args.workers > WORKERS_PER_CORE * cores:
        raise _study_error(
            f"--workers {args.workers}: this machine has {cores} cores, give at most "
            f"{WORKERS_PER_CORE * cores} worker processes"
        )
    output_folder(args.results, "--results")


def _run(args: argparse.Namespace) -> int:
    from contextlib import nullcontext

    from ..study import plan_study, run_study
    from ..study.report import report_preparation
    from ..study.report_cache import refresh_report
    from ..study.runner import cases_to_run

    _check_executor(args)
    spec = _load(args)
    plan_study(spec)  # every bad value is reported before anything runs
    executor = args.executor or ("dask" if args.scheduler else "process")
    # cases to run make a new report: its store-independent part starts now, beside them
    early = cases_to_run(spec, args.results, args.retry_failed) > 0
    preparing = report_preparation(spec, args.results, early=True) if early else nullcontext()
    with preparing as prepared:
        summary = run_study(
            spec,
            results=args.results,
            executor=executor,
            workers=args.workers,
            scheduler=args.scheduler,
            retry_failed=args.retry_failed,
            progress=not args.json and sys.stderr.isatty(),
            engine=args.engine,
        )
        out = summary.as_dict()
        if summary.interrupted:
            if prepared is not None:
                prepared.discard()
        else:
            path, rebuilt = refresh_report(spec, args.results, prepared=prepared)
            out |= {"report": str(path), "report_rebuilt": rebuilt}
    if args.json:
        print_json(out)
    else:
        print(
            f"{spec.name}: {summary.ran} cases run ({summary.ran_failed} failed), "
            f"{summary.skipped} already stored"
            + (f", {summary.others} run by another run at once" if summary.others else "")
            + f"; {summary.done}/{summary.planned} done, "
            f"{summary.failed} failed, {summary.pending} pending "
            f"({summary.elapsed:.1f} s, {summary.rate:.1f} cases/s, {summary.executor} "
            f"x{summary.workers})"
        )
        if "report" in out and out["report_rebuilt"]:
            print(f"report: {out['report']}")
        elif "report" in out:
            print(f"report up to date: {out['report']} (no case, study file or cbopt changed)")
    if summary.interrupted:
        print(
            f"cbopt: interrupted: {summary.done} of {summary.planned} cases done and saved "
            f"({summary.ran} this run); rerun to continue",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED
    if summary.failed:
        if not args.json:
            print(f"{summary.failed} failed cases: see the report; rerun with --retry-failed")
        return EXIT_FAILED_CASES
    return 0


def _status(args: argparse.Namespace) -> int:
    from ..study import study_status

    st = study_status(_load(args), args.results)
    if args.json:
        print_json(st.as_dict())
        return 0
    print(f"{st.study}: {st.done}/{st.planned} done, {st.failed} failed, {st.pending} pending")
    for p in st.parts:
        print(
            f"    {p.part} ({p.task}): {p.done}/{p.planned} done, {p.failed} failed, "
            f"{p.pending} pending"
        )
        for metric, values in p.outcomes.items():
            shown = "; ".join(
                f"{v} {f['fraction']:.1%} [{f['wilson_95'][0]:.1%}, {f['wilson_95'][1]:.1%}] "
                f"({f['count']}/{f['n']})"
                for v, f in values.items()
            )
            print(f"        {metric}: {shown}")
    if st.other:
        print(f"    ({st.other} stored cases are not in the current plan)")
    print(f"store: {st.store}")
    return 0


def _report(args: argparse.Namespace) -> int:
    from ..study.report_cache import refresh_report

    spec = _load(args)
    _stored(spec, args)
    path, _ = refresh_report(spec, args.results, force=True)
    if args.json:
        print_json({"report": str(path)})
    else:
        print(f"report: {path}")
    return 0


def _export(args: argparse.Namespace) -> int:
    from ..study import export_study

    spec = _load(args)
    _stored(spec, args)
    paths = export_study(spec, args.format, args.results)
    if args.json:
        print_json({"files": [str(p) for p in paths]})
    else:
        for path in paths:
            print(path)
    return 0
