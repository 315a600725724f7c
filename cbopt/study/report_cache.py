"""Rebuild a study's ``report.md`` only when what it is made from has changed.

A report is a function of the study file (its sha256, path and tiny mode), the
results folder, the cbopt version named in the manifest, the cbopt that writes
it (its version and the sha256 of its source, so an edited checkout rebuilds the
report even within one version), and the rows of the store. `report_inputs`
hashes all of these (the store row by row, in id order: status, attempts,
result, error and finish time of every case); `refresh_report` writes the
report and records that hash beside it in ``report.inputs.json``, and on the
next call skips the work when the hash and ``report.md`` are both still there
unchanged. The hash is taken before the report is written, so cases stored
meanwhile make the next call rebuild it.
"""

from __future__ import annotations

import hashlib
import json
import os
from functools import cache
from pathlib import Path

from . import manifest
from .report import Prepared, write_report
from .runner import DEFAULT_RESULTS, study_folder
from .spec import StudySpec
from .store import Store

__all__ = ["STAMP", "refresh_report", "report_inputs", "source_digest"]

STAMP = "report.inputs.json"
"""File beside ``report.md`` holding the hash of the inputs it was built from."""


@cache
def source_digest(root: Path | None = None) -> str:
    """Hex sha256 of the running cbopt's Python source (every ``.py`` file, by relative path).

    `root` is the package folder (default: this cbopt's). Computed once per process
    and folder (about 150 files, a few milliseconds).
    """
    root = Path(__file__).resolve().parents[1] if root is None else Path(root)
    digest = hashlib.sha256()
    for path in sorted(root.rglob("*.py")):
        digest.update(path.relative_to(root).as_posix().encode() + b"\0")
        digest.update(hashlib.sha256(path.read_bytes()).digest())
    return digest.hexdigest()


def report_inputs(spec: StudySpec, results: str | Path = DEFAULT_RESULTS) -> str:
    """Hex sha256 of everything ``report.md`` of `spec` is built from (module doc)."""
    from .. import __version__

    folder = study_folder(spec, results)
    info = manifest.read(folder / "manifest.json")
    head = {
        "cbopt": __version__,
        "cbopt_source": source_digest(),
        "manifest_cbopt": (info.get("versions") or {}).get("cbopt"),
        "study": spec.sha256,
        "source": str(spec.source),
        "tiny": spec.tiny,
        "folder": str(folder),
    }
    digest = hashlib.sha256(json.dumps(head, sort_keys=True).encode())
    path = folder / "store.sqlite"
    if path.exists():
        with Store(path, readonly=True) as store:
            rows = sorted(store.rows(), key=lambda r: r.id)
        for r in rows:
            fields = (r.id, r.status, r.attempts, r.result, r.error, r.finished_at)
            digest.update(json.dumps(fields).encode() + b"\n")
    return digest.hexdigest()


def refresh_report(
    spec: StudySpec,
    results: str | Path = DEFAULT_RESULTS,
    *,
    force: bool = False,
    prepared: Prepared | None = None,
) -> tuple[Path, bool]:
    """Write ``report.md`` unless it is up to date; returns (its path, whether it was written).

    Parameters
    ----------
    spec : StudySpec
    results : path-like
        Results root (the report goes in ``<results>/<study>/``).
    force : bool
        Write it even when its inputs are unchanged (and record them).
    prepared : Prepared, optional
        Work a `cbopt.study.report.report_preparation` started (used if the report
        is written).
    """
    folder = study_folder(spec, results)
    report, stamp = folder / "report.md", folder / STAMP
    inputs = report_inputs(spec, results)
    if not force and report.is_file() and _recorded(stamp) == inputs:
        return report, False
    path = write_report(spec, results, prepared)
    tmp = stamp.with_name(f".{STAMP}.{os.getpid()}")
    tmp.write_text(json.dumps({"inputs": inputs}) + "\n")
    tmp.replace(stamp)
    return path, True


def _recorded(stamp: Path) -> str | None:
    try:
        return json.loads(stamp.read_text()).get("inputs")
    except (OSError, ValueError, AttributeError):
        return None
