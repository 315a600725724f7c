"""``cbopt export-controller``: the CB law of every agent as deployable C code."""

from __future__ import annotations

import argparse

from .common import add_system_args, output_folder, path_arg, print_json, system_from_args

__all__ = ["add_parser"]


def add_parser(sub) -> None:
    from ..export import CFLAGS, LANGUAGES

    p = sub.add_parser(
        "export-controller",
        help="write each agent's CB controller as self-contained C99",
        description="Write cb_controller.h/.c (CasADi code generation of the CB law, each "
        "agent's alpha and mu baked in; no allocation, only libm), README.md and example.c "
        f"into --out. Tested with gcc {' '.join(CFLAGS)}.",
    )
    add_system_args(p)
    p.add_argument("--out", required=True, type=path_arg, metavar="DIR", help="output folder")
    p.add_argument("--lang", default="c", choices=LANGUAGES, help="target language (default c)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(run=_run_export)


def _run_export(args: argparse.Namespace) -> int:
    from ..export import export_controller

    system = system_from_args(args)
    folder = output_folder(args.out, "--out")
    result = export_controller(system, folder, lang=args.lang)
    if args.json:
        print_json(result.as_dict())
        return 0
    print(f"wrote {len(result.files)} files to {result.folder}:")
    for path in result.files:
        print(f"  {path.name}")
    print(f"  build: gcc -std=c99 -O2 -c {result.folder / 'cb_controller.c'}")
    return 0
