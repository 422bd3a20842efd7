"""Confidence intervals that respect each metric: the one home of the toolkit's statistics.

Every number the toolkit reports is an estimate with a 95 % confidence
interval over episodes (and seeds), never a single run:

- rates (success): the **Wilson** score interval, which stays inside [0, 1]
  and is not degenerate at 0/N or N/N (:func:`wilson`);
- continuous metrics (errors, times, efforts): the **bootstrap percentile**
  interval of the mean (:func:`bootstrap_ci`), ``B`` resamples with a fixed
  seed so a table is reproducible byte for byte.  It stays inside the range
  of the data, so a maximum of absolute errors never gets a negative lower
  bound, and it follows the skew of a bounded or long-tailed metric where a
  Student-t interval is symmetric by construction.  The Student-t interval
  remains available (``method="t"``) for comparison.

NaN (= "did not happen", e.g. no swing-up) is left out and the count ``n``
says how many finite values the statistic is over.  Two more, for the claims
ledger: the bootstrap interval of a **median** that may be infinite (episodes to
converge, a seed that never did counting as infinite: :func:`median_ci`) and of a
**ratio** of two groups' means or medians, each group resampled on its own
(:func:`ratio_ci`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from typing import Literal

import numpy as np
from scipy import stats

#: interval of a continuous metric's mean: bootstrap percentile (default) or Student t
Method = Literal["bootstrap", "t"]
#: bootstrap resamples and the generator seed they are drawn with
BOOTSTRAP_RESAMPLES = 2000
BOOTSTRAP_SEED = 0
#: how each interval is named in tables and reports
METHOD_NAMES: dict[str, str] = {
    "bootstrap": f"bootstrap percentile ({BOOTSTRAP_RESAMPLES} resamples)",
    "t": "Student t",
    "wilson": "Wilson score",
}


def _check_confidence(confidence: float) -> None:
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")


def _finite(values: Iterable[float], confidence: float) -> tuple[np.ndarray, float]:
    """The finite values and their mean (NaN if none); checks ``confidence``."""
    _check_confidence(confidence)
    a = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float)
    a = a[np.isfinite(a)]
    return a, float(a.mean()) if a.size else math.nan


def bootstrap_ci(
    values: Iterable[float],
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float, int]:
    """Mean and bootstrap percentile confidence interval of the finite ``values``.

    The mean of ``resamples`` resamples with replacement (drawn from
    ``numpy.random.default_rng(seed)``); the interval is their
    ``(1 - confidence) / 2`` and ``(1 + confidence) / 2`` quantiles, so it
    lies within ``[min(values), max(values)]``.  Returns ``(mean, low, high,
    n)``; ``n < 2`` finite values give ``(nan, nan)`` as the interval.

    Examples
    --------
    >>> m, lo, hi, n = bootstrap_ci([0.0, 0.0, 0.0, 12.0])
    >>> m, lo >= 0.0, hi <= 12.0, n
    (3.0, True, True, 4)
    """
    if resamples < 1:
        raise ValueError(f"resamples must be >= 1, got {resamples}")
    a, m = _finite(values, confidence)
    n = int(a.size)
    if n < 2:
        return m, math.nan, math.nan, n
    if np.all(a == a[0]):
        return m, m, m, n
    idx = np.random.default_rng(seed).integers(0, n, size=(resamples, n))
    means = a[idx].mean(axis=1)
    lo, hi = np.quantile(means, [(1 - confidence) / 2, (1 + confidence) / 2])
    # a mean of resampled values cannot leave [min, max]; clip the summation's rounding
    lo, hi = np.clip([lo, hi], a.min(), a.max())
    return m, float(lo), float(hi), n


def _statistic(a: np.ndarray, statistic: str) -> np.ndarray:
    """Mean or median over the last axis."""
    if statistic == "mean":
        return np.asarray(a.mean(axis=-1))
    if statistic == "median":
        return np.asarray(np.median(a, axis=-1))
    raise ValueError(f"statistic must be 'mean' or 'median', got {statistic!r}")


def _resamples(a: np.ndarray, statistic: str, rng: np.random.Generator,
               resamples: int) -> np.ndarray:  # fmt: skip
    """The statistic of ``resamples`` resamples of ``a`` with replacement."""
    return _statistic(a[rng.integers(0, a.size, size=(resamples, a.size))], statistic)


def _percentiles(x: np.ndarray, confidence: float) -> tuple[float, float]:
    """The interval's quantiles, without interpolating (an infinite value stays one)."""
    lo, hi = np.quantile(x, [(1 - confidence) / 2, (1 + confidence) / 2], method="inverted_cdf")
    return float(lo), float(hi)


def median_ci(
    values: Iterable[float],
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float, int]:
    """Median and bootstrap percentile interval of ``values``, infinite ones included.

    NaN is left out; ``+inf`` (e.g. a seed that never converged) counts, so the
    median and the bounds may be infinite.  Returns ``(median, low, high, n)``;
    ``n < 2`` values give ``(nan, nan)`` as the interval.

    Examples
    --------
    >>> median_ci([100.0, 120.0, 140.0, float("inf")])[0]
    130.0
    """
    _check_confidence(confidence)
    a = np.asarray(list(values), dtype=float)
    a = a[~np.isnan(a)]
    n = int(a.size)
    m = float(np.median(a)) if n else math.nan
    if n < 2:
        return m, math.nan, math.nan, n
    lo, hi = _percentiles(_resamples(a, "median", np.random.default_rng(seed), resamples),
                          confidence)  # fmt: skip
    return m, lo, hi, n


