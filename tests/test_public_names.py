"""Modules speak through public names (checked by parsing the package, not importing it).

(a) No cbopt module imports an underscore name from another cbopt module (a private
*module*, ``from cbopt import _law``, is fine: its names are public). (b) Every public
module (no underscore in its dotted path) defines ``__all__``, and every name in it
exists. (c) ``import cbopt.graph``, ``cbopt.angles``, ``cbopt.errors`` and
``cbopt.study.spec`` leave CasADi unimported.
"""

import ast
import functools
import subprocess
import sys
from pathlib import Path

import pytest

import cbopt

ROOT = Path(cbopt.__file__).parent
PENDING_ALL: set[str] = set()  # modules that get their __all__ on another branch


def _dotted(path: Path) -> str:
    parts = ["cbopt", *path.relative_to(ROOT).with_suffix("").parts]
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


@functools.cache
def _modules() -> dict[str, tuple[Path, ast.Module]]:
    return {_dotted(p): (p, ast.parse(p.read_text())) for p in sorted(ROOT.rglob("*.py"))}


def _source_module(name: str, path: Path, node: ast.ImportFrom) -> str | None:
    """The dotted module a ``from ... import`` reads (None: not cbopt)."""
    if node.level == 0:
        return node.module if (node.module or "").split(".")[0] == "cbopt" else None
    base = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    base = base[: len(base) - node.level + 1]
    return ".".join([*base, *([node.module] if node.module else [])])


def _is_private(name: str) -> bool:
    return name.startswith("_") and not name.startswith("__")


def _private_imports(name: str, path: Path, tree: ast.Module) -> list[str]:
    found = []
    modules = _modules()
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        source = _source_module(name, path, node)
        if source is None:
            continue
        for alias in node.names:
            is_module = f"{source}.{alias.name}" in modules
            if _is_private(alias.name) and not is_module:
                found.append(f"{name}:{node.lineno} from {source} import {alias.name}")
    return found


def test_the_scan_finds_a_private_import():
    tree = ast.parse("from .graph import _secret\nfrom . import _law\nfrom .x import public\n")
    assert _private_imports("cbopt.demo", ROOT / "demo.py", tree) == [
        "cbopt.demo:1 from cbopt.graph import _secret"
    ]


def test_no_module_imports_a_private_name_from_another():
    found = [
        hit for name, (p, tree) in _modules().items() for hit in _private_imports(name, p, tree)
    ]
    assert not found, found
    assert len(_modules()) > 100  # the scan saw the package


def _bound(body: list[ast.stmt]) -> set[str]:
    """Names a module binds at its top level (in ``if``/``try`` blocks too, not in functions)."""
    names = set()
    for node in body:
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            names.add(node.name)
        elif isinstance(node, ast.Assign | ast.AnnAssign | ast.AugAssign):
            targets = node.targets if isinstance(node, ast.Assign) else [node.target]
            for target in targets:
                names.update(n.id for n in ast.walk(target) if isinstance(n, ast.Name))
        elif isinstance(node, ast.Import | ast.ImportFrom):
            names.update((a.asname or a.name).split(".")[0] for a in node.names)
        elif isinstance(node, ast.If | ast.Try | ast.With):
            inner = [*node.body, *getattr(node, "orelse", []), *getattr(node, "finalbody", [])]
            for handler in getattr(node, "handlers", []):
                inner += handler.body
            names |= _bound(inner)
    return names


def _declared(name: str, tree: ast.Module) -> tuple[list[str] | None, set[str]]:
    """``__all__`` (None if absent) and the names the module provides.

    ``__all__`` is a literal list, or a lazy package's `_NAMES` table (``lazy_names``),
    whose names its submodules must define.
    """
    for node in tree.body:
        if not isinstance(node, ast.Assign):
            continue
        target = ast.unparse(node.targets[0])
        if target == "__all__":
            return ast.literal_eval(node.value), _bound(tree.body)
        if "__all__" in target and "lazy_names" in ast.unparse(node.value):
            table = next(
                ast.literal_eval(n.value)
                for n in tree.body
                if isinstance(n, ast.Assign) and ast.unparse(n.targets[0]) == "_NAMES"
            )
            provided = set()
            for module, names in table.items():
                provided |= set(names) & _bound(_modules()[f"{name}.{module}"][1].body)
            return [n for names in table.values() for n in names], provided
    return None, set()


def _public_modules() -> list[str]:
    scripts = {"__main__"}  # ``python -m`` entry points, not importable API
    names = [n for n in _modules() if n.split(".")[-1] not in scripts]
    return [n for n in names if not any(_is_private(p) for p in n.split("."))]


@pytest.mark.parametrize("name", _public_modules())
def test_every_public_module_has_an_all_of_existing_names(name):
    if name in PENDING_ALL:
        pytest.skip("split on another branch; gets its __all__ there")
    declared, provided = _declared(name, _modules()[name][1])
    assert declared is not None, f"{name} has no __all__"
    missing = [n for n in declared if n not in provided]
    assert not missing, f"{name}.__all__ names what it does not define: {missing}"
    assert len(set(declared)) == len(declared), f"{name}.__all__ repeats a name"


def test_the_all_check_sees_a_missing_name():
    tree = ast.parse("from .x import a as a\nb = 1\n__all__ = ['a', 'b', 'c']\n")
    declared, provided = _declared("cbopt.demo", tree)
    assert [n for n in declared if n not in provided] == ["c"]


def test_light_modules_do_not_import_casadi():
    code = (
        "import sys, cbopt.graph, cbopt.angles, cbopt.errors, cbopt.study.spec\n"
        "print(sorted(m for m in ('casadi', 'matplotlib', 'control') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["[]"]


def test_the_lazy_package_keeps_simulate_the_function():
    code = (
        "import cbopt.simulate, cbopt.classify, cbopt\n"
        "from cbopt import simulate\n"
        "print(callable(cbopt.simulate), cbopt.simulate is simulate,"
        " type(cbopt.classify).__name__, sorted(cbopt.__all__) == sorted(set(dir(cbopt)) &"
        " set(cbopt.__all__)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["True", "True", "function", "True"]
