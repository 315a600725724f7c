"""Shared pieces of the command line: system arguments, checked values, outputs, JSON.

Everything a command is given is checked before it does any work: numbers and
counts by the argparse types `number` and `count` (one ASCII-digit integer
grammar, the angle module's expression grammar for numbers), output files and
folders by `output_file` and `output_folder` (suffix, not a folder, a writable
place to create it in), and sizes by `cbopt._limits.check_memory`.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
import tempfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from .._limits import short_text
from ..angles import parse_angle_list, parse_number
from ..errors import CBoptError, OutputError, ParameterError
from ..graph import PursuitGraph
from ..system import CBSystem

__all__ = [
    "ANIMATION_SUFFIXES",
    "EXIT_BAD_INPUT",
    "FIGURE_SUFFIXES",
    "MAX_ANGLE",
    "MAX_MESSAGE",
    "REPORT_SUFFIXES",
    "Parser",
    "add_system_args",
    "check_angle",
    "count",
    "header",
    "jsonable",
    "number",
    "output_file",
    "output_folder",
    "path_arg",
    "print_json",
    "short_message",
    "system_from_args",
]

EXIT_BAD_INPUT = 2
FIGURE_SUFFIXES = (".png", ".pdf", ".svg")
"""What the figure writers of `cbopt.plotting` accept (``.png`` is added when none)."""
ANIMATION_SUFFIXES = (".gif",)
REPORT_SUFFIXES = (".md",)
MAX_ANGLE = 1e6
"""Largest ``|angle|`` (radians) the command line takes: 1e6 rad is ~160,000 turns, and
wrapping keeps ~10 of its digits (at 1e16 none are left)."""
MAX_MESSAGE = 400
"""Longest error line the command line prints (characters)."""
_INTEGER = re.compile(r"[+-]?[0-9]+")


def short_message(message: str, lines: int = 1) -> str:
    """At most `lines` lines of at most `MAX_MESSAGE` characters each."""
    kept = [
        line if len(line) <= MAX_MESSAGE else line[: MAX_MESSAGE - 3] + "..."
        for line in str(message).strip().splitlines()[:lines] or [""]
    ]
    return "\n".join(kept)


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are one line on stderr with exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"cbopt: error: {short_message(message)}\n")


# ---------------------------------------------------------- checked values
def count(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """Argparse type: an integer of ASCII digits in ``[lo, hi]``."""

    def parse(text: str) -> int:
        if not _INTEGER.fullmatch(text.strip()):
            raise argparse.ArgumentTypeError(f"expected an integer, got {short_text(text)}")
        value = int(text)
        if value < lo or (hi is not None and value > hi):
            where = f">= {lo}" if hi is None else f"in {lo}..{hi}"
            raise argparse.ArgumentTypeError(f"must be an integer {where}, got {value}")
        return value

    return parse


def number(lo: float = -math.inf, hi: float = math.inf, *, open_lo: bool = False):
    """Argparse type: a finite number expression (``1e-8``, ``pi/2``) in ``[lo, hi]``.

    ``open_lo`` excludes `lo` itself (``number(0, open_lo=True)``: > 0).
    """

    def parse(text: str) -> float:
        if text.strip().lower().lstrip("+-") in ("inf", "infinity", "nan"):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {short_text(text)}")
        try:
            value = parse_number(text)
        except CBoptError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from None
        below = value <= lo if open_lo else value < lo
        if below or value > hi:
            left = "(" if open_lo else "["
            raise argparse.ArgumentTypeError(f"must be in {left}{lo:g}, {hi:g}], got {text}")
        return value

    return parse


def path_arg(text: str) -> Path:
    """Argparse type: a non-empty path."""
    if not text.strip() or "\0" in text:
        raise argparse.ArgumentTypeError(f"needs a file or folder name, got {short_text(text)}")
    return Path(text)


# ---------------------------------------------------------------- outputs
def _creatable(path: Path, flag: str, start: Path | None = None) -> None:
    """Refuse `path` unless the nearest existing folder at or above `start` takes files.

    `start` defaults to the parent of `path`; missing folders below it are made later.
    """
    parent = path.parent if start is None else start
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise OutputError(f"{flag} {path}: {parent} is a file, not a folder")
    try:  # permissions alone do not tell (root, read-only mounts, /proc)
        with tempfile.TemporaryFile(dir=parent):
            pass
    except OSError as exc:
        raise OutputError(
            f"{flag} {path}: cannot create anything in {parent} ({exc.strerror})"
        ) from None


def output_file(
    path: Path | None, flag: str, suffixes: Sequence[str], default: str | None = None
) -> Path | None:
    """The file `flag` names, checked before any work (None stays None).

    `default` is added when the name has no suffix (as the writers do); any other
    suffix must be one of `suffixes`. The path must not be a folder, an existing
    file must be writable, and a missing one creatable (missing folders are made).
    """
    if path is None:
        return None
    if path.is_dir():
        raise OutputError(f"{flag} {path} is a folder: give a file name such as {path / 'x'}")
    if not path.suffix and default:
        path = path.with_suffix(default)
    if path.suffix.lower() not in suffixes:
        raise OutputError(
            f"{flag} {path}: cannot write a {path.suffix or 'suffix-less'} file; use a name "
            f"ending in {', '.join(suffixes)}"
        )
    if path.is_dir():
        raise OutputError(f"{flag} {path} is a folder: give a file name such as {path / 'x'}")
    if path.exists():
        try:
            with path.open("ab"):  # opened for writing, not changed
                pass
        except OSError as exc:
            raise OutputError(f"{flag} {path}: cannot write it ({exc.strerror})") from None
        return path
    _creatable(path, flag)
    return path


def output_folder(path: Path | None, flag: str) -> Path | None:
    """The folder `flag` names, checked before any work (None stays None)."""
    if path is None:
        return None
    if path.exists() and not path.is_dir():
        raise OutputError(f"{flag} {path} is a file: give a folder")
    _creatable(path, flag, start=path)
    return path


# ---------------------------------------------------------------- systems
FROM_FILE = " (or @FILE to read it from a file, one entry a line allowed; - for stdin)"


def add_system_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--graph",
        required=True,
        help='pursuit graph, "i>j" arcs: agent i pursues agent j, e.g. "1>2,2>3,3>1,4>1"'
        + FROM_FILE,
    )
    p.add_argument(
        "--alpha",
        required=True,
        help='bearing angles: "1=pi/3,2=4*pi/3,..." or a list in agent order; '
        "numbers are radians, 'deg' suffix for degrees" + FROM_FILE,
    )
    p.add_argument(
        "--mu",
        default="1",
        help="CB gain: one number for all agents, or '1=0.5,2=1'" + FROM_FILE,
    )


def argument_text(value: str, flag: str, *, stdin: TextIO | None = None) -> str:
    """The text `flag` stands for: `value` itself, a file's (``@FILE``) or stdin's (``-``).

    File and stdin text may hold one entry a line (``#`` starts a comment); lines
    are joined by commas, so a graph file is the same ``"i>j"`` text as the flag.

    Examples
    --------
    >>> argument_text("1>2,2>1", "--graph")
    '1>2,2>1'
    >>> import io
    >>> argument_text("-", "--graph", stdin=io.StringIO("1>2\\n2>1, # a 2-cycle\\n\\n3>1\\n"))
    '1>2,2>1,3>1'
    """
    if value != "-" and not value.startswith("@"):
        return value
    if value == "-":
        text = (sys.stdin if stdin is None else stdin).read()
        where = f"{flag} - (stdin)"
    else:
        path = Path(value[1:])
        if not value[1:].strip():
            raise ParameterError(f"{flag} @: give a file name after @, e.g. {flag} @graph.txt")
        if not path.is_file():
            why = "is a folder" if path.is_dir() else "does not exist"
            raise ParameterError(f"{flag} {value}: {path} {why}; give a text file")
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            raise ParameterError(f"{flag} {value}: {path} is not UTF-8 text") from None
        where = f"{flag} {value}"
    entries = [line.split("#", 1)[0].strip().strip(",").strip() for line in text.splitlines()]
    joined = ",".join(e for e in entries if e)
    if not joined:
        raise ParameterError(f"{where} is empty: put the value in it, one entry a line")
    return joined


def _system_texts(args: argparse.Namespace) -> tuple[str, str, str]:
    """``--graph``, ``--alpha`` and ``--mu`` as text (files and stdin read; stdin once)."""
    flags = ("--graph", "--alpha", "--mu")
    values = (args.graph, args.alpha, args.mu)
    from_stdin = [f for f, v in zip(flags, values, strict=True) if v == "-"]
    if len(from_stdin) > 1:
        raise ParameterError(
            f"{' and '.join(from_stdin)} both read stdin (-): give at most one as -, the "
            "others as text or @FILE"
        )
    graph, alpha, mu = (argument_text(v, f) for f, v in zip(flags, values, strict=True))
    return graph, alpha, mu


def check_angle(value: float, what: str) -> float:
    """`value` if it is within `MAX_ANGLE` of zero (wrapping a larger one loses all digits)."""
    if not abs(value) <= MAX_ANGLE:
        raise ParameterError(
            f"{what} is {value:g} rad: angles are 2 pi-periodic, give one within "
            f"{MAX_ANGLE:g} rad of zero"
        )
    return value


def system_from_args(args: argparse.Namespace) -> CBSystem:
    """Build the `CBSystem` named by ``--graph``, ``--alpha`` and ``--mu``."""
    graph_text, alpha_text, mu_text = _system_texts(args)
    graph = PursuitGraph.from_string(graph_text)
    alpha = parse_angle_list(alpha_text, graph.labels)
    for label, value in alpha.items():
        check_angle(value, f"alpha of agent {label}")
    if "=" in mu_text or "," in mu_text:
        mu = parse_angle_list(mu_text, graph.labels, parse=parse_number, name="mu")
    else:
        mu = dict.fromkeys(graph.labels, parse_number(mu_text))
    return CBSystem(
        graph, tuple(alpha[lab] for lab in graph.labels), tuple(mu[lab] for lab in graph.labels)
    )


# ------------------------------------------------------------------- JSON
def jsonable(obj):
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def print_json(obj) -> None:
    print(json.dumps(jsonable(obj), indent=2))


def header(system: CBSystem) -> dict:
    """The system part of every JSON answer: graph, alpha and mu per label."""
    g = system.graph
    return {
        "graph": g.to_string(),
        "alpha": dict(zip(g.labels, system.alpha, strict=True)),
        "mu": dict(zip(g.labels, system.mu, strict=True)),
    }
