"""Learning-curve figures from saved curves (``learning_curve.csv`` of each run).

:func:`curve_band` is the toolkit's one learning-curve band: each run's curve
smoothed over a rolling window, then the mean and confidence interval over
runs at every episode; :func:`plot_learning_curves` draws those bands, one panel per
curve (:class:`CurvePanel`), on the canvas of :mod:`hppo.reports.figures`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd

from hppo.reports import CURVE_WINDOW
from hppo.reports.figures import _label, _legend_outside, _new_figure
from hppo.reports.stats import Method, mean_ci

#: interval of the learning-curve band's mean over runs
CURVE_METHOD: Method = "bootstrap"


def curve_band(
    curves: pd.DataFrame,
    column: str,
    window: int = CURVE_WINDOW,
    *,
    confidence: float = 0.95,
    method: Method = CURVE_METHOD,
) -> pd.DataFrame:
    """Mean and confidence interval over runs of one learning-curve column, per episode.

    Each run's curve is first smoothed by a trailing rolling mean over
    ``window`` episodes (``min_periods=1``, so the first episodes average
    what there is); at each episode the statistic is over the runs that
    reached it (``n`` says how many; below 2 there is no interval).

    Parameters
    ----------
    curves : DataFrame
        Tidy learning curves: columns ``job`` (one value per run, e.g. per
        seed), ``episode`` and ``column``, one row per run x episode.
    column : str
        The curve to summarise (``return``, ``max_verticality``).
    window : int
        Episodes of the rolling mean, >= 1 (1: no smoothing).
    confidence : float
    method : {"bootstrap", "t"}
        Interval of the mean over runs (:func:`hppo.reports.stats.mean_ci`).

    Returns
    -------
    DataFrame
        Columns ``episode, mean, ci_low, ci_high, n``, one row per episode
        value in ``curves``, sorted.
    """
    missing = [c for c in ("job", "episode", column) if c not in curves.columns]
    if missing:
        raise ValueError(f"learning curves lack column(s) {missing}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    tidy = curves[["job", "episode", column]].sort_values(["job", "episode"], kind="stable")
    smooth = tidy.groupby("job", sort=False)[column].transform(
        lambda y: y.astype(float).rolling(window, min_periods=1).mean()
    )
    rows = []
    for episode, y in smooth.groupby(tidy["episode"], sort=True):
        m, lo, hi, n = mean_ci(y.to_numpy(dtype=float), confidence, method)
        rows.append({"episode": episode, "mean": m, "ci_low": lo, "ci_high": hi, "n": n})
    return pd.DataFrame(rows, columns=["episode", "mean", "ci_low", "ci_high", "n"])


class CurvePanel(NamedTuple):
    """One panel of :func:`plot_learning_curves`."""

    #: the learning-curve column drawn (``return``, ``success``, ``max_verticality``)
    column: str
    #: the y-axis label (default: the column and the window)
    ylabel: str | None = None
    #: a horizontal reference line and its legend text (e.g. a convergence bar)
    bar: tuple[float, str] | None = None
    #: the y-axis range (default: the data's)
    ylim: tuple[float, float] | None = None


def plot_learning_curves(
    curves: pd.DataFrame,
    panels: str | Sequence[str | CurvePanel],
    by: Sequence[str],
    path: Path,
    window: int = CURVE_WINDOW,
    *,
    labels: Mapping[str, str] | None = None,
    colours: Mapping[str, str] | None = None,
    title: str | None = None,
) -> Path | None:
    """Learning curves: per group of ``by``, the :func:`curve_band` mean and CI band.

    Parameters
    ----------
    curves : DataFrame
        Tidy learning curves (``job``, ``episode``, the panels' columns and
        the ``by`` columns).
    panels : str or sequence of str or CurvePanel
        One column, or one panel per entry, stacked top to bottom on a shared
        episode axis (a str is ``CurvePanel(column)``); a panel whose column
        the curves lack is left out.
    by : sequence of str
        One line and band per combination of these columns, the same colour
        in every panel.
    path : Path
        Where the PNG goes.
    window : int
        Episodes of each run's rolling mean (of a 0/1 column such as
        ``success``: the rolling rate).
    labels, colours : mapping, optional
        For one ``by`` column: the legend text and colour of each of its values
        (default ``key=value`` and matplotlib's cycle); the legends then go
        beside the axes.
    title : str, optional

    Returns
    -------
    Path or None
        ``path``, or None when there is no panel's column to draw.
    """
    entries = [panels] if isinstance(panels, str) else list(panels)
    todo = [CurvePanel(p) if isinstance(p, str) else p for p in entries]
    todo = [p for p in todo if p.column in curves.columns]
    if not todo or curves.empty:
        return None
    outside = labels is not None
    width, height = (8.0, 3.6) if outside else (7.0, 4.2)
    height += 2.6 * (len(todo) - 1)
    fig = _new_figure(width, height, layout=None if outside else "constrained")
    axes = fig.subplots(len(todo), 1, sharex=True, squeeze=False)[:, 0]
    groups = list(curves.groupby(list(by), sort=not outside, dropna=False) if by
                  else [((), curves)])  # fmt: skip
    colour_of: dict[str, Any] = dict(colours or {})
    for j, (ax, panel) in enumerate(zip(axes, todo)):
        for key, g in groups:
            band = curve_band(g, panel.column, window)
            name = str(key[0] if isinstance(key, tuple) and len(key) == 1 else key)
            lab = (labels or {}).get(name) or _label(by, key) or "all jobs"
            runs = g["job"].nunique()
            # once, in the first panel; one run alone needs none
            legend = f"{lab} ({runs} runs)" if j == 0 and (by or runs > 1) else None
            (line,) = ax.plot(band["episode"], band["mean"], color=colour_of.get(name),
                              label=legend)  # fmt: skip
            colour_of.setdefault(name, line.get_color())
            ax.fill_between(band["episode"], band["ci_low"], band["ci_high"], alpha=0.25,
                            color=line.get_color(), linewidth=0)  # fmt: skip
        if panel.bar is not None:
            ax.axhline(panel.bar[0], color="k", ls=":", lw=0.8, label=panel.bar[1])
        ax.set_ylabel(panel.ylabel or f"{panel.column}\n(rolling mean over {window} episodes)")
        if panel.ylim is not None:
            ax.set_ylim(*panel.ylim)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0] and outside:
            _legend_outside(ax, 8)
        elif ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    axes[-1].set_xlabel("training episode")
    what = f": {todo[0].column}" if len(todo) == 1 else ""
    axes[0].set_title(title or f"learning curves{what}, mean and 95 % CI over seeds")
    if outside:
        fig.savefig(path, dpi=110, bbox_inches="tight")  # the legends outside are kept
    else:
        fig.savefig(path, dpi=110)
    return path
