"""Learning-curve figures from saved curves (``learning_curve.csv``, evaluations of each run).

:func:`curve_band` is the toolkit's one learning-curve band: each run's curve
smoothed over a rolling window, read on a grid shared by the runs (episodes or
environment steps), then the mean and confidence interval over the runs that cover each
point; :func:`plot_learning_curves` draws them against environment steps, the band only
where at least :data:`MIN_RUNS` runs cover a point and each run's own line elsewhere, one
panel per curve (:class:`CurvePanel`), on the canvas of :mod:`hppo.reports.figures`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from hppo.reports import CURVE_WINDOW
from hppo.reports.figures import _label, _legend_outside, _new_figure
from hppo.reports.stats import Method, mean_ci

#: interval of the learning-curve band's mean over runs
CURVE_METHOD: Method = "bootstrap"


#: a band (mean and CI over runs) is drawn only where at least this many runs cover a point;
#: elsewhere each run's own line
MIN_RUNS = 3
#: most points of a band's grid (a longer union of the runs' points is thinned evenly)
MAX_POINTS = 500


def _aligned(
    curves: pd.DataFrame, column: str, window: int, x: str, max_points: int = MAX_POINTS
) -> tuple[np.ndarray, list[Any], np.ndarray]:
    """Each run's smoothed curve on one grid of ``x``: ``(grid, jobs, values (runs, grid))``.

    A run's curve is smoothed over ``window`` of its rows (trailing, ``min_periods=1``), then
    read at the grid points within its own first and last ``x`` (linearly between its
    points); NaN outside them: a run covers only the span it was measured on.  The grid is
    the union of the runs' ``x`` values, thinned evenly to ``max_points`` if longer.
    """
    missing = [c for c in ("job", x, column) if c not in curves.columns]
    if missing:
        raise ValueError(f"learning curves lack column(s) {missing}")
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    tidy = curves[["job", x, column]].dropna(subset=[x, column])
    tidy = tidy.sort_values(["job", x], kind="stable")
    grid = np.unique(tidy[x].to_numpy(dtype=float))
    if grid.size > max_points:
        grid = np.unique(np.quantile(grid, np.linspace(0.0, 1.0, max_points),
                                     method="nearest"))  # fmt: skip
    jobs, rows = [], []
    for job, g in tidy.groupby("job", sort=False):
        gx = g[x].to_numpy(dtype=float)
        gy = g[column].astype(float).rolling(window, min_periods=1).mean().to_numpy()
        # one value per x (the last row of a repeated x, e.g. episodes ending together)
        keep = np.r_[gx[1:] != gx[:-1], True]
        gx, gy = gx[keep], gy[keep]
        inside = (grid >= gx[0]) & (grid <= gx[-1])
        row = np.full(grid.size, np.nan)
        row[inside] = np.interp(grid[inside], gx, gy)
        jobs.append(job)
        rows.append(row)
    return grid, jobs, np.array(rows).reshape(len(rows), grid.size)


def curve_band(
    curves: pd.DataFrame,
    column: str,
    window: int = CURVE_WINDOW,
    *,
    x: str = "episode",
    confidence: float = 0.95,
    method: Method = CURVE_METHOD,
) -> pd.DataFrame:
    """Mean and confidence interval over runs of one learning-curve column, per ``x``.

    Each run's curve is first smoothed by a trailing rolling mean over
    ``window`` rows (``min_periods=1``, so the first episodes average
    what there is), then read on a grid of ``x`` shared by the runs
    (:func:`_aligned`: a run counts only within the span it was measured on);
    at each point the statistic is over the runs that cover it (``n`` says how many;
    below 2 there is no interval).

    Parameters
    ----------
    curves : DataFrame
        Tidy learning curves: columns ``job`` (one value per run, e.g. per
        seed), ``x`` and ``column``, one row per run x point.
    column : str
        The curve to summarise (``return``, ``max_verticality``).
    window : int
        Rows of the rolling mean, >= 1 (1: no smoothing).
    x : str
        The axis the runs are aligned on: ``episode`` or ``env_steps`` (runs that
        evaluate or finish episodes at different steps are read between their points).
    confidence : float
    method : {"bootstrap", "t"}
        Interval of the mean over runs (:func:`hppo.reports.stats.mean_ci`).

    Returns
    -------
    DataFrame
        Columns ``x, mean, ci_low, ci_high, n``, one row per grid point, sorted.
    """
    grid, _, values = _aligned(curves, column, window, x)
    rows = []
    for k, point in enumerate(grid):
        y = values[:, k]
        m, lo, hi, n = mean_ci(y[np.isfinite(y)], confidence, method)
        rows.append({x: point if x != "episode" else int(point), "mean": m, "ci_low": lo,
                     "ci_high": hi, "n": n})  # fmt: skip
    return pd.DataFrame(rows, columns=[x, "mean", "ci_low", "ci_high", "n"])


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
    #: rows of each run's rolling mean (default: the call's ``window``; 1 for evaluations)
    window: int | None = None


def _x_axis(curves: pd.DataFrame, x: str | None) -> str:
    """The x column: ``x``, else ``env_steps`` if the curves have it, else ``episode``."""
    if x is not None:
        return x
    return "env_steps" if "env_steps" in curves.columns else "episode"


X_LABELS = {"env_steps": "environment steps (agent steps, all envs)",
            "episode": "training episode"}  # fmt: skip


def _draw_group(ax: Any, g: pd.DataFrame, panel: CurvePanel, window: int, x: str,
                min_runs: int, colour: Any, legend: str | None) -> tuple[Any, bool]:  # fmt: skip
    """One group's curves on ``ax``: mean and band where >= ``min_runs`` cover; else each run.

    Returns the colour used and whether single runs' lines were drawn.
    """
    grid, _, values = _aligned(g, panel.column, panel.window or window, x)
    covered = np.isfinite(values).sum(axis=0)
    band = covered >= min_runs
    mean = np.full(grid.size, np.nan)
    lo, hi = mean.copy(), mean.copy()
    for k in np.flatnonzero(band):
        y = values[:, k]
        mean[k], lo[k], hi[k], _ = mean_ci(y[np.isfinite(y)], 0.95, CURVE_METHOD)
    marker = "o" if grid.size <= 60 else None  # few points (evaluations): mark them
    (line,) = ax.plot(grid, mean, color=colour, lw=1.8, marker=marker, ms=3,
                      label=legend if band.any() else None)  # fmt: skip
    colour = line.get_color()
    ax.fill_between(grid, lo, hi, alpha=0.25, color=colour, linewidth=0)
    # where fewer runs cover a point: their own lines, thin, no band (one run: its line)
    few = ~band
    if few.any():
        # one step either side, so the single lines meet the mean's ends
        edge = few | np.r_[few[1:], False] | np.r_[False, few[:-1]]
        lw = 0.9 if values.shape[0] >= min_runs else 1.5
        for j, row in enumerate(values):
            ys = np.where(edge, row, np.nan)
            ax.plot(grid, ys, color=colour, lw=lw, alpha=0.8, marker=marker, ms=2,
                    label=legend if (j == 0 and not band.any()) else None)  # fmt: skip
    return colour, bool(few.any() and values.shape[0] > 1)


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
    x: str | None = None,
    min_runs: int = MIN_RUNS,
) -> Path | None:
    """Learning curves: per group of ``by``, the mean and CI band over its runs.

    Against environment steps (``x``; default ``env_steps`` when the curves have it), so
    runs that finish their episodes at different rates stay aligned.  The mean and the
    band (:data:`CURVE_METHOD`, 95 %) are drawn only where at least ``min_runs`` runs
    cover a point (:func:`_aligned`); elsewhere each run's own line, thin, without a
    band (a mean of one or two runs would jump where a run ends).

    Parameters
    ----------
    curves : DataFrame
        Tidy learning curves (``job``, ``x``, the panels' columns and the ``by``
        columns); a panel reads only the rows where its column is set, so one frame can
        hold curves of different kinds (training episodes, evaluations).
    panels : str or sequence of str or CurvePanel
        One column, or one panel per entry, stacked top to bottom on a shared
        x axis (a str is ``CurvePanel(column)``); a panel whose column
        the curves lack is left out.
    by : sequence of str
        One line and band per combination of these columns, the same colour
        in every panel.
    path : Path
        Where the PNG goes.
    window : int
        Rows of each run's rolling mean (of a 0/1 column such as ``success``: the
        rolling rate); a panel's own ``window`` replaces it.
    labels, colours : mapping, optional
        For one ``by`` column: the legend text and colour of each of its values
        (default ``key=value`` and matplotlib's cycle); the legends then go
        beside the axes.
    title : str, optional
    x : str, optional
        The x column (``env_steps`` or ``episode``).
    min_runs : int
        Runs that must cover a point for the mean and band to be drawn there.

    Returns
    -------
    Path or None
        ``path``, or None when there is no panel's column to draw.
    """
    entries = [panels] if isinstance(panels, str) else list(panels)
    todo = [CurvePanel(p) if isinstance(p, str) else p for p in entries]
    todo = [p for p in todo if p.column in curves.columns and curves[p.column].notna().any()]
    if not todo or curves.empty:
        return None
    x = _x_axis(curves, x)
    outside = labels is not None
    width, height = (8.0, 3.6) if outside else (7.0, 4.2)
    height += 2.6 * (len(todo) - 1)
    fig = _new_figure(width, height, layout=None if outside else "constrained")
    axes = fig.subplots(len(todo), 1, sharex=True, squeeze=False)[:, 0]
    groups = list(curves.groupby(list(by), sort=not outside, dropna=False) if by
                  else [((), curves)])  # fmt: skip
    colour_of: dict[str, Any] = dict(colours or {})
    for j, (ax, panel) in enumerate(zip(axes, todo)):
        singles = False
        for key, g in groups:
            g = g[g[panel.column].notna()]
            if g.empty:
                continue
            name = str(key[0] if isinstance(key, tuple) and len(key) == 1 else key)
            lab = (labels or {}).get(name) or _label(by, key) or "all jobs"
            runs = g["job"].nunique()
            # once, in the first panel; one run alone needs none
            legend = f"{lab} ({runs} runs)" if j == 0 and (by or runs > 1) else None
            colour, few = _draw_group(ax, g, panel, window, x, min_runs, colour_of.get(name),
                                      legend)  # fmt: skip
            colour_of.setdefault(name, colour)
            singles |= few
        if singles and j == 0:
            ax.plot([], [], color="0.4", lw=0.9, label=f"thin: each run, where < {min_runs} cover")
        if panel.bar is not None:
            ax.axhline(panel.bar[0], color="k", ls=":", lw=0.8, label=panel.bar[1])
        w = panel.window or window
        ax.set_ylabel(panel.ylabel or f"{panel.column}\n(rolling mean over {w} episodes)")
        if panel.ylim is not None:
            ax.set_ylim(*panel.ylim)
        ax.grid(True, alpha=0.3)
        if ax.get_legend_handles_labels()[0] and outside:
            _legend_outside(ax, 8)
        elif ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize="small")
    axes[-1].set_xlabel(X_LABELS.get(x, x))
    what = f": {todo[0].column}" if len(todo) == 1 else ""
    axes[0].set_title(title or f"learning curves{what}, mean and 95 % CI over seeds\n"
                      f"(where >= {min_runs} cover a point; else each run)")  # fmt: skip
    if outside:
        fig.savefig(path, dpi=110, bbox_inches="tight")  # the legends outside are kept
    else:
        fig.savefig(path, dpi=110)
    return path
