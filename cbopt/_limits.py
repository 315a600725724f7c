"""Up-front limits of a request: memory estimates and short error texts.

Private module. A request whose estimated memory exceeds `memory_budget` is
refused with a `TooLargeError` that gives the estimate, before anything is
allocated or computed. Error messages quote user input and label lists through
`short_text` and `short_list`, so no message grows with the input.
"""

from __future__ import annotations

import os
from collections.abc import Iterable

from .errors import TooLargeError

MEMORY_FRACTION = 0.5
"""Share of the machine's physical memory one request may plan to use."""
_FALLBACK_MEMORY = 4 * 2**30  # where the OS does not say how much there is


def memory_budget() -> int:
    """Bytes one request may use: `MEMORY_FRACTION` of the physical memory.

    Examples
    --------
    >>> memory_budget() > 2**20
    True
    """
    try:
        total = os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        total = _FALLBACK_MEMORY
    return int(MEMORY_FRACTION * (total if total > 0 else _FALLBACK_MEMORY))


def format_bytes(n: float) -> str:
    """``1536`` -> ``'1.5 KiB'``.

    Examples
    --------
    >>> format_bytes(7.28 * 2**40)
    '7.3 TiB'
    >>> format_bytes(1e30)
    '9.1e+17 TiB'
    """
    value = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if value < 1024:
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    return f"{value:.1f} TiB" if value < 1e4 else f"{value:.2g} TiB"


def check_memory(nbytes: float, what: str, hint: str) -> None:
    """Raise `TooLargeError` if `nbytes` exceed the `memory_budget`.

    Parameters
    ----------
    nbytes : float
        Estimated peak memory of the request (bytes).
    what : str
        The request, e.g. ``"--samples 1000000000000"``.
    hint : str
        What to change, e.g. ``"ask for fewer samples"``.

    Examples
    --------
    >>> check_memory(1e15, "--samples 1e14", "ask for fewer samples")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    cbopt.errors.TooLargeError: --samples 1e14 needs about 909.5 TiB of memory, more than ...
    """
    budget = memory_budget()
    if not nbytes <= budget:
        raise TooLargeError(
            f"{what} needs about {format_bytes(nbytes)} of memory, more than the "
            f"{format_bytes(budget)} one request may use here: {hint}"
        )


SCREEN_BYTES = 400 * 2**20
"""Most memory of one chunk of collision screening (its oversampled output and checks)."""
AGENT_BYTES = 8_000
"""Memory per agent besides the samples (model, integrator, classification work)."""


def trajectory_bytes(samples: int, agents: int) -> float:
    """Estimated peak memory (bytes) of a simulation with `samples` output samples, and its uses.

    The states, the shape views (`Trajectory.kappa` and the others, built when a
    caller asks for them) and their temporaries hold about twelve copies of the
    ``(samples, agents, 3)`` float64 output, plus a per-row overhead: the
    budget of a command or study case that may read all of them. `run_bytes`
    is what `cbopt.simulate.simulate` and `cbopt.classify.classify` need.

    Examples
    --------
    >>> format_bytes(trajectory_bytes(2001, 4))
    '2.6 MiB'
    """
    return float(samples) * (12 * 24 * agents + 200)


def run_bytes(samples: int, agents: int) -> float:
    """Estimated peak memory (bytes) of a simulation with `samples` output samples, classified.

    A run keeps its requested samples (``24 n`` bytes each, plus the time and a
    little bookkeeping) and, while it integrates, one chunk of oversampled
    output for the collision screening (at most `SCREEN_BYTES`, eight
    sub-samples per sample when that is less); the model, its integrators and
    the classification's chunked continuation take about `AGENT_BYTES` per agent.

    Examples
    --------
    >>> format_bytes(run_bytes(2001, 4))
    '3.3 MiB'
    >>> format_bytes(run_bytes(1001, 100_000))
    '3.4 GiB'
    """
    kept = float(samples) * (24 * agents + 64)
    screen = min(float(SCREEN_BYTES), 2.0 * 8 * 24 * agents * float(samples))
    return kept + screen + AGENT_BYTES * agents


def short_text(text: str, limit: int = 60) -> str:
    """`repr` of `text`, cut to about `limit` characters with its length noted.

    Examples
    --------
    >>> short_text("1>2,2>1")
    "'1>2,2>1'"
    >>> short_text("x" * 100, 10)
    "'xxxxxxxxxx...' (100 characters)"
    """
    if len(text) <= limit:
        return repr(text)
    head = repr(text[:limit])
    return f"{head[:-1]}...{head[-1]} ({len(text)} characters)"


def short_list(items: Iterable[object], limit: int = 5, noun: str = "agents") -> str:
    """Comma-separated items, the first `limit` of a longer list and the count.

    Examples
    --------
    >>> short_list([1, 2, 3])
    '1, 2, 3'
    >>> short_list(range(10000))
    '0, 1, 2, 3, 4, ... (10000 agents)'
    """
    items = list(items)
    text = ", ".join(str(item) for item in items[:limit])
    return text if len(items) <= limit else f"{text}, ... ({len(items)} {noun})"
