"""The README's package table names every public module of cbopt."""

from __future__ import annotations

import pkgutil
import re
from pathlib import Path

import cbopt

README = Path(__file__).parents[1] / "README.md"


def test_package_table_lists_every_public_module():
    public = {m.name for m in pkgutil.iter_modules(cbopt.__path__) if not m.name.startswith("_")}
    listed = set(re.findall(r"^\| `([a-z_]+)` \|", README.read_text(), re.M))
    assert public - listed == set(), "README package table misses these modules"
    assert listed - public == set(), "README package table names modules that do not exist"


MARK = "<!-- the table of results/bench/bench.md -->"


def _table(text: str, after: str = "") -> list[str]:
    lines = text[text.index(after) :].splitlines() if after else text.splitlines()
    start = next(i for i, ln in enumerate(lines) if ln.startswith("| benchmark"))
    rows = []
    for ln in lines[start:]:
        if not ln.startswith("|"):
            break
        rows.append(ln)
    return rows


def test_performance_table_is_the_committed_bench_run():
    bench = (README.parent / "results" / "bench" / "bench.md").read_text()
    assert _table(README.read_text(), MARK) == _table(bench)
