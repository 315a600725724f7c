"""The shape of the code: no function in cbopt/ is over 80 lines of code.

Lines of code are the lines a function spans without its docstring, blank
lines and comment-only lines (nested functions count towards their parent too).
"""

import ast
import functools
from pathlib import Path

import cbopt

ROOT = Path(cbopt.__file__).parent
MAX_CODE_LINES = 80


def code_lines(node: ast.FunctionDef | ast.AsyncFunctionDef, lines: list[str]) -> int:
    """Lines of `node` that are code (not its docstring, blank or only a comment)."""
    skip = set()
    first = node.body[0]
    if isinstance(first, ast.Expr) and isinstance(first.value, ast.Constant):
        if isinstance(first.value.value, str):
            skip = set(range(first.lineno, first.end_lineno + 1))
    count = 0
    for number in range(node.lineno, node.end_lineno + 1):
        text = lines[number - 1].strip()
        if number not in skip and text and not text.startswith("#"):
            count += 1
    return count


@functools.cache
def _lengths() -> dict[str, int]:
    out = {}
    for path in sorted(ROOT.rglob("*.py")):
        source = path.read_text()
        lines = source.splitlines()
        for node in ast.walk(ast.parse(source)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                name = f"{path.relative_to(ROOT).as_posix()}::{node.name}:{node.lineno}"
                out[name] = code_lines(node, lines)
    return out


def test_the_counter_counts_code_only():
    source = '''def f(x):
    """Doc
    string."""

    # a comment
    y = x + 1  # a trailing comment
    return (
        y
    )
'''
    node = ast.parse(source).body[0]
    assert code_lines(node, source.splitlines()) == 5  # def, y =, return ( y )


def test_no_function_is_over_80_lines_of_code():
    long = {name: n for name, n in _lengths().items() if n > MAX_CODE_LINES}
    assert not long, f"functions over {MAX_CODE_LINES} code lines: {long}"
    assert len(_lengths()) > 500  # the scan saw the package
