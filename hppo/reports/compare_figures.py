"""The figures of ``hppo compare``: learning curves, trajectories, push response, verticality.

Each takes tidy tables: ``curves`` (one row per training episode: ``job``,
``learner``, ``episode`` and the curve's column) and ``first`` (the first
episode of every controller per scenario: ``controller, scenario, t, <angle>_error_deg,
verticality``).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from hppo.reports.figures import curve_band

LEARNER_COLOURS = {"ppo": "tab:blue", "hybrid": "tab:red"}


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=110, bbox_inches="tight")  # legends outside are kept
    return path


def _legend_outside(ax: Any, fontsize: float = 7) -> None:
    """The legend to the right of the axes, where it hides no data."""
    ax.legend(fontsize=fontsize, loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0)


def learning_curves(curves: pd.DataFrame, column: str, bar: float, labels: Mapping[str, str],
                    path: Path, *, title: str, ylabel: str,
                    window: int = 20) -> Path:  # fmt: skip
    """Mean over seeds with a 95 % CI band per learner, and the convergence bar."""
    fig = Figure(figsize=(8, 3.6))
    ax = fig.add_subplot()
    for learner, g in curves.groupby("learner", sort=False):
        band = curve_band(g, column, window)
        colour = LEARNER_COLOURS.get(str(learner))
        n = g["job"].nunique()
        ax.plot(band["episode"], band["mean"], color=colour,
                label=f"{labels[str(learner)]} (mean of {n})")  # fmt: skip
        ax.fill_between(band["episode"], band["ci_low"], band["ci_high"], color=colour,
                        alpha=0.2, label="95 % CI")  # fmt: skip
    ax.axhline(bar, color="k", ls=":", lw=0.8, label=f"convergence bar {bar:g}")
    ax.set_xlabel("training episode")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    _legend_outside(ax, 8)
    return _save(fig, path)


def first_episodes(first: pd.DataFrame, column: str, path: Path, *, labels: Mapping[str, str],
                   title: str, ylabel: str, size: tuple[float, float] = (8, 4.2),
                   t_range: tuple[float, float] = (0.0, np.inf),
                   starts: Mapping[str, str] | None = None,
                   ylim: tuple[float, float] | None = None,
                   hline: tuple[float, str] | None = None,
                   span: tuple[float, float, str] | None = None) -> Path:  # fmt: skip
    """``column`` against time for the first episode of each controller (one scenario).

    Angle columns (``*_deg``) break their line where the angle wraps.
    """
    fig = Figure(figsize=size)
    ax = fig.add_subplot()
    for name, g in first.groupby("controller", sort=False):
        t = g["t"].to_numpy(dtype=float)
        y = g[column].to_numpy(dtype=float).copy()
        if column.endswith("_deg"):
            y[1:][np.abs(np.diff(y)) > 180.0] = np.nan
        w = (t >= t_range[0]) & (t <= t_range[1])
        start = (starts or {}).get(str(name), "")
        ax.plot(t[w], y[w], label=labels[str(name)] + start)
    if span is not None:
        ax.axvspan(span[0], span[1], color="grey", alpha=0.3, label=span[2])
    if hline is not None:
        ax.axhline(hline[0], color="k", ls=":", lw=0.8, label=hline[1])
    if ylim is not None:
        ax.set_ylim(*ylim)
    ax.set_xlabel("time [s]")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    _legend_outside(ax)
    return _save(fig, path)
