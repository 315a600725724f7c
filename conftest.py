"""Test configuration for the tests and the docstring examples (``pytest`` from the root).

Tests write only under temporary folders: one folder per session holds the
compile cache (``CBOPT_CACHE_DIR``, so the suite compiles what it needs once per
session and never touches the user's cache) and Hypothesis's storage (its example
database and constants cache, which would otherwise go to ``./.hypothesis``).
Hypothesis runs are deterministic in CI (``CI=true``), random locally.
"""

import os
import shutil
import tempfile
from pathlib import Path

import matplotlib
from hypothesis import settings
from hypothesis.configuration import set_hypothesis_home_dir

matplotlib.use("Agg")

settings.register_profile("ci", derandomize=True, database=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

# Compiling a right-hand side costs ~0.3 s per graph structure and the suite
# builds hundreds of small ones: compile from 64 agents on here (the product
# default compiles all sizes; tests that need the compiled path for small
# systems set the variable themselves).
os.environ.setdefault("CBOPT_COMPILE_MIN_AGENTS", "64")

_SESSION_DIR = Path(tempfile.mkdtemp(prefix="cbopt-tests-"))
os.environ["CBOPT_CACHE_DIR"] = str(_SESSION_DIR / "compile-cache")  # worker processes inherit it
set_hypothesis_home_dir(_SESSION_DIR / "hypothesis")


def pytest_unconfigure(config):
    shutil.rmtree(_SESSION_DIR, ignore_errors=True)
