"""Check that the tests and result files the pages cite exist (at ``source-read``).

The theory pages justify each claim by naming a test, ``tests/test_x.py::test_name``,
or a regenerated file, ``results/paper/...``. A name that no longer exists (a test
renamed, a figure moved) is a Sphinx warning, so ``-W`` fails the build instead of
leaving a claim unbacked.
"""

from __future__ import annotations

import re
from pathlib import Path

from sphinx.util import logging

LOG = logging.getLogger(__name__)
TEST = re.compile(r"tests/(test_\w+\.py)::(\w+)")
RESULT = re.compile(r"results/paper/[\w./-]+\.(?:png|md)")


def problems(text: str, root: Path) -> list[str]:
    """What `text` cites that `root` (the repository) does not hold."""
    out = []
    for file, name in TEST.findall(text):
        path = root / "tests" / file
        if not path.exists():
            out.append(f"tests/{file} does not exist")
        elif not re.search(rf"^\s*def {name}\(", path.read_text(), re.MULTILINE):
            out.append(f"tests/{file} has no test {name}")
    out += [f"{p} does not exist" for p in RESULT.findall(text) if not (root / p).exists()]
    return out


def check(app, docname: str, source: list[str]) -> None:
    root = Path(app.srcdir).parent
    for problem in problems(source[0], root):
        LOG.warning("%s: cites %s", docname, problem, location=docname)


def setup(app):
    app.connect("source-read", check)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
