"""``python -m cbopt.bench [--quick]``: run the benchmarks and print the table."""

import sys

from . import TARGETS, format_table, run_benchmarks

print(format_table(run_benchmarks(quick="--quick" in sys.argv[1:], targets=TARGETS)))
