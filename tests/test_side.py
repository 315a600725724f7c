"""`cbopt._side`: one forked worker beside the caller, or inline when forking is unsafe."""

from __future__ import annotations

import os
import subprocess
import sys
import threading

import pytest

from cbopt._side import InlineExecutor, fork_is_safe, side_executor


def test_inline_executor_delivers_results_and_errors():
    ex = InlineExecutor()
    assert ex.submit(pow, 2, 10).result() == 1024
    with pytest.raises(ZeroDivisionError):
        ex.submit(lambda: 1 / 0).result()


def test_another_thread_makes_forking_unsafe_and_the_work_run_inline():
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        assert not fork_is_safe()
        with side_executor() as ex:
            assert isinstance(ex, InlineExecutor)
            assert ex.submit(threading.get_ident).result() == threading.get_ident()
    finally:
        stop.set()
        thread.join()


CHILD = """
import os, sys
from cbopt._side import fork_is_safe, side_executor, side_result
assert fork_is_safe(), "a fresh single-threaded interpreter may fork"
with side_executor() as ex:
    print(ex.submit(os.getpid).result() != os.getpid())
    try:
        ex.submit(int, "x").result()
    except ValueError as exc:
        print("raised", type(exc).__name__)
    died = ex.submit(os._exit, 3)  # the worker dies under its task
    print(side_result(died, lambda: "run again inline"))
import heyoka  # noqa: F401
print(fork_is_safe())
"""


def test_a_fresh_process_forks_its_worker_and_survives_the_worker_dying():
    pytest.importorskip("heyoka")
    if not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2:
        pytest.skip("the side worker forks on Linux with two or more CPUs only")
    done = subprocess.run(
        [sys.executable, "-c", CHILD], capture_output=True, text=True, timeout=120
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:4] == ["True", "raised ValueError", "run again inline", "False"]


REPORT = """
import math, sys, threading
from cbopt import cb_system
from cbopt._side import fork_is_safe
from cbopt.report import write_stability_report
from cbopt.stability import stability_all
alpha = [math.pi / 3, math.pi / 4, 5 * math.pi / 12, math.pi / 6, 0.4, 2.0]
system = cb_system("1>2,2>3,3>1,4>1,5>2,6>4", alpha)
if sys.argv[2] == "inline":  # another thread: this process may not fork, all is drawn here
    threading.Thread(target=threading.Event().wait, daemon=True).start()
print(fork_is_safe())
write_stability_report(system, stability_all(system), sys.argv[1], locus_points=61)
"""


def test_a_report_drawn_with_a_forked_worker_equals_one_drawn_in_one_process(tmp_path):
    """The loci the worker draws are the same files, and the Markdown the same text."""
    if not sys.platform.startswith("linux") or (os.cpu_count() or 1) < 2:
        pytest.skip("the side worker forks on Linux with two or more CPUs only")
    for mode, forks in (("forked", "True"), ("inline", "False")):
        done = subprocess.run(
            [sys.executable, "-c", REPORT, str(tmp_path / mode / "r.md"), mode],
            capture_output=True, text=True, timeout=300, env={**os.environ, "MPLBACKEND": "Agg"},
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        assert done.stdout.strip() == forks
    forked, inline = tmp_path / "forked", tmp_path / "inline"
    figures = sorted(p.name for p in forked.glob("*.png"))
    assert len(figures) >= 6 and figures == sorted(p.name for p in inline.glob("*.png"))
    assert (forked / "r.md").read_text() == (inline / "r.md").read_text()
    for name in figures:
        assert (forked / name).read_bytes() == (inline / name).read_bytes(), name
