"""Figures from saved results (tidy per-step trajectory tables); matplotlib, Agg canvas.

Reports read data only: every function takes a DataFrame as written to
``trajectories.csv`` and writes a PNG.  Figures are built with
:class:`matplotlib.figure.Figure` on an Agg canvas, never through pyplot, so
they change no global backend or state (a notebook's backend is untouched)
and nothing is left open after saving.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import cast

import matplotlib as mpl
import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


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
    fig = Figure(figsize=(7.0, 2.4 * len(columns) + 0.6))
    FigureCanvasAgg(fig)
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
