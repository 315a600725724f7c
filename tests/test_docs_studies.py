"""The study files shown in the documentation are valid: every complete one plans.

``docs/studies/reference.md`` (one example per task) and ``docs/guide/studies.md`` show
TOML studies; each block that names a study (``name = ...``) is loaded in both modes and
planned, so the documented keys, parameters and metrics cannot drift from the code.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from cbopt.study import load_study, plan_study

DOCS = Path(__file__).resolve().parents[1] / "docs"
PAGES = [DOCS / "studies" / "reference.md", DOCS / "guide" / "studies.md"]
BLOCK = re.compile(r"^```toml\n(.*?)^```", re.MULTILINE | re.DOTALL)


def _studies():
    out = []
    for page in PAGES:
        if not page.exists():
            continue
        for i, text in enumerate(BLOCK.findall(page.read_text())):
            if re.search(r"^name = ", text, re.MULTILINE):
                out.append(pytest.param(text, id=f"{page.stem}-{i}"))
    return out


def test_the_pages_show_an_example_for_every_task():
    names = {m for p in _studies() for m in re.findall(r'^task = "(\w+)"', p.values[0], re.M)}
    assert {"simulate", "equilibria", "stability", "loss", "coverage", "transient"} <= names
    assert "feedback" in names


@pytest.mark.parametrize("text", _studies())
def test_every_example_study_plans(text, tmp_path):
    path = tmp_path / "example.toml"
    path.write_text(text)
    for tiny in (False, True):
        plan = plan_study(load_study(path, tiny=tiny))
        assert plan.cases
