"""A reader that leaves early (`cbopt ... | head`) ends cbopt quietly."""

from __future__ import annotations

import subprocess
import sys


def test_closed_stdout_ends_quietly_with_the_sigpipe_code():
    cmd = [sys.executable, "-m", "cbopt.cli", "equilibria", "--graph", "1>2,2>3,3>1"]
    cmd += ["--alpha", "pi/3,pi/3,pi/3"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    proc.stdout.close()  # before cbopt has imported anything: its first write fails
    err = proc.stderr.read()
    assert proc.wait(timeout=120) == 141
    assert err == ""
