"""``cbopt bench``."""

from __future__ import annotations

import argparse
import importlib.util
import json
from pathlib import Path

from ..errors import CBoptError
from .common import jsonable, output_file, output_folder, path_arg


# -------------------------------------------------------------------- bench
def add_parser(sub) -> None:
    p = sub.add_parser(
        "bench",
        help="benchmarks side by side against plain numpy/scipy baselines",
        description="Run cbopt and the baseline a user would write (numpy RHS, "
        "scipy solve_ivp) in the same process, alternating, several repeats; check they "
        "agree, report medians, spread and ratio = baseline time / cbopt time. Results go "
        "to results/bench/.",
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
        default=Path("results/bench"),
        help="folder for bench.json and bench.md (default results/bench)",
    )
    p.set_defaults(run=_run_bench)


def _run_bench(args: argparse.Namespace) -> int:
    if importlib.util.find_spec("scipy") is None:
        raise CBoptError("cbopt bench needs scipy for its baselines: pip install scipy")
    output_folder(args.out, "--out")
    for name in ("bench.json", "bench.md"):
        output_file(args.out / name, "--out", (".json", ".md"))
    json_path = output_file(args.json, "--json", (".json",), ".json")
    from ..bench import TARGETS, environment, format_notes, format_table, run_benchmarks

    results = run_benchmarks(quick=args.quick, targets=TARGETS)
    rows = [r.as_dict() for r in results]
    table = format_table(results)
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench.json").write_text(json.dumps(jsonable(rows), indent=2))
    env = ", ".join(f"{k} {v}" for k, v in environment().items())
    notes = format_notes(results)
    (args.out / "bench.md").write_text(
        f"# cbopt bench\n\n{env}\n\n{table}\n\n## Notes\n\n{notes}\n"
    )
    if json_path:
        json_path.parent.mkdir(parents=True, exist_ok=True)
        json_path.write_text(json.dumps(jsonable(rows), indent=2))
    print()
    print(table)
    return 0
