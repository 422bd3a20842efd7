"""Paper-style tables: rows (metric, scenario), one cell per controller, the claim beside it.

Cells: success rates in percent with their Wilson interval, continuous
metrics as mean [bootstrap 95 % CI] (:mod:`hppo.reports.stats`), the
episodes to converge (either rule) as the median over seeds.  Each row says
what its cells are over (:data:`N_COLUMN`: episodes = seeds x episodes per
seed, or seeds), and a cell over fewer finite values (an event that did not
happen in every episode, e.g. no recovery) says how many: ``(n=87)``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from hppo.reports.stats import rate_cell, value_cell

#: one row: (metric, scenarios it is reported for, unit, definition)
Row = tuple[str, tuple[str, ...], str, str]
#: the convergence rows and their column of the convergence table: the toolkit's rule, the
#: paper's, the evaluations' (steps and episodes; a never there says its ``eval_budget``)
CONVERGENCE_ROWS = {
    "convergence_episodes": "episodes",
    "paper_convergence_episodes": "paper_episodes",
    "eval_convergence_steps": "eval_convergence_steps",
    "eval_convergence_episodes": "eval_convergence_episodes",
}
#: the column saying what a row's cells are over
N_COLUMN = "n"


def n_text(episodes: int, seeds: int) -> str:
    """What a row is over: ``"100 (5 seeds x 20)"``; ``"5 seeds"`` without episodes.

    >>> n_text(100, 5), n_text(7, 2), n_text(0, 5), n_text(2, 1)
    ('100 (5 seeds x 20)', '7 (2 seeds)', '5 seeds', '2 (1 seed x 2)')
    """
    s = f"{seeds} seed" + ("s" if seeds != 1 else "")
    if episodes == 0:
        return s
    per = f" x {episodes // seeds}" if seeds and episodes % seeds == 0 else ""
    return f"{episodes} ({s}{per})"


def _over(sel: pd.DataFrame, metric: str) -> tuple[int, int, int]:
    """(episodes, seeds, finite values) of a cell."""
    seeds = int(sel["seed"].nunique()) if "seed" in sel else int(len(sel) > 0)
    finite = len(sel) if metric == "success" else int(np.isfinite(
        sel[metric].astype(float)).sum())  # fmt: skip
    return len(sel), seeds, finite


def convergence_cell(v: pd.Series, budget: float | None = None) -> str:
    """Median episodes (or steps) to converge over seeds, then the mean [95 % CI] of those that did.

    A seed that never converged counts as infinite in the median; ``budget``: the steps
    those seeds trained, said beside their count.
    """
    if not len(v):
        return "n/a"
    never = int(v.isna().sum())
    med = float(np.median(v.fillna(math.inf)))
    text = "never" if not np.isfinite(med) else f"{med:.0f}"
    text += f" (median of {len(v)}"
    if never:
        text += f", {never} never"
        if budget is not None and np.isfinite(budget):
            text += f" within {budget:,.0f} steps"
    if never < len(v):
        text += f"; mean {value_cell(v.dropna().astype(float))}"
    return text + ")"


def metric_cell(values: pd.Series, metric: str) -> str:
    """``success``: percent [Wilson CI]; any other metric: mean [bootstrap CI]."""
    if metric == "success":
        return rate_cell(int(values.sum()), int(values.count()))
    return value_cell(values.astype(float))


def build_table(
    plant: str,
    rows: Sequence[Row],
    episodes: pd.DataFrame,
    convergence: pd.DataFrame,
    *,
    controllers: Sequence[str],
    labels: Mapping[str, str],
    claims: Mapping[tuple[str, str, str], str],
    claimed: Sequence[str],
    not_applicable: Mapping[tuple[str, str], str] | None = None,
) -> pd.DataFrame:
    """Rows (metric, scenario); per controller a cell, and the paper's claim beside it.

    ``episodes``: one row per episode with ``plant, controller, scenario`` and
    the metrics; ``convergence``: ``plant, controller, episodes,
    paper_episodes`` per seed (the :data:`CONVERGENCE_ROWS`).
    ``not_applicable[(metric, controller)]`` replaces a cell by its text.
    """
    na = not_applicable or {}
    out = []
    ep = episodes[episodes["plant"] == plant]
    conv = convergence[convergence["plant"] == plant] if len(convergence) else convergence
    for metric, scenarios, unit, _ in rows:
        for scenario in scenarios:
            row: dict[str, Any] = {"metric": metric, "unit": unit, "scenario": scenario,
                                   N_COLUMN: ""}  # fmt: skip
            over: dict[str, tuple[int, int, int]] = {}
            for c in controllers:
                if (metric, c) in na:
                    text = na[(metric, c)]
                elif metric in CONVERGENCE_ROWS:
                    col = CONVERGENCE_ROWS[metric]
                    mine = conv[conv["controller"] == c] if len(conv) else conv
                    budget = (float(mine["eval_budget"].max()) if metric.startswith("eval_")
                              and "eval_budget" in mine and len(mine) else None)  # fmt: skip
                    v = mine[col] if col in mine else pd.Series(dtype=float)
                    text = convergence_cell(v, budget)
                    if len(v):
                        over[c] = (0, len(v), len(v))
                else:
                    sel = ep[(ep["controller"] == c) & (ep["scenario"] == scenario)]
                    text = metric_cell(sel[metric], metric)
                    if len(sel):
                        over[c] = _over(sel, metric)
                row[labels[c]] = text
                if c in claimed:
                    row[f"{labels[c]}: paper"] = claims.get((plant, metric, c), "")
            if over:
                counts = [o[:2] for o in over.values()]
                total, seeds = max(set(counts), key=counts.count)
                row[N_COLUMN] = n_text(total, seeds)
                row_n = total or seeds
                for c, (_, _, finite) in over.items():
                    if metric in CONVERGENCE_ROWS:  # its cells say their seeds ("median of 2")
                        continue
                    if 1 < finite != row_n or (finite == 0 < row_n):
                        row[labels[c]] += f" (n={finite})"
            out.append(row)
    return pd.DataFrame(out)
