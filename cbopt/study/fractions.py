"""Outcome fractions of a study part with their 95 % Wilson intervals.

A part's categorical metrics (strings and booleans, e.g. ``outcome`` or
``success``, at most `MAX_CATEGORIES` values, never messages or reasons) are
counted over its finished cases; each value's fraction carries its Wilson
interval (`cbopt.stats`), so a basin study's "89.0 % circling" reads
"89.0 % (95 % CI 83.9 %-92.6 %; 178/200)".
"""

from __future__ import annotations

from collections import Counter

from ..stats import Fraction, fraction
from .export import Record
from .records import select
from .spec import PartSpec

__all__ = ["MAX_CATEGORIES", "outcome_counts", "outcome_fractions"]

MAX_CATEGORIES = 12
"""Metrics with more values than this are not counted (they are not categories)."""


def outcome_counts(part: PartSpec, records: list[Record]) -> dict[str, Counter]:
    """Metric -> value counts over the part's finished cases (categorical metrics only)."""
    done = [r for r in records if r.status == "done"]
    flat = [select(r.flat, part.metrics) for r in done]
    keys = list(dict.fromkeys(k for f in flat for k in f))
    out = {}
    for key in keys:
        if key.endswith(("message", "reason")):
            continue
        values = [f.get(key) for f in flat]
        if not all(v is None or isinstance(v, str | bool) for v in values):
            continue
        counts = Counter("none" if v is None else str(v) for v in values)
        if len(counts) <= MAX_CATEGORIES:
            out[key] = counts
    return out


def outcome_fractions(part: PartSpec, records: list[Record]) -> dict[str, dict[str, Fraction]]:
    """Metric -> value -> `Fraction` (count, n, fraction, Wilson interval), most common first."""
    return {
        key: {v: fraction(c, sum(counts.values())) for v, c in counts.most_common()}
        for key, counts in outcome_counts(part, records).items()
    }
