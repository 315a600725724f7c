"""The ``cbopt`` command line.

Every command takes ``--help``; most take ``--json`` and then print exactly one
JSON object on stdout. Bad input exits with code 2 and a one-line message on
stderr (no traceback). One module per command group; each adds its parsers.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .. import __version__
from ..errors import CBoptError
from . import analysis, bench, place, simulate, study
from .common import EXIT_BAD_INPUT, Parser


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
    bench.add_parser(sub)
    place.add_parser(sub)
    study.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``cbopt`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return int(args.run(args) or 0)
    except CBoptError as exc:
        print(f"cbopt: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except OSError as exc:  # an output path that cannot be written
        print(
            f"cbopt: error: cannot write {exc.filename or ''}: {exc.strerror or exc}",
            file=sys.stderr,
        )
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("cbopt: interrupted", file=sys.stderr)
        return 130
