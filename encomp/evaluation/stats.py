"""Confidence intervals for the evaluation's figures (evaluation layer)."""
from __future__ import annotations

import math

import numpy as np

__all__ = ["wilson_interval", "mean_interval"]


def wilson_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval ``(lo, hi)`` of a rate of ``k`` successes in ``n`` trials at
    ``z`` (1.96: 95 %); ``(nan, nan)`` for ``n = 0``."""
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (max(0.0, c - h), min(1.0, c + h))


def mean_interval(x, bounds: tuple[float, float] | None = None) -> tuple[float, float, float, int]:
    """``(mean, lo, hi, n)``: the mean of the finite values of ``x`` (None and NaN dropped) with
    its Student-t 95 % interval; ``bounds`` clips the interval to the metric's range. With one
    value ``lo``/``hi`` are NaN; with none all three are NaN."""
    a = np.asarray([v for v in x if v is not None and math.isfinite(v)], dtype=float)
    if len(a) == 0:
        return (math.nan, math.nan, math.nan, 0)
    m = float(a.mean())
    if len(a) < 2:
        return (m, math.nan, math.nan, 1)
    from scipy import stats

    h = float(stats.t.ppf(0.975, len(a) - 1) * a.std(ddof=1) / math.sqrt(len(a)))
    lo, hi = m - h, m + h
    if bounds is not None:
        lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
    return (m, lo, hi, int(len(a)))
