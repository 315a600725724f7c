"""README commands leave a checkout clean: reruns rewrite tracked results byte for byte.

``cbopt study run studies/paper.toml`` rewrites the tracked ``results/paper/``: its
``report.md`` holds nothing that changes from run to run (no time, no commit; those go to
the untracked ``manifest.json``). ``cbopt bench --quick`` and ``--json FILE`` never write
the committed full-run ``results/bench/``.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from cbopt.cli import main
from cbopt.study import load_study, run_study, write_report
from cbopt.study import manifest as study_manifest

ROOT = Path(__file__).resolve().parents[1]
STUDY = """name = "clean"
task = "stability"
metrics = ["circling.verdict", "n_exist"]
plots = [{kind = "histogram", metric = "circling.verdict"}]
[fixed]
graph = "1>2,2>3,3>1,4>1"
alpha = { 1 = "pi/3", 2 = "pi/4", 3 = "5*pi/12" }
[sweep.grid]
"alpha.4" = ["pi/6", "2*pi/3"]
"""


def test_a_rerun_rewrites_the_report_byte_for_byte(tmp_path, monkeypatch):
    path = tmp_path / "clean.toml"
    path.write_text(STUDY)
    spec = load_study(path)
    files = {}
    for run, (stamp, commit) in enumerate((("2030-01-01T00:00:00+00:00", "a" * 40), ("2031", "b"))):
        monkeypatch.setattr(study_manifest, "now", lambda stamp=stamp: stamp)
        monkeypatch.setattr(study_manifest, "git_commit", lambda c=commit: {"commit": c})
        run_study(spec, results=tmp_path, executor="serial", progress=False)
        report = write_report(spec, tmp_path)
        figures = sorted((report.parent / "figures").glob("*.png"))
        files[run] = {p.name: p.read_bytes() for p in [report, *figures]}
        manifest = json.loads((report.parent / "manifest.json").read_text())
        assert manifest["git"] == {"commit": commit}  # provenance is kept, in the manifest
    assert len(files[0]) == 2 and files[0] == files[1]
    text = files[0]["report.md"].decode()
    assert "circling.verdict" in text and "2030" not in text and "a" * 40 not in text


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True)


def test_run_provenance_of_the_paper_study_is_untracked():
    if _git("rev-parse", "--is-inside-work-tree").returncode != 0:
        pytest.skip("not a git checkout")
    for name in ("manifest.json", "store.sqlite", "store.sqlite-wal"):
        assert _git("check-ignore", "-q", f"results/paper/{name}").returncode == 0, name
    assert _git("check-ignore", "-q", "results/paper/report.md").returncode == 1


@pytest.mark.parametrize(
    ("argv", "written"),
    [
        (["--quick", "--json", "x.json"], {"x.json"}),
        (["--quick"], set()),
        (["--json", "x.json"], {"x.json"}),
        ([], {"results/bench/bench.json", "results/bench/bench.md"}),  # the full run
        (["--quick", "--out", "o"], {"o/bench.json", "o/bench.md"}),
    ],
)
def test_bench_writes_results_bench_only_for_a_full_run(argv, written, tmp_path, monkeypatch):
    monkeypatch.setattr("cbopt.bench.SUITES", ())  # the output rules, not the timings
    monkeypatch.chdir(tmp_path)
    assert main(["bench", *argv]) == 0
    files = {p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*") if p.is_file()}
    assert files == written
