"""``manifest.json`` of a study: what was run, with which software, from which seeds."""

from __future__ import annotations

import datetime
import importlib.metadata
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

from .plan import Plan
from .records import to_jsonable

__all__ = [
    "PACKAGES",
    "describe",
    "git_commit",
    "now",
    "read",
    "seeds",
    "versions",
    "write",
]

PACKAGES = ("cbopt", "casadi", "numpy", "scipy", "control", "matplotlib", "pyarrow", "dask")
PACKAGES += ("distributed", "tqdm")


def now() -> str:
    """UTC time, ISO 8601 to the second."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def versions() -> dict[str, str | None]:
    """Installed versions of Python and the packages a study depends on."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit() -> dict | None:
    """Commit (and whether the tree is dirty) of the cbopt checkout, if it is one."""
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return {"commit": commit, "dirty": bool(dirty)}


def seeds(plan: Plan) -> dict:
    """Per part: the random sweep's sampler seed and the case seeds used."""
    out = {}
    for part in plan.spec.parts:
        used = sorted({c.params["seed"] for c in plan.part_cases(part.name) if "seed" in c.params})
        entry: dict = {"sampler_seed": part.sweep.sampler_seed}
        if len(used) <= 1000:
            entry["case_seeds"] = used
        else:
            entry["case_seeds"] = {"count": len(used), "min": used[0], "max": used[-1]}
        out[part.name] = entry
    return out


def describe(plan: Plan) -> dict:
    """The resolved study: file, document as applied, and per part task and cases."""
    spec = plan.spec
    return {
        "name": spec.name,
        "source": spec.source,
        "sha256": spec.sha256,
        "tiny": spec.tiny,
        "document": spec.document,
        "parts": {
            p.name: {
                "task": p.task.name,
                "task_version": p.task.version,
                "task_function": f"{p.task.fn.__module__}.{p.task.fn.__qualname__}",
                "sweep": p.sweep.mode,
                "axes": dict(p.sweep.axes),
                "cases": len(plan.part_cases(p.name)),
                "duplicates_dropped": dict(plan.duplicates).get(p.name, 0),
            }
            for p in spec.parts
        },
    }


def read(path: Path) -> dict:
    """An existing manifest (empty if there is none or it is unreadable)."""
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return {}


def write(path: Path, plan: Plan, run: dict) -> None:
    """Write the manifest, appending or updating this run's entry (atomic replace)."""
    old = read(path)
    runs = [r for r in old.get("runs", []) if r.get("run") != run.get("run")]
    runs.append(run)
    doc = {
        "study": describe(plan),
        "versions": versions(),
        "git": git_commit(),
        "seeds": seeds(plan),
        "command": sys.argv,
        "runs": runs,
    }
    tmp = path.with_suffix(f".tmp{os.getpid()}")
    tmp.write_text(json.dumps(to_jsonable(doc), indent=2) + "\n")
    os.replace(tmp, path)
