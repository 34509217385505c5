"""95% confidence intervals of the benchmark's figures.

- A fraction of targets (detected, confirmed, captured): Wilson's score interval, which
  keeps inside [0, 1] and is right for small counts and fractions near 0 or 1 (it treats
  the targets as independent trials).
- A mean (time to capture, distance per run, collisions per run, wall time per run):
  Student's t interval, ``mean +- t_{0.975, n-1} s / sqrt(n)``.
- A ratio of totals over scenarios (captures / the bound's captures): percentile bootstrap
  over the scenarios (resampled whole, so the targets of one scenario stay together).
"""

import math
from typing import Sequence

import numpy as np
from scipy import stats

Z95 = float(stats.norm.ppf(0.975))


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float, float]:
    """Return ``(k / n, low, high)``: Wilson's score interval; NaNs when ``n`` is 0."""
    if n <= 0:
        return math.nan, math.nan, math.nan
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    # Rounding must not leave p outside its own interval (at k = 0 or k = n).
    return p, min(p, max(0.0, centre - half)), max(p, min(1.0, centre + half))


def mean_t(values: Sequence[float], level: float = 0.95) -> tuple[float, float, float]:
    """Return ``(mean, low, high)``: Student's t interval (the mean alone for one value)."""
    x = np.asarray(values, dtype=float)
    if not len(x):
        return math.nan, math.nan, math.nan
    m = float(x.mean())
    if len(x) < 2:
        return m, math.nan, math.nan
    half = float(stats.t.ppf(0.5 + level / 2, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return m, m - half, m + half


def bootstrap_ratio(numerators: Sequence[float], denominators: Sequence[float],
                    resamples: int = 4000, seed: int = 0) -> tuple[float, float, float]:
    """Return ``(sum num / sum den, low, high)``: percentile bootstrap over the pairs."""
    num = np.asarray(numerators, dtype=float)
    den = np.asarray(denominators, dtype=float)
    if not len(num) or den.sum() <= 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    pick = rng.integers(0, len(num), size=(resamples, len(num)))
    tops, bottoms = num[pick].sum(axis=1), den[pick].sum(axis=1)
    ratios = tops[bottoms > 0] / bottoms[bottoms > 0]
    low, high = np.percentile(ratios, [2.5, 97.5])
    return float(num.sum() / den.sum()), float(low), float(high)
