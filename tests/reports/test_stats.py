"""Confidence intervals (hppo.reports.stats) and summaries (hppo.reports.tables)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from hppo.reports.stats import (
    BOOTSTRAP_RESAMPLES,
    bootstrap_ci,
    mean_ci,
    median_ci,
    ratio_ci,
    t_ci,
    wilson,
)
from hppo.reports.tables import summarize


def test_t_interval_matches_scipy() -> None:
    data = np.array([2.3, 1.9, 3.1, 2.8, 2.2, 2.6, 1.7])
    m, lo, hi, n = mean_ci([*data, np.nan], method="t")
    slo, shi = stats.t.interval(0.95, len(data) - 1, loc=data.mean(), scale=stats.sem(data))
    assert n == 7 and m == pytest.approx(data.mean())
    assert (lo, hi) == pytest.approx((slo, shi), rel=1e-12)
    assert np.isnan(t_ci([1.0])[1]) and np.isnan(t_ci([])[0])
    assert t_ci([2.0, 2.0, 2.0])[1:3] == (2.0, 2.0)


def test_bootstrap_matches_an_independent_resampling() -> None:
    data = np.array([0.1, 0.2, 0.2, 0.4, 3.0, 0.3, 0.2, 8.0])
    m, lo, hi, n = bootstrap_ci([*data, np.nan], seed=7)
    idx = np.random.default_rng(7).integers(0, data.size, size=(BOOTSTRAP_RESAMPLES, data.size))
    means = np.sort(data[idx].mean(axis=1))
    assert n == 8 and m == pytest.approx(data.mean())
    assert lo == pytest.approx(np.quantile(means, 0.025)) and hi == pytest.approx(
        np.quantile(means, 0.975)
    )
    assert bootstrap_ci(data, seed=7) == bootstrap_ci(data, seed=7)  # reproducible


def test_bootstrap_stays_inside_a_bounded_skewed_metric() -> None:
    # the case: a max of absolute errors, mostly small with one large value;
    # the t interval goes negative, the bootstrap one cannot leave [min, max]
    data = np.array([0.3] * 19 + [60.0])
    assert t_ci(data)[1] < 0.0
    m, lo, hi, _ = mean_ci(data)
    assert 0.3 <= lo < m < hi <= 60.0
    assert mean_ci([2.0, 2.0, 2.0])[1:3] == (2.0, 2.0)
    assert np.isnan(mean_ci([1.0])[1]) and mean_ci([])[3] == 0
    with pytest.raises(ValueError, match="method"):
        mean_ci(data, method="z")  # type: ignore[arg-type]


def test_wilson_interval_edges_and_value() -> None:
    z2 = stats.norm.ppf(0.975) ** 2
    assert wilson(0, 10) == pytest.approx((0.0, z2 / (10 + z2)))
    assert wilson(10, 10) == pytest.approx((10 / (10 + z2), 1.0))
    assert wilson(0, 10)[0] == 0.0 and wilson(10, 10)[1] == 1.0
    lo, hi = wilson(3, 10)
    assert (lo, hi) == pytest.approx((0.1078, 0.6032), abs=1e-4)
    assert all(np.isnan(wilson(0, 0)))
    with pytest.raises(ValueError, match="successes"):
        wilson(11, 10)


def test_summarize_rows_name_their_interval() -> None:
    df = pd.DataFrame(
        {"seed": [0, 1, 2, 3], "episode": [0, 1, 2, 3], "success": [True, False, True, True],
         "x": [1.0, 2.0, np.nan, 3.0], "end_reason": ["a", "b", "a", "a"]}
    )  # fmt: skip
    s = summarize(df).set_index("metric")
    assert list(s.index) == ["success_rate", "x"]
    assert s.loc["success_rate", "mean"] == 0.75
    assert (s.loc["success_rate", "ci_low"], s.loc["success_rate", "ci_high"]) == wilson(3, 4)
    assert s.loc["success_rate", "interval"] == "wilson" and s.loc["x", "interval"] == "bootstrap"
    assert s.loc["x", "n"] == 3 and s.loc["x", "mean"] == pytest.approx(2.0)
    assert 1.0 <= s.loc["x", "ci_low"] < 2.0 < s.loc["x", "ci_high"] <= 3.0
    g = summarize(df.assign(controller=["a", "a", "b", "b"]), by=["controller"])
    assert len(g) == 4 and set(g["controller"]) == {"a", "b"}


def test_median_interval_keeps_the_nevers() -> None:
    # 3 of 8 seeds never converged (inf): the median is finite, its upper bound is not
    m, lo, hi, n = median_ci([100.0, 110.0, 120.0, 130.0, 140.0, np.inf, np.inf, np.inf])
    assert (m, n) == (135.0, 8) and 100.0 <= lo <= m and hi == np.inf
    # most never: the median is infinite; NaN (no value at all) is left out
    m, lo, hi, n = median_ci([100.0, np.inf, np.inf, np.nan])
    assert (m, n, hi) == (np.inf, 3, np.inf)
    assert np.isnan(median_ci([5.0])[1])


def test_ratio_interval_covers_the_ratio_of_the_true_means() -> None:
    rng = np.random.default_rng(3)
    num, den = rng.normal(3.0, 0.3, 200), rng.normal(2.0, 0.2, 300)
    r, lo, hi, n1, n2 = ratio_ci(num, den)
    assert r == pytest.approx(num.mean() / den.mean()) and (n1, n2) == (200, 300)
    assert lo < 1.5 < hi and hi - lo < 0.1
    # a wider spread, a wider interval; medians with a never in the numerator
    lo2, hi2 = ratio_ci(rng.normal(3.0, 3.0, 200), den)[1:3]
    assert hi2 - lo2 > hi - lo
    r, lo, hi, _, _ = ratio_ci([300.0, np.inf, 310.0], [100.0, 110.0, 120.0], statistic="median")
    assert r == pytest.approx(310 / 110) and hi == np.inf
