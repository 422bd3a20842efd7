"""Figures from saved results (tidy tables); matplotlib, Agg canvas.

Reports read data only: every function takes a tidy DataFrame as written to
disk (``trajectories.csv``, a :func:`hppo.reports.tables.summarize` table,
the noise sweep's ``noise.csv``) and writes a PNG.  Figures are built with
:class:`matplotlib.figure.Figure` on an Agg canvas, never through pyplot, so
they change no global backend or state (a notebook's backend is untouched)
and nothing is left open after saving.  Learning curves: :mod:`hppo.reports.curves`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal, cast

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hppo.reports.tables import unit_of


def _new_figure(
    width: float = 6.4, height: float = 4.0, layout: Literal["constrained"] | None = "constrained"
) -> Figure:
    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def _label(names: Sequence[str], key: Any) -> str:
    """``a=1, b=x`` for one group of a ``groupby(names)``."""
    key_t = key if isinstance(key, tuple) else (key,)
    return ", ".join(f"{k}={v}" for k, v in zip(names, key_t))


def plot_time_series(
    traj: pd.DataFrame,
    columns: Sequence[str],
    ylabels: Sequence[str],
    path: Path,
    *,
    title: str = "",
    switch_times: Mapping[int, float] | None = None,
    reference: Sequence[float | None] | None = None,
    dpi: int = 120,
) -> Path:
    """One panel per column against time ``t`` [s], one line per episode.

    Parameters
    ----------
    traj : DataFrame
        Tidy trajectories with columns ``episode``, ``t`` and ``columns``.
    columns, ylabels : sequence of str
        What to plot and the y-axis label (with units) of each panel.
    path : Path
        Where the PNG goes.
    switch_times : mapping of episode -> switch time [s], optional
        Drawn as dashed vertical lines in the episode's colour (NaN: none).
    reference : sequence of float or None, optional
        A horizontal reference line per panel (e.g. 0 deg, verticality 0.9).
    """
    if len(columns) != len(ylabels):
        raise ValueError(f"need one y label per column, got {len(columns)} and {len(ylabels)}")
    missing = [c for c in ("episode", "t", *columns) if c not in traj.columns]
    if missing:
        raise ValueError(f"trajectory table lacks column(s) {missing}")
    fig = _new_figure(7.0, 2.4 * len(columns) + 0.6, layout=None)
    axes = fig.subplots(len(columns), 1, sharex=True, squeeze=False)
    colours = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
    switch_times = switch_times or {}
    for j, (col, lab) in enumerate(zip(columns, ylabels)):
        ax = axes[j, 0]
        drew_switch = False
        for k, (ep, g) in enumerate(traj.groupby("episode", sort=True)):
            c = colours[k % len(colours)]
            ax.plot(g["t"].to_numpy(), g[col].to_numpy(), color=c, lw=1.2, label=f"episode {ep}")
            ts = switch_times.get(cast(int, ep), np.nan)
            if np.isfinite(ts):
                ax.axvline(ts, color=c, ls="--", lw=0.9,
                           label=None if drew_switch else "switch")  # fmt: skip
                drew_switch = True
        if reference is not None and reference[j] is not None:
            ax.axhline(float(reference[j]), color="0.5", lw=0.8, ls=":")  # type: ignore[arg-type]
        ax.set_ylabel(lab)
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
    axes[-1, 0].set_xlabel("time [s]")
    if title:
        axes[0, 0].set_title(title)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    fig.clear()
    return path


def log_spaced(values: Sequence[float] | np.ndarray) -> bool:
    """Positive values that span a decade or more, closer to even in log than in linear.

    >>> log_spaced([1e-4, 1e-3, 1e-2]), log_spaced([1, 2, 3, 4]), log_spaced([0, 1, 10])
    (True, False, False)
    """
    v = np.unique(np.asarray(values, dtype=float))
    if v.size < 3 or not np.all(np.isfinite(v)) or v[0] <= 0 or v[-1] / v[0] < 10:
        return False
    return bool(np.std(np.diff(np.log(v))) / np.mean(np.diff(np.log(v)))
                < np.std(np.diff(v)) / np.mean(np.diff(v)))  # fmt: skip


def plot_metric_vs(
    summary: pd.DataFrame,
    metric: str,
    x: str,
    others: Sequence[str],
    path: Path,
    title: str = "",
    unit: str | None = None,
) -> Path | None:
    """``metric`` (mean with CI error bars) against the swept key ``x``.

    A numeric ``x`` is drawn to scale, on a log axis when its values are log-spaced
    (:func:`log_spaced`), one line per combination of ``others``; any other ``x`` (a
    controller, a plant) as grouped bars, one per combination.  Error bars only where the
    group has an interval (two or more values); a combination whose metric is not
    defined (NaN throughout: no push, no cart) gets no line.

    Parameters
    ----------
    summary : DataFrame
        A :func:`hppo.reports.tables.summarize` table grouped by ``x`` and ``others``.
    metric : str
        The ``metric`` rows to draw.
    x : str
        The swept key on the x axis.
    others : sequence of str
        The other grouping keys.
    path : Path
        Where the PNG goes.
    title : str
        Default ``"<metric> vs <x> (mean, 95 % CI)"``.
    unit : str, optional
        The y axis's unit; default :func:`~hppo.reports.tables.unit_of` (``N or N m`` for
        an input: a caller that knows the plant says which).

    Returns
    -------
    Path or None
        ``path``, or None when ``metric`` has no finite mean (nothing drawn).
    """
    s = summary[summary["metric"] == metric]
    if s.empty or not np.isfinite(s["mean"].to_numpy(dtype=float)).any():
        return None
    numeric = pd.api.types.is_numeric_dtype(s[x]) and not pd.api.types.is_bool_dtype(s[x])
    labels = list(dict.fromkeys(str(v) for v in s[x]))
    fig = _new_figure()
    ax = fig.add_subplot(1, 1, 1)
    groups = [(k, g) for k, g in (s.groupby(list(others), sort=True, dropna=False) if others
                                  else [((), s)])
              if np.isfinite(g["mean"].to_numpy(dtype=float)).any()]  # fmt: skip
    width = 0.8 / max(1, len(groups))
    for j, (key, g) in enumerate(groups):
        g = g.sort_values(x) if numeric else g
        m = g["mean"].to_numpy(dtype=float)
        lo = g["ci_low"].to_numpy(dtype=float)
        hi = g["ci_high"].to_numpy(dtype=float)
        has = np.isfinite(lo) & np.isfinite(hi)  # an interval: n allows one
        err = np.clip(np.vstack([np.where(has, m - lo, 0.0), np.where(has, hi - m, 0.0)]), 0, None)
        label = _label(others, key) or None
        if numeric:
            xs = g[x].to_numpy(dtype=float)
            (line,) = ax.plot(xs, m, marker="o", label=label)
            if has.any():
                ax.errorbar(xs[has], m[has], yerr=err[:, has], fmt="none", capsize=4,
                            color=line.get_color())  # fmt: skip
        else:
            shift = (j - (len(groups) - 1) / 2) * width
            pos = np.array([labels.index(str(v)) for v in g[x]]) + shift
            ax.bar(pos, m, width=width * 0.95, label=label)
            if has.any():
                ax.errorbar(pos[has], m[has], yerr=err[:, has], fmt="none", capsize=3,
                            color="k", lw=0.8)  # fmt: skip
    if numeric and log_spaced(s[x].to_numpy(dtype=float)):
        ax.set_xscale("log")
    if not numeric:
        ax.set_xticks(range(len(labels)), labels)
    unit = unit_of(metric) if unit is None else unit
    ax.set_xlabel(x)
    ax.set_ylabel(f"{metric.replace('_', ' ')} [{unit}]" if unit else metric.replace("_", " "))
    ax.set_title(title or f"{metric} vs {x} (mean, 95 % CI)")
    ax.grid(True, alpha=0.3, axis="y" if not numeric else "both")
    if others and groups:
        ax.legend(fontsize="small")
    fig.savefig(path, dpi=110)
    return path


def _legend_outside(ax: Any, fontsize: float = 7) -> None:
    """The legend to the right of the axes, where it hides no data."""
    ax.legend(fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def unwrap_deg(angles: Sequence[float] | np.ndarray) -> np.ndarray:
    """One episode's angles [deg] unwrapped: no jump of 360 deg where the angle wraps.

    A wrapped angle error jumps from +180 to -180 deg when the pole goes over the top;
    drawn, the jump is a vertical line.  Unwrapped, a full turn reads 360 deg.  NaN (past
    an episode's end) stays NaN.

    >>> unwrap_deg([170.0, -170.0, -150.0, float("nan")]).round(6).tolist()
    [170.0, 190.0, 210.0, nan]
    """
    a = np.array(angles, dtype=float)
    ok = np.isfinite(a)
    a[ok] = np.rad2deg(np.unwrap(np.deg2rad(a[ok])))
    return a


#: what an unwrapped angle's axis label adds (evaluate's and compare's figures)
UNWRAPPED_NOTE = "(unwrapped: ±360 = a full turn)"


def plot_first_episodes(
    first: pd.DataFrame,
    column: str,
    path: Path,
    *,
    labels: Mapping[str, str],
    title: str,
    ylabel: str,
    size: tuple[float, float] = (8, 4.2),
    t_range: tuple[float, float] = (0.0, np.inf),
    starts: Mapping[str, str] | None = None,
    ylim: tuple[float, float] | None = None,
    hline: tuple[float, str] | None = None,
    span: tuple[float, float, str] | None = None,
) -> Path:
    """``column`` against time ``t`` for one episode per ``controller`` (one scenario).

    Angle columns (``*_deg``) are unwrapped over the whole episode (:func:`unwrap_deg`:
    no vertical line where the angle wraps; a full turn reads 360 deg), and their axis
    label says so; ``span`` shades a time window (e.g. a push), ``hline`` draws a
    reference.
    """
    fig = _new_figure(*size, layout=None)
    ax = fig.add_subplot()
    angle = column.endswith("_deg")
    for name, g in first.groupby("controller", sort=False):
        t = g["t"].to_numpy(dtype=float)
        y = unwrap_deg(g[column].to_numpy(dtype=float)) if angle else g[column].to_numpy(float)
        w = (t >= t_range[0]) & (t <= t_range[1])
        ax.plot(t[w], y[w], label=labels[str(name)] + (starts or {}).get(str(name), ""))
    if span is not None:
        ax.axvspan(span[0], span[1], color="grey", alpha=0.3, label=span[2])
    if hline is not None:
        ax.axhline(hline[0], color="k", ls=":", lw=0.8, label=hline[1])
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(f"{ylabel}\n{UNWRAPPED_NOTE}" if angle and "unwrapped" not in ylabel else ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    fig.savefig(path, dpi=110, bbox_inches="tight")  # the legend outside is kept
    return path


def plot_noise(
    table: pd.DataFrame,
    path: Path,
    *,
    labels: Mapping[str, str] | None = None,
    estimated: str = "kalman",
    title: str = "",
) -> Path:
    """Success rate (Wilson 95 % CI) against the angle-noise level, per controller.

    ``table``: one row per episode with ``controller``, ``estimator``,
    ``angle_std_rad`` and ``success``.  Left panels: through the estimator
    ``estimated``; right: the raw measurements (every other estimator value).
    With a ``held`` column, a second row of panels gives that rate (no fall: the
    balance task's bar for every controller).  One colour and marker per controller
    throughout; log x axis, each controller's points shifted by a few percent so equal
    rates stay visible.
    """
    from hppo.reports.stats import wilson

    outcomes = [("success", "success rate [1]\n(the task's bar)")]
    if "held" in table:
        outcomes.append(("held", "held, no fall [1]\n(the balance task's bar)"))
    rows = len(outcomes)
    fig = _new_figure(10.0, 1.0 + 3.2 * rows, layout=None)
    grid = [[fig.add_subplot(rows, 2, 2 * r + 1), fig.add_subplot(rows, 2, 2 * r + 2)]
            for r in range(rows)]  # fmt: skip
    cycle = mpl.rcParams["axes.prop_cycle"].by_key()["color"]
    names = list(dict.fromkeys(str(c) for c in table["controller"]))
    markers = "osD^vP*X"
    for axes, (column, ylabel) in zip(grid, outcomes, strict=True):
        for (name, est), g in table.groupby(["controller", "estimator"], sort=False):
            i = names.index(str(name))
            shift = 10 ** (0.025 * (i - (len(names) - 1) / 2))
            s = g.groupby("angle_std_rad")[column].agg(["sum", "count"]).sort_index()
            ci = np.array([wilson(int(k), int(n)) for k, n in zip(s["sum"], s["count"])])
            rate = (s["sum"] / s["count"]).to_numpy(dtype=float)
            ax = axes[0 if est == estimated else 1]
            ax.errorbar(s.index.to_numpy(dtype=float) * shift, rate,
                        yerr=np.vstack([rate - ci[:, 0], ci[:, 1] - rate]),
                        color=cycle[i % len(cycle)], marker=markers[i % len(markers)], ms=5,
                        capsize=2, alpha=0.85,
                        label=(labels or {}).get(str(name), str(name)))  # fmt: skip
        for ax, what in zip(axes, (f"through the estimator ({estimated})", "raw measurements")):
            ax.set_xscale("log")
            ax.set_ylim(-0.03, 1.03)
            ax.grid(True, alpha=0.3, which="both")
            if column == outcomes[0][0]:
                ax.set_title(what, fontsize="medium")
            if column == outcomes[-1][0]:
                ax.set_xlabel("angle noise std [rad]")
        axes[1].sharex(axes[0])
        axes[1].tick_params(labelleft=False)
        axes[0].set_ylabel(ylabel)
    handles, labs = grid[0][0].get_legend_handles_labels()
    fig.legend(handles, labs, fontsize="small", loc="center right")
    fig.suptitle(title or "success against sensor noise")
    top = 1.0 - 0.75 / (1.0 + 3.2 * rows)
    fig.subplots_adjust(left=0.09, right=0.8, bottom=0.4 / rows / 2.5 + 0.05, top=top - 0.06,
                        wspace=0.08, hspace=0.25)  # fmt: skip
    fig.savefig(path, dpi=110)
    return path
