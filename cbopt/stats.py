"""Uncertainty of Monte-Carlo fractions: Wilson score intervals.

A study that runs ``n`` random cases and sees an outcome ``count`` times reports
the fraction ``count / n`` with its 95 % Wilson score interval (Wilson 1927),
which, unlike the normal approximation, stays inside [0, 1] and is sensible at 0
and ``n`` counts::

    centre = (p + z^2 / (2n)) / (1 + z^2 / n)
    half   = z / (1 + z^2 / n) * sqrt(p (1 - p) / n + z^2 / (4 n^2))

with ``p = count / n`` and ``z`` the standard normal quantile of ``(1 + confidence) / 2``
(1.959964 for 95 %).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from statistics import NormalDist

from .errors import ParameterError

__all__ = ["CONFIDENCE", "Fraction", "fraction", "wilson_interval"]

CONFIDENCE = 0.95


def wilson_interval(count: int, n: int, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Wilson score interval ``(low, high)`` of the fraction ``count / n``.

    Parameters
    ----------
    count : int
        Cases with the outcome, ``0 <= count <= n``.
    n : int
        Cases in all, ``n >= 1``.
    confidence : float
        Two-sided confidence level in (0, 1) (default 0.95).

    Raises
    ------
    ParameterError
        On counts out of range or a confidence outside (0, 1).

    Examples
    --------
    >>> lo, hi = wilson_interval(178, 200)
    >>> round(lo, 4), round(hi, 4)
    (0.8391, 0.9262)
    >>> wilson_interval(0, 10)[0]
    0.0
    """
    if isinstance(count, bool) or isinstance(n, bool) or int(count) != count or int(n) != n:
        raise ParameterError(f"count and n must be integers, got {count!r} and {n!r}")
    if not (n >= 1 and 0 <= count <= n):
        raise ParameterError(f"need 0 <= count <= n and n >= 1, got count={count}, n={n}")
    if not 0.0 < confidence < 1.0:
        raise ParameterError(f"confidence must be in (0, 1), got {confidence!r}")
    z = NormalDist().inv_cdf(0.5 + confidence / 2.0)
    p = count / n
    scale = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / scale
    half = z / scale * math.sqrt(p * (1.0 - p) / n + z * z / (4.0 * n * n))
    low = 0.0 if count == 0 else max(0.0, centre - half)
    high = 1.0 if count == n else min(1.0, centre + half)
    return low, high


@dataclass(frozen=True)
class Fraction:
    """A Monte-Carlo fraction with its Wilson interval.

    Attributes
    ----------
    count, n : int
        Cases with the outcome, cases in all.
    fraction : float
        ``count / n``.
    low, high : float
        The Wilson score interval at `confidence`.
    confidence : float
    """

    count: int
    n: int
    fraction: float
    low: float
    high: float
    confidence: float = CONFIDENCE

    def as_dict(self) -> dict:
        """JSON form ``{"count", "n", "fraction", "wilson_95": [low, high]}``."""
        key = f"wilson_{round(100 * self.confidence):d}"
        return {"count": self.count, "n": self.n, "fraction": self.fraction,
                key: [self.low, self.high]}  # fmt: skip

    def __str__(self) -> str:
        pct = round(100 * self.confidence)
        return (
            f"{self.fraction:.1%} ({pct} % CI {self.low:.1%}-{self.high:.1%}; "
            f"{self.count}/{self.n})"
        )


def fraction(count: int, n: int, confidence: float = CONFIDENCE) -> Fraction:
    """`Fraction` of ``count / n`` with its Wilson interval.

    Examples
    --------
    >>> print(fraction(178, 200))
    89.0% (95 % CI 83.9%-92.6%; 178/200)
    """
    low, high = wilson_interval(count, n, confidence)
    return Fraction(int(count), int(n), count / n, low, high, confidence)
