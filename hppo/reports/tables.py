"""Summary tables from saved per-episode results: means with confidence intervals.

Every number the toolkit reports is a mean with a 95 % confidence interval
over episodes (and seeds), never a single run:

- numeric metrics: Student-t interval ``mean +- t_{1-a/2, n-1} s / sqrt(n)``
  over the finite values (NaN = "did not happen", e.g. no swing-up, is left
  out and the count ``n`` says how many values there were);
- success rates: the Wilson score interval, which stays inside [0, 1] and
  is not degenerate at 0/N or N/N.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import pandas as pd
from scipy import stats

#: columns that identify a row rather than measure something
ID_COLUMNS: tuple[str, ...] = (
    "run",
    "plant",
    "preset",
    "task",
    "controller",
    "scenario",
    "seed",
    "episode",
)


def mean_ci(values: Iterable[float], confidence: float = 0.95) -> tuple[float, float, float, int]:
    """Mean and Student-t confidence interval of the finite ``values``.

    Returns ``(mean, low, high, n)``; with ``n < 2`` finite values the
    interval is ``(nan, nan)`` (and the mean is nan for ``n = 0``).  All
    values equal gives a zero-width interval.

    Examples
    --------
    >>> m, lo, hi, n = mean_ci([1.0, 2.0, 3.0, float("nan")])
    >>> round(m, 6), round(hi - m, 4), n
    (2.0, 2.4841, 3)
    """
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
    a = np.asarray(list(values), dtype=np.float64)
    a = a[np.isfinite(a)]
    n = int(a.size)
    if n == 0:
        return math.nan, math.nan, math.nan, 0
    m = float(a.mean())
    if n < 2:
        return m, math.nan, math.nan, n
    sem = float(a.std(ddof=1)) / math.sqrt(n)
    h = float(stats.t.ppf(0.5 + confidence / 2.0, n - 1)) * sem
    return m, m - h, m + h, n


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
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), got {confidence}")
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


def _summary_rows(df: pd.DataFrame, confidence: float) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    if "success" in df.columns:
        s = df["success"].astype(bool)
        k, n = int(s.sum()), int(s.size)
        lo, hi = wilson(k, n, confidence)
        rows.append({"metric": "success_rate", "n": n, "mean": k / n if n else math.nan,
                     "ci_low": lo, "ci_high": hi, "interval": "wilson"})  # fmt: skip
    for col in df.columns:
        if col in ID_COLUMNS or col == "success":
            continue
        if not pd.api.types.is_numeric_dtype(df[col]) or pd.api.types.is_bool_dtype(df[col]):
            continue
        m, lo, hi, n = mean_ci(df[col].to_numpy(dtype=np.float64), confidence)
        rows.append({"metric": col, "n": n, "mean": m, "ci_low": lo, "ci_high": hi,
                     "interval": "t"})  # fmt: skip
    return rows


def summarize(df: pd.DataFrame, by: Sequence[str] = (), confidence: float = 0.95) -> pd.DataFrame:
    """Mean and confidence interval of every numeric metric of a per-episode table.

    Parameters
    ----------
    df : DataFrame
        One row per episode (``episodes.csv``); identifier columns
        (:data:`ID_COLUMNS`) and non-numeric columns are skipped.  A boolean
        ``success`` column becomes ``success_rate`` with a Wilson interval.
    by : sequence of str
        Columns to group by (e.g. ``["controller", "scenario"]``); one block
        of rows per group.
    confidence : float

    Returns
    -------
    DataFrame
        Columns ``*by, metric, n, mean, ci_low, ci_high, half_width, interval``;
        ``n`` counts the finite values the statistic is over.
    """
    by = list(by)
    out: list[dict[str, object]] = []
    groups = df.groupby(by, sort=True, dropna=False) if by else [((), df)]
    for key, g in groups:
        key_t = key if isinstance(key, tuple) else (key,)
        for r in _summary_rows(g, confidence):
            out.append({**dict(zip(by, key_t)), **r})
    res = pd.DataFrame(out, columns=[*by, "metric", "n", "mean", "ci_low", "ci_high", "interval"])
    res.insert(len(by) + 5, "half_width", (res["ci_high"] - res["ci_low"]) / 2.0)
    return res


def format_ci(mean: float, low: float, high: float, digits: int = 3) -> str:
    """``"1.23 ± 0.04"`` (t interval) or ``"0.80 [0.49, 0.94]"`` style text."""
    if not np.isfinite(mean):
        return "n/a"
    if not (np.isfinite(low) and np.isfinite(high)):
        return f"{mean:.{digits}g}"
    return f"{mean:.{digits}g} ± {(high - low) / 2:.2g}"


def to_markdown(summary: pd.DataFrame, units: dict[str, str] | None = None) -> str:
    """A Markdown table of a :func:`summarize` result (no extra dependency)."""
    units = units or {}
    by = [c for c in summary.columns if c not in ("metric", "n", "mean", "ci_low", "ci_high",
                                                  "half_width", "interval")]  # fmt: skip
    head = [*by, "metric", "unit", "n", "mean ± 95 % CI", "95 % CI"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for _, r in summary.iterrows():
        m, lo, hi = float(r["mean"]), float(r["ci_low"]), float(r["ci_high"])
        if r["interval"] == "wilson":
            cell = "n/a" if not np.isfinite(m) else f"{m:.3g}"
        else:
            cell = format_ci(m, lo, hi)
        ci = f"[{lo:.3g}, {hi:.3g}]" if np.isfinite(lo) and np.isfinite(hi) else "n/a"
        vals = [*(str(r[c]) for c in by), str(r["metric"]), units.get(str(r["metric"]), ""),
                str(int(r["n"])), cell, ci]  # fmt: skip
        lines.append("| " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"
