"""A study report whose store-independent part was prepared beside the cases equals one
written at the end, and `cases_to_run` counts what a run would run."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import textwrap

import pytest

from cbopt.cli import main
from cbopt.study import load_study
from cbopt.study.runner import cases_to_run

STUDY = """
name = "paperlike"

[report]
generators = ["paper", "failures"]

[parts.map]
task = "stability"
metrics = ["n_exist"]
[parts.map.fixed]
graph = "1>2,2>1,3>1"
alpha = { 1 = 1.6, 2 = 1.1 }
[parts.map.sweep.grid]
alpha.3 = "linspace(-pi, pi, 3)"
"""


def _study(tmp_path):
    path = tmp_path / "study.toml"
    path.write_text(textwrap.dedent(STUDY))
    return path


def test_cases_to_run_counts_missing_and_with_retry_failed_cases(tmp_path, capsys):
    study = _study(tmp_path)
    spec = load_study(study)
    results = tmp_path / "results"
    assert cases_to_run(spec, results) == 3  # no store yet
    argv = ["study", "run", str(study), "--results", str(results), "--executor", "serial"]
    assert main(argv) == 0
    capsys.readouterr()
    assert cases_to_run(spec, results) == 0
    assert cases_to_run(spec, results, retry_failed=True) == 0  # nothing failed


def test_a_report_prepared_beside_the_cases_equals_one_written_at_the_end(tmp_path):
    pytest.importorskip("heyoka")
    study = _study(tmp_path)
    env = {**os.environ, "MPLBACKEND": "Agg"}
    early = tmp_path / "early"
    cmd = [sys.executable, "-m", "cbopt.cli", "study", "run", str(study), "--results", str(early)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr
    # the same store and manifest, and the report written on its own (`study report`)
    late = tmp_path / "late"
    (late / "paperlike").mkdir(parents=True)
    for name in ("store.sqlite", "manifest.json"):
        shutil.copy(early / "paperlike" / name, late / "paperlike" / name)
    cmd = [sys.executable, "-m", "cbopt.cli", "study", "report", str(study), "--results", str(late)]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600, env=env)
    assert done.returncode == 0, done.stderr

    def text(root):
        lines = (root / "paperlike" / "report.md").read_text().splitlines()
        return [line.replace(str(root), "ROOT") for line in lines]

    assert text(early) == text(late)
    pngs = sorted(p.relative_to(early) for p in early.rglob("*.png"))
    assert len(pngs) >= 8  # the paper's figures and the part's
    assert pngs == sorted(p.relative_to(late) for p in late.rglob("*.png"))
    for rel in pngs:
        assert (early / rel).read_bytes() == (late / rel).read_bytes(), rel
