"""The claims ledger: each claim of the paper measured from compare's tables.

:func:`ledger` measures each :class:`~hppo.reports.claim_rule.Claim` (the list is
:data:`hppo.config.paper.CLAIMS`) from compare's per-episode and convergence
tables and decides it by :func:`~hppo.reports.claim_rule.verdict`.

Intervals (:mod:`hppo.reports.stats`): success rates Wilson; continuous
metrics the bootstrap percentile CI of the mean over the cell's episodes (all
seeds) that have a value; the time to an event (``statistic="median"``, e.g.
a recovery) the bootstrap CI of the median over the cell's episodes, one where
it never happened counting as infinite; episodes to converge the same over
seeds; a ratio the bootstrap CI of the ratio of the two means (medians), each
controller's values resampled on their own.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd

from hppo.reports.claim_rule import OPS, Claim, claimed_text, verdict
from hppo.reports.paper_tables import n_text
from hppo.reports.stats import bootstrap_ci, format_ci, median_ci, ratio_ci, wilson
from hppo.reports.tables import markdown_table

COLUMNS = ["claim", "plant", "paper", "claimed", "metric", "controller", "scenario",
           "definition", "statistic", "measured", "ci_low", "ci_high", "n", "verdict",
           "reason"]  # fmt: skip
#: what :func:`ledger` measures, by the claim's statistic
STATISTICS = {
    "mean": ("mean", "over episodes"),
    "median": ("median", "over episodes, never = infinite"),
    "rate": ("rate", "over episodes"),
    "convergence": ("median", "over seeds, never = infinite"),
}


def statistic_of(c: Claim, convergence_rows: Mapping[str, str]) -> str:
    """The key of :data:`STATISTICS` a claim is measured by."""
    if c.metric in convergence_rows:
        return "convergence"
    return "rate" if c.metric == "success" else c.statistic


def _cell(episodes: pd.DataFrame, plant: str, controller: str, scenario: str) -> pd.DataFrame:
    sel = ((episodes["plant"] == plant) & (episodes["controller"] == controller)
           & (episodes["scenario"] == scenario))  # fmt: skip
    return episodes[sel]


#: a measurement: estimate, CI low, CI high and what it is over; or why there is none
Measured = tuple[float, float, float, str] | str


def _measure(c: Claim, episodes: pd.DataFrame, convergence: pd.DataFrame,
             convergence_rows: Mapping[str, str]) -> Measured:  # fmt: skip
    """``(estimate, low, high, n text)``, or why it cannot be measured."""
    who = [c.controller] + ([c.versus] if c.versus else [])
    if c.metric in convergence_rows:
        col = convergence_rows[c.metric]
        conv = convergence[convergence["plant"] == c.plant] if len(convergence) else convergence
        if not len(conv) or col not in conv:
            return f"not run: no {c.metric} row for {c.plant} in this compare"
        groups = []
        for w in who:
            v = conv.loc[conv["controller"] == w, col].astype(float)
            if not len(v):
                return f"not run: {c.plant}/{w} was not trained for the {c.metric} row"
            groups.append(v.fillna(math.inf))  # never converged: infinite
        n = " / ".join(n_text(0, len(g)) for g in groups)
        return _estimate(groups, "median", n)
    cells = []
    for w in who:
        cell = _cell(episodes, c.plant, w, c.scenario)
        if not len(cell):
            return f"not run: {c.plant}/{w}/{c.scenario} is not in this compare"
        if c.metric not in cell:
            return f"not measured: episodes.csv has no {c.metric}"
        cells.append(cell)
    texts = []
    median = c.statistic == "median"
    for w, cell in zip(who, cells):
        v = cell[c.metric]
        finite = len(v) if c.metric == "success" or median else int(
            np.isfinite(v.astype(float)).sum())  # fmt: skip
        if finite < 2:
            return (f"not measured: {finite} of {len(v)} episodes of {c.plant}/{w}/"
                    f"{c.scenario} have a {c.metric} (NaN: e.g. no balanced part)")  # fmt: skip
        seeds = int(cell["seed"].nunique()) if "seed" in cell else 1
        texts.append(f"{finite}" + (f" of {len(v)}" if finite < len(v) else "")
                     + f" episodes, {n_text(0, seeds)}")  # fmt: skip
    n = " / ".join(texts)
    if c.metric == "success":
        if c.versus:
            return "not measured: a ratio of success rates is not a claim this ledger makes"
        s = cells[0]["success"].astype(bool)
        lo, hi = wilson(int(s.sum()), int(s.size))
        return float(s.mean()), lo, hi, n
    values = [cell[c.metric].astype(float).fillna(math.inf if median else math.nan)
              for cell in cells]  # fmt: skip
    return _estimate(values, c.statistic, n)


def _estimate(groups: Sequence[pd.Series], statistic: str, n: str) -> Measured:
    """The statistic of one group (or the ratio of two's) and its CI; NaN ratio: why not."""
    if len(groups) == 2:
        r, lo, hi, _, _ = ratio_ci(groups[0], groups[1], statistic=statistic)
        if math.isnan(r):
            return "not measured: the ratio is undefined (both never got there)"
        return r, lo, hi, n
    if statistic == "median":
        m, lo, hi, _ = median_ci(groups[0])
    else:
        m, lo, hi, _ = bootstrap_ci(groups[0])
    return m, lo, hi, n


def _statistic_text(c: Claim, convergence_rows: Mapping[str, str]) -> str:
    """``"mean over episodes"``, ``"ratio of medians over seeds, never = infinite"``."""
    what, over = STATISTICS[statistic_of(c, convergence_rows)]
    return f"ratio of {what}s {over}" if c.versus else f"{what} {over}"


def ledger(
    claims: Sequence[Claim],
    episodes: pd.DataFrame,
    convergence: pd.DataFrame,
    *,
    definitions: Mapping[tuple[str, str], str],
    convergence_rows: Mapping[str, str],
    labels: Mapping[str, str] | None = None,
) -> pd.DataFrame:
    """One row per claim: the paper's words, our metric, measurement, 95 % CI, n and verdict.

    ``episodes``: compare's per-episode table (``plant, controller, scenario,
    seed`` and the metrics); ``convergence``: per (plant, controller, seed)
    the episodes to converge, one column per row of ``convergence_rows``
    (metric name -> column; NaN = never).  ``definitions[(plant, metric)]``:
    the text of our metric (a table row's), "" where it is not known (e.g. a
    plant that did not run).  Columns: :data:`COLUMNS`.
    """
    lab = labels or {}
    rows = []
    for c in claims:
        if c.op not in OPS:
            raise ValueError(f"claim {c.id}: op must be one of {', '.join(OPS)}, got {c.op!r}")
        who = lab.get(c.controller, c.controller)
        if c.versus:
            who += f" / {lab.get(c.versus, c.versus)}"
        row = {"claim": c.id, "plant": c.plant, "paper": c.words, "claimed": claimed_text(c),
               "metric": c.metric + (" (ratio)" if c.versus else ""), "controller": who,
               "scenario": c.scenario if c.metric not in convergence_rows else "-",
               "definition": definitions.get((c.plant, c.metric), ""),
               "statistic": _statistic_text(c, convergence_rows),
               "measured": math.nan, "ci_low": math.nan, "ci_high": math.nan, "n": ""}  # fmt: skip
        got = _measure(c, episodes, convergence, convergence_rows)
        if isinstance(got, str):
            row |= {"verdict": "not comparable", "reason": got}
        else:
            m, lo, hi, n = got
            row |= {"measured": m, "ci_low": lo, "ci_high": hi, "n": n}
            v, why = verdict(c.op, c.value, lo, hi, c.tolerance)
            if c.differs:
                v, why = "not comparable", f"{c.differs} (by the numbers: {v}, {why})"
            row |= {"verdict": v, "reason": why}
        rows.append(row)
    return pd.DataFrame(rows, columns=COLUMNS)


def _measured(m: float, lo: float, hi: float) -> str:
    """``"1.2 [1.1, 1.3]"``; an infinite estimate or bound (a never) as ``never``.

    >>> _measured(float("inf"), 120.0, float("inf"))
    'never [120, never]'
    """
    if math.isnan(m):
        return "n/a"
    if not (np.isinf(m) or np.isinf(lo) or np.isinf(hi)):
        return format_ci(m, lo, hi)
    parts = ["never" if np.isinf(x) else f"{x:.3g}" for x in (m, lo, hi)]
    return f"{parts[0]} [{parts[1]}, {parts[2]}]" if not math.isnan(lo) else parts[0]


def ledger_markdown(table: pd.DataFrame) -> str:
    """The ledger as a Markdown table: measured as ``estimate [95 % CI]``."""
    shown = pd.DataFrame({
        "claim": table["claim"], "paper": table["paper"], "claimed": table["claimed"],
        "ours": [f"{m} {c}" + ("" if s == "-" else f", {s}")
                 for m, c, s in zip(table["metric"], table["controller"], table["scenario"])],
        "measured [95 % CI]": [_measured(m, lo, hi) for m, lo, hi in
                               zip(table["measured"], table["ci_low"], table["ci_high"])],
        "statistic": table["statistic"],
        "n": table["n"],
        "verdict": [f"**{v}**: {r}" for v, r in zip(table["verdict"], table["reason"])],
    })  # fmt: skip
    return markdown_table(shown)
