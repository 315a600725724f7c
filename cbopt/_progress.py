"""Progress of long steps on stderr, for the command line and the benchmarks.

`progress_reporter` returns a callback ``progress(done, total)``, the protocol the
long-running writers take (`cbopt.plotting.animate_trajectory`,
`cbopt.report.write_stability_report`): on a terminal it drives a transient tqdm bar;
otherwise it prints one line when the step is done (what, how many, how long), so
logs show where the time went. Standard output is never touched: a ``--json``
answer stays the only thing there.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import TextIO

Progress = Callable[[int, int], None]
"""``progress(done, total)``: `done` of `total` units of one step are finished."""


def progress_reporter(
    desc: str, unit: str = "it", *, lines: bool = True, stream: TextIO | None = None
) -> Progress:
    """A ``progress(done, total)`` callback reporting one step on `stream` (stderr).

    Parameters
    ----------
    desc : str
        What the step does (``"writing run.gif"``).
    unit : str
        What is counted (``"frame"``, ``"figure"``).
    lines : bool
        When `stream` is not a terminal, print one line as the step ends
        (``False``: stay silent there, e.g. under ``--json``).
    stream : text stream, optional
        Default ``sys.stderr``.

    Returns
    -------
    callable
        Call it with ``(done, total)`` after each unit; the step ends at
        ``done >= total``.

    Examples
    --------
    >>> import io
    >>> out = io.StringIO()
    >>> report = progress_reporter("writing a.gif", "frame", stream=out)
    >>> for k in range(3):
    ...     report(k + 1, 3)
    >>> out.getvalue().startswith("writing a.gif: 3 frames in ")
    True
    """
    out = sys.stderr if stream is None else stream
    start = time.perf_counter()
    bar = None
    terminal = bool(getattr(out, "isatty", lambda: False)())

    def report(done: int, total: int) -> None:
        nonlocal bar
        if terminal:
            if bar is None:
                from tqdm import tqdm

                bar = tqdm(total=total, desc=desc, unit=unit, leave=False, file=out)
            bar.update(done - bar.n)
            if done >= total:
                bar.close()
        elif lines and done >= total:
            plural = unit if total == 1 else unit + "s"
            seconds = time.perf_counter() - start
            print(f"{desc}: {total} {plural} in {seconds:.1f} s", file=out, flush=True)

    return report
