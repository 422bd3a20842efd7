"""What ``hppo evaluate`` shows: its Markdown summary, console lines and figures.

Everything here takes tables and plain values (no plant or controller
objects): the command passes the descriptions of the objects that ran.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hppo.reports.figures import UNWRAPPED_NOTE, plot_time_series, unwrap_deg
from hppo.reports.tables import interval_note, summary_markdown

#: the figures :func:`evaluation_figures` can write
PLOT_FILES: tuple[str, ...] = ("angles.png", "cart.png", "input.png", "verticality.png")


def evaluation_markdown(title: str, command: str, settings: Sequence[str],
                        summary: pd.DataFrame, metrics_doc: str) -> str:  # fmt: skip
    """``summary.md``: the title, the command, one bullet per setting, the summary table."""
    md = [f"# Evaluation: {title}", "", f"Command: `{command}`", ""]
    md += [f"- {s}" for s in settings]
    md += ["", interval_note(summary), "", summary_markdown(summary),
           f"Metric definitions: see `{metrics_doc}`.", ""]  # fmt: skip
    return "\n".join(md)


def summary_lines(summary: pd.DataFrame) -> list[str]:
    """One console line per metric: mean, 95 % CI and the count.

    A metric no episode has (a recovery without a push, the cart's travel on the
    acrobot) gets no line of numbers: one last line names them.
    """
    out, absent = [], []
    for _, r in summary.iterrows():
        if int(r["n"]) == 0:
            absent.append(str(r["metric"]))
            continue
        m, lo, hi = float(r["mean"]), float(r["ci_low"]), float(r["ci_high"])
        ci = f"[{lo:.4g}, {hi:.4g}]" if np.isfinite(lo) else "[n/a]"
        out.append(f"  {r['metric']:<22} {m:>10.4g}  95% CI {ci}  (n={int(r['n'])})")
    if absent:
        out.append(f"  (not defined in this run: {', '.join(absent)})")
    return out


def unwrapped(traj: pd.DataFrame, columns: Sequence[str]) -> pd.DataFrame:
    """``traj`` with each episode's angle columns [deg] unwrapped (no jump of 360 deg).

    A wrapped angle error jumps from +180 to -180 deg when the pole goes over the top;
    drawn, the jump is a vertical line.  Unwrapped, a full turn reads 360 deg.

    >>> t = pd.DataFrame({"episode": [0, 0, 0], "e_deg": [170.0, -170.0, -150.0]})
    >>> unwrapped(t, ["e_deg"])["e_deg"].round(6).tolist()
    [170.0, 190.0, 210.0]
    """
    out = traj.copy()
    for c in columns:  # each episode by itself (:func:`~hppo.reports.figures.unwrap_deg`)
        out[c] = out.groupby("episode", sort=False)[c].transform(
            lambda v: pd.Series(unwrap_deg(v.to_numpy(dtype=float)), index=v.index)
        )
    return out


def evaluation_figures(
    run_dir: Path,
    traj: pd.DataFrame,
    switch_times: dict[int, float],
    *,
    title: str,
    input_label: str,
    hold_verticality: float,
    track_limit: float | None = None,
) -> list[Path]:
    """Angle errors, input, verticality (and the cart for a cart–pole) against time."""
    if traj.empty:
        return []
    angles = [c for c in traj.columns if c.endswith("_error_deg")]
    labels = [f"{c[: -len('_error_deg')]} − upright [deg]\n{UNWRAPPED_NOTE}"
              for c in angles]  # fmt: skip
    traj = unwrapped(traj, angles)
    kw = {"title": title, "switch_times": switch_times}
    out = [
        plot_time_series(traj, angles, labels, run_dir / "angles.png",
                         reference=[0.0] * len(angles), **kw),  # type: ignore[arg-type]
        plot_time_series(traj, ["u"], [input_label], run_dir / "input.png", **kw),  # type: ignore[arg-type]
        plot_time_series(traj, ["verticality"], ["verticality [1]"], run_dir / "verticality.png",
                         reference=[hold_verticality], **kw),  # type: ignore[arg-type]
    ]  # fmt: skip
    if track_limit is not None:
        out.append(plot_time_series(traj, ["x"], [f"cart position [m] (track ±{track_limit:g} m)"],
                                    run_dir / "cart.png", reference=[0.0], **kw))  # type: ignore[arg-type]  # fmt: skip
    return out
