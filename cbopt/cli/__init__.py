"""The ``cbopt`` command line.

Every command takes ``--help``; most take ``--json`` and then print exactly one
JSON object on stdout. Bad input exits with code 2 and a one-line message on
stderr naming what to change (no traceback), checked before any work is done.
An unexpected exception is a bug in cbopt: it exits with code 1 and a one-line
"internal error" (``CBOPT_DEBUG=1`` shows the traceback). One module per command
group; each adds its parsers.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from collections.abc import Sequence

from .. import __version__
from ..errors import CBoptError
from . import analysis, bench, linear, maps, place, robust, simulate, study
from . import export as export_cli
from .common import EXIT_BAD_INPUT, Parser, short_message

__all__ = [
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "build_parser",
    "main",
]

EXIT_INTERNAL = 1
EXIT_INTERRUPTED = 130
EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command killed by it


def build_parser() -> argparse.ArgumentParser:
    """The full ``cbopt`` argument parser."""
    parser = Parser(
        prog="cbopt",
        description="Constant-bearing pursuit collectives: simulate, analyse, place agents.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    simulate.add_parser(sub)
    simulate.add_demo_parser(sub)
    analysis.add_equilibria_parser(sub)
    analysis.add_stability_parser(sub)
    analysis.add_periodic_parser(sub)
    analysis.add_locus_parser(sub)
    linear.add_linearize_parser(sub)
    linear.add_lqr_parser(sub)
    maps.add_map_parser(sub)
    bench.add_parser(sub)
    place.add_parser(sub)
    export_cli.add_parser(sub)
    study.add_parser(sub)
    robust.add_parser(sub)
    return parser


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush cannot fail again."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    os.close(devnull)


def _fail(message: str, code: int, lines: int = 1) -> int:
    print(short_message(message, lines), file=sys.stderr)
    return code


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cbopt`` console script.

    Returns the exit code: 0 done, 1 an internal error (or what a command
    documents, e.g. infeasible placements, failed study cases), 2 bad input,
    130 interrupted.
    """
    args = build_parser().parse_args(argv)
    with warnings.catch_warnings(record=True) as caught:  # shown only after a success
        try:
            code = int(args.run(args) or 0)
        except CBoptError as exc:
            return _fail(f"cbopt: error: {exc}", EXIT_BAD_INPUT)
        except MemoryError:
            return _fail(
                "cbopt: error: out of memory: ask for a smaller run (fewer samples, agents "
                "or points)",
                EXIT_BAD_INPUT,
            )
        except BrokenPipeError:  # the reader of stdout left (`cbopt ... | head`): stop quietly
            _silence_stdout()
            return EXIT_BROKEN_PIPE
        except OSError as exc:  # a file that cannot be read or written
            where = f"{exc.filename}: " if exc.filename else ""
            return _fail(f"cbopt: error: {where}{exc.strerror or exc}", EXIT_BAD_INPUT)
        except KeyboardInterrupt:
            return _fail("cbopt: interrupted", EXIT_INTERRUPTED)
        except Exception as exc:
            if os.environ.get("CBOPT_DEBUG", "") not in ("", "0"):
                raise
            return _fail(
                f"cbopt: internal error: {type(exc).__name__}: {short_message(str(exc))} "
                "(a bug in cbopt: please report it; set CBOPT_DEBUG=1 to see the traceback)",
                EXIT_INTERNAL,
            )
    for w in caught:  # a successful run shows its warnings, each once
        warnings.showwarning(w.message, w.category, w.filename, w.lineno)
    return code
