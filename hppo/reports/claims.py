"""The claims ledger: each quantitative claim of the paper, our measurement and a verdict.

A :class:`Claim` names a measured quantity — one row of a compare table
(``metric``) for one controller in one cell (``scenario``), or the ratio of
two controllers' — and what the paper says of it: a bar (``<``, ``<=``,
``>``, ``>=``) or a value (``~``, within a relative ``tolerance``).  The
claims themselves are data (:data:`hppo.config.paper.CLAIMS`);
:func:`ledger` measures each from compare's per-episode and convergence
tables and :func:`verdict` decides it, by this rule:

- bar ``< b`` (``<=``): **holds** if the 95 % CI's upper bound is below
  (at most) ``b``, **does not hold** if its lower bound is at or above
  (above) ``b``; mirrored for ``>`` and ``>=``;
- value ``~ v``: **holds** if the 95 % CI meets ``[v (1 - tol), v (1 + tol)]``,
  **does not hold** if it misses it;
- **not comparable**, with the reason, when the cell did not run, there is no
  CI (fewer than 2 values), the CI straddles a bar (inconclusive at this size),
  or our definition differs from the paper's in a way that decides it
  (``differs``).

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
from typing import NamedTuple

import numpy as np
import pandas as pd

from hppo.reports.stats import bootstrap_ci, format_ci, median_ci, ratio_ci, wilson
from hppo.reports.tables import markdown_table

#: relative tolerance of a value claim ("~") unless the claim states its own
TOLERANCE = 0.25
OPS = ("<", "<=", ">", ">=", "~")
VERDICTS = ("holds", "does not hold", "not comparable")
COLUMNS = ["claim", "plant", "paper", "claimed", "metric", "controller", "scenario",
           "definition", "statistic", "measured", "ci_low", "ci_high", "n", "verdict",
           "reason"]  # fmt: skip
#: what :func:`ledger` measures, by the claim's statistic
STATISTICS = {
    "mean": "mean over episodes",
    "median": "median over episodes, never = infinite",
    "rate": "rate over episodes",
    "convergence": "median over seeds, never = infinite",
}


class Claim(NamedTuple):
    """One quantitative claim of the paper, and what of ours it is measured by."""

    id: str
    plant: str
    words: str  #: the paper's words (and numbers)
    metric: str  #: a row of the plant's table: a column of episodes.csv or a convergence row
    controller: str
    op: str  #: one of :data:`OPS`
    value: float
    unit: str
    scenario: str = "none"
    versus: str | None = None  #: a ratio claim: metric(controller) / metric(versus)
    tolerance: float = TOLERANCE  #: relative, of a value claim
    differs: str = ""  #: why our definition cannot decide the claim (-> not comparable)
    note: str = ""  #: how the paper's number was read (e.g. its steps converted to s)
    #: ``mean`` over the episodes with a value, or ``median`` for the time to an event, an
    #: episode where it never happened (NaN) counting as infinite
    statistic: str = "mean"


def statistic_of(c: Claim, convergence_rows: Mapping[str, str]) -> str:
    """The key of :data:`STATISTICS` a claim is measured by."""
    if c.metric in convergence_rows:
        return "convergence"
    return "rate" if c.metric == "success" else c.statistic


def claimed_text(c: Claim) -> str:
    """The claim as a bar or a value: ``"<= 200 episodes"``, ``"~ 1.75 x (+-25 %)"``."""
    unit = f" {c.unit}" if c.unit else ""
    text = f"{c.op} {c.value:g}{unit}"
    if c.op == "~":
        text += f" (+-{100 * c.tolerance:g} %)"
    return text + (f"; {c.note}" if c.note else "")


def verdict(op: str, value: float, low: float, high: float,
            tolerance: float = TOLERANCE) -> tuple[str, str]:  # fmt: skip
    """``(verdict, reason)`` of a claim ``op value`` given the 95 % CI ``[low, high]``.

    The rule of the module docstring; ``reason`` says why in one phrase.

    Examples
    --------
    >>> verdict("<", 0.5, 0.2, 0.4)
    ('holds', 'the 95 % CI lies below 0.5')
    >>> verdict("~", 100.0, 130.0, 160.0)[0]
    'does not hold'
    >>> verdict(">", 0.9, 0.85, 0.95)[0]
    'not comparable'
    """
    if op not in OPS:
        raise ValueError(f"a claim's op must be one of {', '.join(OPS)}, got {op!r}")
    if math.isnan(low) or math.isnan(high):
        return "not comparable", "no 95 % CI (fewer than 2 values)"
    ci = f"[{low:.3g}, {high:.3g}]"
    if op == "~":
        lo, hi = value * (1 - tolerance), value * (1 + tolerance)
        band = f"{value:g} +-{100 * tolerance:g} % ([{lo:.3g}, {hi:.3g}])"
        if low <= hi and high >= lo:
            return "holds", f"the 95 % CI {ci} meets {band}"
        return "does not hold", f"the 95 % CI {ci} misses {band}"
    below = op in ("<", "<=")
    strict = op in ("<", ">")
    side = "below" if below else "above"
    inside = (high < value if strict else high <= value) if below else (
        low > value if strict else low >= value)  # fmt: skip
    outside = (low >= value if strict else low > value) if below else (
        high <= value if strict else high < value)  # fmt: skip
    if inside:
        return "holds", f"the 95 % CI lies {side} {value:g}"
    if outside:
        return "does not hold", f"the 95 % CI {ci} lies {'above' if below else 'below'} {value:g}"
    return "not comparable", f"inconclusive at this size: the 95 % CI {ci} straddles {value:g}"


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
        n = " / ".join(f"{len(g)} seeds" for g in groups)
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
    for cell in cells:
        v = cell[c.metric]
        finite = len(v) if c.metric == "success" or median else int(
            np.isfinite(v.astype(float)).sum())  # fmt: skip
        if finite < 2:
            return (f"not measured: {finite} of {len(v)} episodes of {c.plant}/{c.controller}/"
                    f"{c.scenario} have a {c.metric} (none: no balanced part)")  # fmt: skip
        seeds = cell["seed"].nunique() if "seed" in cell else 1
        texts.append(f"{finite}" + (f" of {len(v)}" if finite < len(v) else "")
                     + f" episodes, {seeds} seeds")  # fmt: skip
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
               "statistic": ("ratio of " if c.versus else "")
               + STATISTICS[statistic_of(c, convergence_rows)],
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


def rule_text() -> str:
    """The verdict rule, one paragraph, for the report."""
    return ("Verdict rule: a bar claim (< b, <= b, > b, >= b) **holds** if the 95 % CI lies "
            "on the claim's side of b, **does not hold** if it lies on the other side, and is "
            "**not comparable** (inconclusive) if it straddles b; a value claim (~ v) holds "
            "if the 95 % CI meets v within the row's relative tolerance (default "
            f"{100 * TOLERANCE:g} %) and does not hold otherwise; **not comparable** also when "
            "the cell did not run at this size, has fewer than 2 values, or our definition "
            "differs from the paper's in a way that decides the claim (the reason says "
            "which). Success rates: Wilson CI; continuous metrics: bootstrap CI of the mean "
            "over the episodes (all seeds) that have a value; times to an event: bootstrap CI "
            "of the median over episodes, one where it never happened counting as infinite; "
            "episodes to converge: the same over seeds; ratios: bootstrap CI of the ratio, "
            "each controller resampled on its own.")  # fmt: skip
