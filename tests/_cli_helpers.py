"""In-process ``cbopt`` calls shared by the command-line tests of issue 15's flags."""

import json
import shlex

import pytest

from cbopt.cli import main


def run(capsys, *argv):
    """Run ``cbopt argv`` in-process; return (exit code, stdout, stderr)."""
    argv = [str(a) for a in argv]
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse: --help, usage errors
        code = 0 if exc.code is None else exc.code
    except Exception as exc:
        pytest.fail(
            f"`cbopt {shlex.join(argv)}` raised {type(exc).__name__}: {exc} "
            "(bad input must exit 2 with a one-line message, no traceback)"
        )
    out, err = capsys.readouterr()
    return code, out, err


def run_json(capsys, *argv):
    """Run a ``--json`` command and return its one JSON object."""
    code, out, err = run(capsys, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def assert_bad(capsys, argv, *fragments):
    """Exit 2, nothing on stdout, at most 3 lines on stderr naming every fragment."""
    code, out, err = run(capsys, *argv)
    assert code == 2, (code, out, err)
    assert out == ""
    assert "Traceback" not in err and 1 <= len(err.strip().splitlines()) <= 3, err
    for fragment in fragments:
        assert fragment in err, (fragment, err)
    return err
