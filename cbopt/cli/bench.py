"""``cbopt bench``."""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

from ..errors import CBoptError
from .common import jsonable, output_file, output_folder, path_arg

__all__ = [
    "add_parser",
]


# -------------------------------------------------------------------- bench
def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks side by side against plain numpy/scipy baselines",
        description="Run cbopt and the baseline a user would write (numpy RHS, "
        "scipy solve_ivp) in the same process, alternating, several repeats; check they "
        "agree, report medians, spread and ratio = baseline time / cbopt time. A full run "
        "without --json writes results/bench/; --quick and --json write there only with --out.",
    )
    p.add_argument("--quick", action="store_true", help="fewer repeats, smaller sizes")
    p.add_argument(
        "--json",
        type=path_arg,
        metavar="FILE",
        help="also write the results as a JSON list to FILE (.json)",
    )
    p.add_argument(
        "--out",
        type=path_arg,
        help="folder for bench.json and bench.md (default: results/bench for a full run "
        "without --json; otherwise none)",
    )
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    if importlib.util.find_spec("scipy") is None:
        raise CBoptError("cbopt bench needs scipy for its baselines: pip install scipy")
    out = args.out
    if out is None and not (args.quick or args.json):
        out = Path("results/bench")  # the committed full-run results
    if out is not None:
        output_folder(out, "--out")
        for name in ("bench.json", "bench.md"):
            output_file(out / name, "--out", (".json", ".md"))
    json_path = output_file(args.json, "--json", (".json",), ".json")
    from ..bench import TARGETS, environment, format_notes, format_table, run_benchmarks

    results = run_benchmarks(quick=args.quick, targets=TARGETS)
    rows = [r.as_dict() for r in results]
    table = format_table(results)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "bench.json").write_text(json.dumps(jsonable(rows), indent=2))
        env = ", ".join(f"{k} {v}" for k, v in environment().items())
        notes = format_notes(results)
        (out / "bench.md").write_text(f"# cbopt bench\n\n{env}\n\n{table}\n\n## Notes\n\n{notes}\n")
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(jsonable(rows), indent=2))
    print()
    print(table)
    return 0