def ratio_ci(
    numerator: Iterable[float],
    denominator: Iterable[float],
    statistic: str = "mean",
    confidence: float = 0.95,
    resamples: int = BOOTSTRAP_RESAMPLES,
    seed: int = BOOTSTRAP_SEED,
) -> tuple[float, float, float, int, int]:
    """Ratio of two groups' means (or medians) and its bootstrap percentile interval.

    Each group is resampled with replacement on its own (they are independent
    samples, e.g. two controllers' episodes); the interval is the percentiles of
    the resampled ratios.  NaN is left out of each group; ``+inf`` is kept for
    medians (a never) and left out of means.  Returns ``(ratio, low, high,
    n_numerator, n_denominator)``; fewer than 2 values in a group: no interval.

    Examples
    --------
    >>> r, lo, hi, n1, n2 = ratio_ci([2.0, 2.2, 1.8], [1.0, 1.1, 0.9])
    >>> round(r, 6), lo < 2.0 < hi, (n1, n2)
    (2.0, True, (3, 3))
    """
    _check_confidence(confidence)
    groups = []
    for values in (numerator, denominator):
        a = np.asarray(list(values), dtype=float)
        groups.append(a[np.isfinite(a)] if statistic == "mean" else a[~np.isnan(a)])
    num, den = groups
    if not (num.size and den.size):
        return math.nan, math.nan, math.nan, int(num.size), int(den.size)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = float(_statistic(num, statistic) / _statistic(den, statistic))
        if min(num.size, den.size) < 2:
            return r, math.nan, math.nan, int(num.size), int(den.size)
        rng = np.random.default_rng(seed)
        ratios = _resamples(num, statistic, rng, resamples) / _resamples(den, statistic, rng,
                                                                         resamples)  # fmt: skip
    if np.isnan(ratios).any():  # inf / inf: no ratio
        return r, math.nan, math.nan, int(num.size), int(den.size)
    lo, hi = _percentiles(ratios, confidence)
    return r, lo, hi, int(num.size), int(den.size)


def t_ci(values: Iterable[float], confidence: float = 0.95) -> tuple[float, float, float, int]:
    """Mean and Student-t confidence interval ``mean +- t s / sqrt(n)`` of the finite ``values``.

    Examples
    --------
    >>> m, lo, hi, n = t_ci([1.0, 2.0, 3.0, float("nan")])
    >>> round(m, 6), round(hi - m, 4), n
    (2.0, 2.4841, 3)
    """
    a, m = _finite(values, confidence)
    n = int(a.size)
    if n < 2:
        return m, math.nan, math.nan, n
    sem = float(a.std(ddof=1)) / math.sqrt(n)
    h = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * sem
    return m, m - h, m + h, n


def mean_ci(
    values: Iterable[float], confidence: float = 0.95, method: Method = "bootstrap"
) -> tuple[float, float, float, int]:
    """Mean and confidence interval of a continuous metric: ``(mean, low, high, n)``.

    ``method`` is ``"bootstrap"`` (:func:`bootstrap_ci`, the default) or
    ``"t"`` (:func:`t_ci`).
    """
    if method == "bootstrap":
        return bootstrap_ci(values, confidence)
    if method == "t":
        return t_ci(values, confidence)
    raise ValueError(f"method must be 'bootstrap' or 't', got {method!r}")


def wilson(successes: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    r"""Wilson score interval of a proportion ``successes / n``.

    .. math::

        \frac{\hat p + z^2/2n \pm z\sqrt{\hat p(1-\hat p)/n + z^2/4n^2}}{1 + z^2/n}

    Returns ``(nan, nan)`` for ``n = 0``.

    Examples
    --------
    >>> lo, hi = wilson(0, 10)
    >>> lo, round(hi, 4)
    (0.0, 0.2775)
    """
    _check_confidence(confidence)
    if n < 0 or not 0 <= successes <= max(n, 0):
        raise ValueError(f"need 0 <= successes <= n, got successes={successes}, n={n}")
    if n == 0:
        return math.nan, math.nan
    z = float(stats.norm.ppf(0.5 + confidence / 2.0))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if successes == 0 else max(0.0, centre - half)
    hi = 1.0 if successes == n else min(1.0, centre + half)
    return lo, hi


def format_ci(mean: float, low: float, high: float, digits: int = 3) -> str:
    """A cell: ``"1.23 [1.19, 1.31]"``, ``"1.23"`` without an interval, ``"n/a"`` without a mean.

    >>> format_ci(1.234, 1.19, 1.31)
    '1.23 [1.19, 1.31]'
    """
    if not np.isfinite(mean):
        return "n/a"
    if not (np.isfinite(low) and np.isfinite(high)):
        return f"{mean:.{digits}g}"
    return f"{mean:.{digits}g} [{low:.{digits}g}, {high:.{digits}g}]"


def rate_cell(successes: int, n: int, confidence: float = 0.95) -> str:
    """A success-rate cell in percent with its Wilson interval: ``"80 [49, 94]"``.

    >>> rate_cell(8, 10)
    '80 [49, 94]'
    """
    if n == 0:
        return "n/a"
    lo, hi = wilson(successes, n, confidence)
    return f"{100 * successes / n:.0f} [{100 * lo:.0f}, {100 * hi:.0f}]"


def value_cell(values: Iterable[float], method: Method = "bootstrap") -> str:
    """A continuous-metric cell: mean [95 % CI]; ``(n=1, no CI)`` for a single value."""
    m, lo, hi, n = mean_ci(values, method=method)
    if n == 0:
        return "n/a"
    if n == 1:
        return f"{m:.3g} (n=1, no CI)"
    return format_ci(m, lo, hi)
