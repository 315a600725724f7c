"""Layers only point down (STYLE.md): checked by parsing every module's imports."""

import ast
import functools
from pathlib import Path

import cbopt

ROOT = Path(cbopt.__file__).parent


def _imports(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module.split(".")[0])
    return names


@functools.cache  # parsed once for all the tests (the package does not change meanwhile)
def _modules():
    return {p.relative_to(ROOT).as_posix(): _imports(p) for p in ROOT.rglob("*.py")}


def _importers(package: str) -> set[str]:
    return {name for name, imports in _modules().items() if package in imports}


def test_only_the_plotting_package_imports_matplotlib_and_pil():
    for lib in ("matplotlib", "PIL"):
        assert all(name.startswith("plotting/") for name in _importers(lib)), lib


def test_only_linear_imports_control():
    assert _importers("control") == {"linear.py"}


def test_only_the_study_runner_imports_dask():
    assert all(name.startswith("study") for name in _importers("dask") | _importers("distributed"))


def test_graph_and_system_know_nothing_of_casadi():
    mods = _modules()
    for name in ("graph.py", "system.py", "angles.py", "errors.py"):
        assert "casadi" not in mods[name], name


def test_scipy_is_only_a_benchmark_baseline():
    # scipy is a dev dependency: the package may use it only in the benchmark package
    assert all(name.startswith("bench/") for name in _importers("scipy"))
