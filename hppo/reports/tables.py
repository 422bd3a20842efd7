r"""Tables from per-episode results, and every way the toolkit writes one.

The one home of the tidy-table renderings every command uses:

- :func:`summarize`: mean and 95 % CI of every metric of a per-episode table
  (intervals from :mod:`hppo.reports.stats`: Wilson for rates, bootstrap
  percentile for continuous metrics; the ``interval`` column names it);
- :func:`write_csv`, :func:`write_text`: deterministic files (``%.6g``
  floats, ``\n`` line ends) that never overwrite an earlier result unless
  asked to;
- :func:`markdown_table`, :func:`latex_table`: a DataFrame as Markdown or
  LaTeX; :func:`summary_markdown` a :func:`summarize` result;
- :data:`UNITS` / :func:`unit_of`: the unit of each metric.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hppo.reports.stats import METHOD_NAMES, Method, format_ci, mean_ci, wilson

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
FLOAT_FORMAT = "%.6g"
#: the unit of each metric the toolkit reports ("1": dimensionless)
UNITS: dict[str, str] = {
    "duration_s": "s",
    "swingup_time_s": "s",
    "switch_time_s": "s",
    "rms_angle_error_deg": "deg",
    "settled_rms_angle_error_deg": "deg",
    "episode_rms_angle_error_deg": "deg",
    "late_max_error_deg": "deg",
    "recovery_time_s": "s",
    "recovery_steps": "steps",
    "hold_recovery_time_s": "s",
    "hold_recovery_steps": "steps",
    "early_verticality": "1",
    "steps_to_vertical": "steps",
    "swingup_mean_abs_u": "N or N m",
    "balanced_mean_abs_u": "N or N m",
    "swingup_tv_u_per_s": "(N or N m)/s",
    "balanced_tv_u_per_s": "(N or N m)/s",
    "verticality_score": "1",
    "longest_hold_s": "s",
    "mean_abs_u": "N or N m",
    "rms_u": "N or N m",
    "tv_u_per_s": "(N or N m)/s",
    "max_abs_x": "m",
    "n_switches": "1",
    "steps": "steps",
    "success_rate": "1",
    "episodes_to_converge": "episodes",
    "paper_episodes_to_converge": "episodes",
}


def unit_of(metric: str) -> str:
    """The unit of ``metric``: :data:`UNITS`, else from its suffix (``_deg``, ``_s``), else ''.

    >>> unit_of("rms_angle_error_deg"), unit_of("eval/mean_length_s"), unit_of("return")
    ('deg', 's', '')
    """
    if metric in UNITS:
        return UNITS[metric]
    name = metric.rsplit("/", 1)[-1]
    for suffix, unit in (("_per_s", ""), ("_deg", "deg"), ("_steps", "steps"), ("_s", "s"),
                         ("_rate", "1")):  # fmt: skip
        if name.endswith(suffix):
            return unit
    return ""


# ------------------------------------------------------------------------- summaries
def _summary_rows(df: pd.DataFrame, confidence: float, method: Method) -> list[dict[str, object]]:
    rows: list[dict[str, object]] = []
    if "success" in df.columns:
        s = df["success"].astype(bool)
        k, n = int(s.sum()), int(s.size)
        lo, hi = wilson(k, n, confidence)
        rows.append({"metric": "success_rate", "n": n, "mean": k / n if n else np.nan,
                     "ci_low": lo, "ci_high": hi, "interval": "wilson"})  # fmt: skip
    for col in df.columns:
        if col in ID_COLUMNS or col == "success":
            continue
        if not pd.api.types.is_numeric_dtype(df[col]) or pd.api.types.is_bool_dtype(df[col]):
            continue
        m, lo, hi, n = mean_ci(df[col].to_numpy(dtype=np.float64), confidence, method)
        rows.append({"metric": col, "n": n, "mean": m, "ci_low": lo, "ci_high": hi,
                     "interval": method})  # fmt: skip
    return rows


def summarize(
    df: pd.DataFrame,
    by: Sequence[str] = (),
    confidence: float = 0.95,
    method: Method = "bootstrap",
) -> pd.DataFrame:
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
    method : {"bootstrap", "t"}
        Interval of the continuous metrics (see :mod:`hppo.reports.stats`).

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
        for r in _summary_rows(g, confidence, method):
            out.append({**dict(zip(by, key_t)), **r})
    res = pd.DataFrame(out, columns=[*by, "metric", "n", "mean", "ci_low", "ci_high", "interval"])
    res.insert(len(by) + 5, "half_width", (res["ci_high"] - res["ci_low"]) / 2.0)
    return res


def interval_note(summary: pd.DataFrame) -> str:
    """The sentence naming the intervals a :func:`summarize` table holds."""
    kinds = [k for k in ("bootstrap", "t", "wilson") if k in set(summary["interval"])]
    parts = [("success rate: " if k == "wilson" else "") + METHOD_NAMES[k] for k in kinds]
    return "Mean and 95 % CI (" + "; ".join(parts) + ")." if parts else ""


def summary_markdown(summary: pd.DataFrame, units: Mapping[str, str] | None = None) -> str:
    """A Markdown table of a :func:`summarize` result: one row per (group, metric)."""
    by = [c for c in summary.columns if c not in ("metric", "n", "mean", "ci_low", "ci_high",
                                                  "half_width", "interval")]  # fmt: skip
    rows = []
    for _, r in summary.iterrows():
        m, lo, hi = float(r["mean"]), float(r["ci_low"]), float(r["ci_high"])
        metric = str(r["metric"])
        unit = (units or {}).get(metric, unit_of(metric))
        cell = format_ci(m, lo, hi)
        rows.append({**{c: r[c] for c in by}, "metric": metric, "unit": unit, "n": int(r["n"]),
                     "mean [95 % CI]": cell, "interval": str(r["interval"])})  # fmt: skip
    cols = [*by, "metric", "unit", "n", "mean [95 % CI]", "interval"]
    return markdown_table(pd.DataFrame(rows, columns=cols))


def describe_text(d: Mapping[str, Any]) -> str:
    """An object's ``describe()`` as one line: ``"impulse: magnitude 0.2, start 5, ..."``.

    The first entry (``disturbance``, ``controller``, ``kind``, ``plant``) names it;
    nested descriptions go in parentheses.

    >>> describe_text({"disturbance": "impulse", "magnitude": 0.2, "start": 5.0})
    'impulse: magnitude 0.2, start 5'
    """
    items = list(d.items())
    if not items:
        return ""
    (_, name), rest = items[0], items[1:]

    def value(v: Any) -> str:
        if isinstance(v, Mapping):
            return f"({describe_text(v)})"
        if isinstance(v, float):
            return f"{v:g}"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(value(x) for x in v) + "]"
        return str(v)

    body = ", ".join(f"{k} {value(v)}" for k, v in rest)
    return f"{name}: {body}" if body else str(name)


# -------------------------------------------------------------------------- writing
def write_text(path: Path, text: str, *, overwrite: bool = False) -> Path:
    r"""Write ``text`` with ``\n`` line ends; refuses an existing file unless ``overwrite``."""
    path = Path(path)
    with path.open("w" if overwrite else "x", newline="\n") as f:
        f.write(text)
    return path


def write_csv(df: pd.DataFrame, path: Path, *, overwrite: bool = False) -> Path:
    r"""Deterministic CSV: no index, ``%.6g`` floats, ``\n`` line ends.

    Never overwrites unless ``overwrite`` (a report refreshed on every call).
    """
    text = df.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    return write_text(path, text, overwrite=overwrite)


def markdown_table(df: pd.DataFrame) -> str:
    """A DataFrame as a Markdown table (cells as ``str``; no extra dependency).

    >>> print(markdown_table(pd.DataFrame({"a": [1], "b": ["x"]})), end="")
    | a | b |
    |---|---|
    | 1 | x |
    """
    cols = [str(c) for c in df.columns]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(str(v) for v in r) + " |" for r in df.itertuples(index=False)]
    return "\n".join(lines) + "\n"


_TEX = {"±": r"$\pm$", "%": r"\%", "_": r"\_", "&": r"\&", "<": r"$<$", ">": r"$>$"}


def _tex(s: Any) -> str:
    t = str(s)
    for a, b in _TEX.items():
        t = t.replace(a, b)
    return t


def latex_table(df: pd.DataFrame, caption: str) -> str:
    """A DataFrame as a LaTeX ``table`` (``tabular``, one ``l`` column each, caption below)."""
    cols = list(df.columns)
    lines = [r"\begin{table}[ht]", r"\centering", r"\small",
             r"\begin{tabular}{" + "l" * len(cols) + "}", r"\hline",
             " & ".join(_tex(c) for c in cols) + r" \\", r"\hline"]  # fmt: skip
    lines += [" & ".join(_tex(v) for v in r) + r" \\" for r in df.itertuples(index=False)]
    lines += [r"\hline", r"\end{tabular}", rf"\caption{{{_tex(caption)}}}", r"\end{table}"]
    return "\n".join(lines) + "\n"
