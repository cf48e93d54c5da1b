"""Order statistics of benchmark runs that stay observed values.

A run without a solution has an infinite time and cost, so the statistics
must keep infinities meaningful: a median between a finite and an infinite
value is the infinite one (not NaN), and quantiles are nearest-rank.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


def nearest_rank(values: Sequence[float], q: float) -> float:
    """The nearest-rank ``q``-quantile (an observed value; NaN for no values)."""
    if not values:
        return math.nan
    s = sorted(values)
    k = min(len(s) - 1, max(0, math.ceil(q * len(s)) - 1))
    return s[k]


def median(values: Sequence[float]) -> float:
    """Median; with infinities it stays an observed value on the infinite side."""
    if not values:
        return math.nan
    s = sorted(values)
    mid = len(s) // 2
    if len(s) % 2:
        return s[mid]
    lo, hi = s[mid - 1], s[mid]
    return hi if (math.isinf(lo) or math.isinf(hi)) else 0.5 * (lo + hi)
