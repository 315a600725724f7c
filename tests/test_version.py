"""One version: the package metadata, ``cbopt.__version__`` and ``cbopt --version`` agree."""

import importlib.metadata
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

import cbopt
from cbopt.cli import main

PYPROJECT = Path(__file__).resolve().parents[1] / "pyproject.toml"


def test_version_is_the_metadata_version():
    assert cbopt.__version__ == importlib.metadata.version("cbopt")


def test_installed_metadata_matches_pyproject():
    declared = tomllib.loads(PYPROJECT.read_text())["project"]["version"]
    assert cbopt.__version__ == declared, "reinstall: pip install -e ."


def test_cli_version_flag(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out.strip() == f"cbopt {cbopt.__version__}"


def test_console_script_prints_the_version():
    out = subprocess.run(
        [sys.executable, "-m", "cbopt.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert out.split() == ["cbopt", importlib.metadata.version("cbopt")]
