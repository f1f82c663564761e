"""Statistics of a campaign: confidence bounds of a success probability (Clopper-Pearson exact,
Wilson score), a distribution-free upper confidence bound of a percentile (order statistic), the
zero-failure demonstration size, and Spearman rank correlation. Pure functions of numbers.

``scipy.stats`` (~0.4 s to import) is imported by the functions that use it, so that a campaign
worker process, which never computes statistics, does not pay for it at start-up.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.special import ndtri

__all__ = ["clopper_pearson", "wilson", "percentile_upper_bound", "percentile_lower_bound",
           "runs_needed", "spearman"]


def clopper_pearson(k: int, n: int, confidence: float) -> tuple:
    """One-sided exact (Clopper-Pearson) bounds ``(lower, upper)`` of a probability from ``k``
    successes in ``n`` trials: ``P(p >= lower) >= confidence`` and likewise for ``upper``."""
    if n <= 0:
        return 0.0, 1.0
    from scipy.stats import beta
    a = 1.0 - confidence
    lo = 0.0 if k == 0 else float(beta.ppf(a, k, n - k + 1))
    hi = 1.0 if k == n else float(beta.ppf(confidence, k + 1, n - k))
    return lo, hi


def wilson(k: int, n: int, confidence: float) -> tuple:
    """One-sided Wilson score bounds ``(lower, upper)`` at ``confidence``."""
    if n <= 0:
        return 0.0, 1.0
    z = float(ndtri(confidence))
    p = k / n
    den = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, centre - half), min(1.0, centre + half)


def percentile_upper_bound(values, percentile: float, confidence: float):
    """Distribution-free upper confidence bound of the ``percentile`` (%) of the population the
    finite ``values`` are a sample of: the order statistic ``x_(r)`` with the smallest ``r`` for
    which ``P(Binomial(n, p) <= r - 1) >= confidence``. None when ``n`` is too small (even the
    largest value is not a bound at that confidence)."""
    x = np.sort(np.asarray(values, float))
    n = x.size
    if n == 0:
        return None
    from scipy.stats import binom
    p = percentile / 100.0
    r = np.arange(1, n + 1)
    ok = binom.cdf(r - 1, n, p) >= confidence
    if not ok.any():
        return None
    return float(x[int(np.argmax(ok))])


def percentile_lower_bound(values, percentile: float, confidence: float):
    """Distribution-free lower confidence bound of the ``percentile`` (%): the bound of the
    upper tail mirrored (for requirements of the form ``figure >= min``)."""
    ub = percentile_upper_bound(-np.asarray(values, float), 100.0 - percentile, confidence)
    return None if ub is None else -ub


def runs_needed(probability: float, confidence: float) -> int:
    """Runs with no failure needed to show ``P(success) >= probability`` at ``confidence``:
    ``ceil(ln(1 - confidence) / ln(probability))`` (e.g. 852 for 99.73 % at 90 %)."""
    return int(math.ceil(math.log(1 - confidence) / math.log(probability) - 1e-12))


def spearman(x, y) -> float:
    """Spearman rank correlation of the finite pairs of ``x`` and ``y`` (NaN if fewer than 3
    pairs or either is constant); ties get average ranks."""
    from scipy.stats import rankdata
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    if ok.sum() < 3:
        return float("nan")
    rx, ry = rankdata(x[ok]), rankdata(y[ok])
    if np.ptp(rx) == 0 or np.ptp(ry) == 0:
        return float("nan")
    return float(np.corrcoef(rx, ry)[0, 1])
