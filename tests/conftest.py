"""Test configuration: deterministic hypothesis runs in CI (CI=true), random locally."""

import os

import matplotlib
from hypothesis import settings

matplotlib.use("Agg")

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

# Compiling a right-hand side costs ~0.3 s per graph structure and the suite
# builds hundreds of small ones: compile from 64 agents on here (the product
# default compiles all sizes; tests that need the compiled path for small
# systems set the variable themselves).
os.environ.setdefault("CBOPT_COMPILE_MIN_AGENTS", "64")
