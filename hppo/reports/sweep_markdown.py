"""``report.md`` of a sweep: the jobs, the summaries with their intervals, the figures.

Every table is a DataFrame rendered by :func:`hppo.reports.tables.markdown_table`;
every interval cell is :func:`hppo.reports.stats.format_ci`, and the sentence
naming the intervals is :func:`hppo.reports.tables.interval_note` of what was
computed.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import pandas as pd

from hppo.reports.curves import CURVE_METHOD
from hppo.reports.stats import METHOD_NAMES, format_ci
from hppo.reports.sweep import Job
from hppo.reports.tables import interval_note, markdown_table, summary_markdown, unit_of


@dataclasses.dataclass
class Section:
    """One summary of a sweep: over evaluation episodes or over training runs."""

    kind: str  #: evaluate | train
    summary: pd.DataFrame  #: a summarize table grouped by the swept keys
    headline: Sequence[str]  #: the metrics of the compact table, when present


def compact_table(summary: pd.DataFrame, by: Sequence[str], metrics: Sequence[str]) -> str:
    """Markdown: one row per group of ``by``, one ``mean [CI]`` column per metric, then ``n``.

    Parameters
    ----------
    summary : DataFrame
        A :func:`hppo.reports.tables.summarize` table with the ``by`` columns.
    by : sequence of str
    metrics : sequence of str
        The columns, in order; those absent from ``summary`` are left out.

    Returns
    -------
    str
        The table, or ``""`` when none of ``metrics`` is in ``summary``.
    """
    metrics = [m for m in metrics if m in set(summary["metric"])]
    if not metrics:
        return ""
    heads = {m: f"{m} [{unit_of(m)}]" if unit_of(m) else m for m in metrics}
    by = [b for b in by if b in summary.columns]  # a key only the other kind of job records
    rows = []
    keyed = summary.groupby(list(by), sort=False, dropna=False) if by else [((), summary)]
    for key, g in keyed:
        key_t = key if isinstance(key, tuple) else (key,)
        row: dict[str, object] = dict(zip(by, key_t))
        for m in metrics:
            r = g[g["metric"] == m]
            row[heads[m]] = (
                "n/a"
                if r.empty
                else format_ci(float(r["mean"].iloc[0]), float(r["ci_low"].iloc[0]),
                               float(r["ci_high"].iloc[0]))
            )  # fmt: skip
        n = g.loc[g["metric"].isin(metrics), "n"]
        row["n"] = int(n.max()) if len(n) else 0
        rows.append(row)
    return markdown_table(pd.DataFrame(rows, columns=[*by, *heads.values(), "n"]))


def _code(text: str) -> str:
    return f"`{text}`" if text else ""


def _jobs_tables(jobs: Sequence[Job], problems: Sequence[Job]) -> tuple[str, str]:
    """The failed-or-missing table (with reasons and overrides) and the table of every job."""
    bad = pd.DataFrame(
        [{"job": j.num, "status": j.status, "reason": j.reason,
          "overrides": _code(" ".join(f"{k}={v}" for k, v in j.overrides.items()))}
         for j in problems],
        columns=["job", "status", "reason", "overrides"],
    )  # fmt: skip
    every = pd.DataFrame(
        [{"job": j.num, "status": j.status, "folder": j.path.name if j.path else ""} for j in jobs],
        columns=["job", "status", "folder"],
    )
    return markdown_table(bad), markdown_table(every)


def sweep_markdown(
    sweep_dir: Path,
    jobs: Sequence[Job],
    by: Sequence[str],
    sections: Sequence[Section],
    plots: Sequence[Path],
    *,
    window: int,
    command: str = "",
) -> str:
    """The text of ``report.md``.

    Parameters
    ----------
    sweep_dir : Path
        Named in the title.
    jobs : sequence of Job
        Every job (and missing job number) of the sweep; those not ``ok`` are
        listed with their reason.
    by : sequence of str
        The columns the summaries are grouped by.
    sections : sequence of Section
    plots : sequence of Path
        Figures, linked by file name (they sit next to ``report.md``).
    window : int
        The learning curves' rolling window, for their caption.
    command : str
        The command that ran the sweep, when known.
    """
    problems = [j for j in jobs if j.status != "ok"]
    lines = [f"# Sweep report: {sweep_dir}", ""]
    if command:
        lines += [f"Command: `{command}`", ""]
    lines += [
        f"- jobs: {len(jobs)} ({len(jobs) - len(problems)} ok, {len(problems)} failed, "
        "incomplete or missing)",
        f"- grouped by: {', '.join(f'`{b}`' for b in by) or '(nothing swept)'}",
    ]
    if sections:
        lines.append("- " + interval_note(pd.concat([s.summary for s in sections])))
    lines.append("")
    bad, every = _jobs_tables(jobs, problems)
    if problems:
        lines += ["## Failed or missing jobs", "", bad]
    for s in sections:
        what = "evaluation episodes" if s.kind == "evaluate" else "training runs (one per job)"
        lines += [f"## Summary over {what}", "", compact_table(s.summary, by, s.headline)]
        lines += ["<details><summary>every metric</summary>", "", summary_markdown(s.summary),
                  "</details>", ""]  # fmt: skip
    if plots:
        lines += ["## Figures", ""]
        if any(p.name.startswith("learning_curve") for p in plots):
            lines += [f"Learning curves: each seed's curve smoothed over {window} episodes, "
                      f"then mean and 95 % CI over seeds ({METHOD_NAMES[CURVE_METHOD]}).",
                      ""]  # fmt: skip
        lines += [f"![{p.stem}]({p.name})" for p in plots] + [""]
    lines += ["## Jobs", "", every]
    return "\n".join(lines)
