"""Every shipped study runs in tiny mode; exports round-trip; Prop 4.1 matches its closed form."""

from __future__ import annotations

import csv
import json
import math
import sqlite3
from pathlib import Path

import pytest

from cbopt.study import (
    StudyWarning,
    collect,
    export_study,
    load_study,
    plan_study,
    run_study,
    store_path,
    write_report,
)

STUDIES = sorted((Path(__file__).parents[1] / "studies").glob("*.toml"))


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """Each shipped study run once, serially, in tiny mode."""
    root = tmp_path_factory.mktemp("studies")
    out = {}
    for path in STUDIES:
        spec = load_study(path, tiny=True)
        out[path.stem] = (spec, run_study(spec, results=root, executor="serial", progress=False))
    return root, out


def test_the_shipped_studies_are_there():
    assert {"paper", "basin", "loss"} <= {p.stem for p in STUDIES}


@pytest.mark.parametrize("path", STUDIES, ids=[p.stem for p in STUDIES])
def test_every_study_runs_in_tiny_mode(tiny_runs, path):
    root, runs = tiny_runs
    spec, summary = runs[path.stem]
    assert spec.tiny and summary.planned > 0
    assert (summary.done, summary.failed, summary.pending) == (summary.planned, 0, 0)
    full = plan_study(load_study(path))
    assert len(full.cases) >= len(plan_study(spec).cases)
    report = write_report(spec, root)
    text = report.read_text()
    assert f"# Study `{spec.name}` (tiny)" in text and "not drawn" not in text
    for part in spec.parts:
        assert f"## Part `{part.name}`" in text
        for i, plot in enumerate(part.plots):
            name = f"{part.name}_{plot.kind}{'' if i == 0 else f'_{i}'}.png"
            assert (report.parent / "figures" / name).stat().st_size > 1000
            assert f"](figures/{name})" in text


def test_fig2_outcomes_and_loss_robustness(tiny_runs):
    root, runs = tiny_runs
    spec, _ = runs["paper"]
    fig2 = collect(plan_study(spec), root)["fig2"]
    outcomes = {r.params["tag"].split()[1]: r.result["outcome"] for r in fig2}
    assert outcomes == {k: k for k in ("rectilinear", "circling", "pure_shape", "periodic")}
    spec, _ = runs["loss"]
    records = collect(plan_study(spec), root)["main"]
    changed = {r.params["agent"]: sorted(r.result["changed"]) for r in records}
    # losing the leaf 5 changes nobody; losing 4 re-targets 5 only; the cycle agents upset all
    assert all(r.result["applied"] for r in records)
    assert changed[5] == [] and changed[4] == [5]
    assert all(changed[a] == sorted({1, 2, 3, 4, 5} - {a}) for a in (1, 2, 3))


def test_prop41_stability_matches_the_closed_form(tiny_runs):
    root, runs = tiny_runs
    spec, _ = runs["paper"]
    checked = 0
    for r in collect(plan_study(spec), root)["prop41"]:
        entry = r.result["pure_shape_k1"]
        s, a3 = r.params["var.s"], r.params["alpha.3"]
        assert s == pytest.approx(r.params["alpha.1"] + r.params["alpha.2"])
        f = 2 * math.cos(s - a3) + math.cos(a3)
        if not entry["exists"] or abs(f) < 1e-6:
            continue
        assert entry["verdict"] == ("stable" if f < 0 else "unstable"), (s, a3, f)
        checked += 1
    assert checked >= 10


def _csv(value) -> str:
    return "" if value is None else str(value)


def test_export_round_trips(tiny_runs):
    import pyarrow.parquet as pq

    root, runs = tiny_runs
    spec, _ = runs["paper"]
    con = sqlite3.connect(store_path(spec, root))
    stored = {
        cid: (json.loads(p), json.loads(r))
        for cid, p, r in con.execute("SELECT id, params, result FROM cases")
    }
    con.close()
    parquet = {p.stem: pq.read_table(p).to_pylist() for p in export_study(spec, "parquet", root)}
    csvs = {}
    for p in export_study(spec, "csv", root):
        with p.open(newline="") as fh:
            csvs[p.stem] = list(csv.DictReader(fh))
    assert set(parquet) == set(csvs) == {"prop41", "fig2"}
    for part, rows in parquet.items():
        assert len(rows) == len(csvs[part]) == len(plan_study(spec).part_cases(part))
        for row, text in zip(rows, csvs[part], strict=True):
            params, result = stored[row["id"]]
            assert row["case_status"] == "done" and text["id"] == row["id"]
            for key, value in params.items():
                assert row[key] == value, key
                assert text[key] == _csv(value), key
            flat = {"outcome": result.get("outcome"), "t_end": result.get("t_end")}
            if part == "prop41":
                flat = {
                    k: result["pure_shape_k1"][k.split(".")[1]]
                    for k in ("pure_shape_k1.verdict", "pure_shape_k1.max_real")
                }
                assert row["n_exist"] == result["n_exist"]
            for key, value in flat.items():
                assert row[key] == value, key
                assert text[key] == _csv(value), key
                if isinstance(value, float):
                    assert float(text[key]) == value
    assert "eigenvalues_tau" not in " ".join(parquet["prop41"][0])  # only chosen metrics


def test_unknown_report_generator_is_skipped_with_a_warning(tmp_path):
    path = tmp_path / "gen.toml"
    path.write_text(
        'name = "gen"\ntask = "equilibria"\n[fixed]\ngraph = "1>2,2>1"\nalpha = [1, 2]\n'
        '[report]\ngenerators = ["failures", "fig3_not_yet"]\n[report.fig3_not_yet]\nk = 1\n'
    )
    spec = load_study(path)
    run_study(spec, results=tmp_path, executor="serial", progress=False)
    with pytest.warns(StudyWarning, match="fig3_not_yet"):
        report = write_report(spec, tmp_path)
    text = report.read_text()
    assert "`fig3_not_yet` is not registered; skipped" in text
    assert "No failed cases." in text
