"""What ``hppo robustness`` writes from its runs table: scores, Markdown, bar plot, curves.

Reads tidy tables only (``runs.csv`` / ``scores.csv`` as written), so a sweep
over controllers is reported from its jobs' files the same way
(:mod:`hppo.reports.sweep_report`).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from hppo.reports.figures import _new_figure
from hppo.reports.stats import wilson
from hppo.reports.tables import markdown_table

#: what the leaderboard calls each category
CATEGORY_TITLES: dict[str, str] = {
    "model": "model parameters",
    "velocity_noise": "velocity noise",
    "torque_noise": "torque noise",
    "torque_response": "torque response",
    "delay": "time delay",
    "perturbation": "perturbations",
    "overall": "overall",
}


def paired_difference(base: pd.DataFrame, other: pd.DataFrame) -> pd.DataFrame | None:
    r"""``other``'s scores minus ``base``'s, unit by unit, with the difference's standard error.

    ``base``, ``other``: two runs' ``units.csv`` (one row per unit the board's rule counts:
    ``category``, the unit's keys, ``passed``), from the same protocol and seed, so each
    unit is the same level or run with the same seeds in both.  Per category, with
    ``d_u`` = other's ``passed`` minus base's over its ``n`` units: the difference
    ``mean(d)`` (= the difference of the category scores) and its standard error
    ``std(d) / sqrt(n)`` (``ddof`` 1); the overall row, the mean over the ``C`` categories
    and ``sqrt(sum se_c^2) / C`` (the categories' runs are independent).  Pairing removes
    what the two share (the same hard level, the same unlucky pulse profile), so the error
    is that of the comparison, smaller than either score's own interval.

    Columns ``category, difference, se``; None when the two have other units (another
    protocol, split, size or seed).
    """
    keys = [c for c in base.columns if c != "passed"]
    if sorted(keys) != sorted(c for c in other.columns if c != "passed") or len(base) != len(other):
        return None
    both = base.merge(other, on=keys, how="inner", suffixes=("_base", "_other"))
    if len(both) != len(base) or both.duplicated(keys).any():
        return None
    d = both["passed_other"].astype(float) - both["passed_base"].astype(float)
    rows = []
    for cat, g in d.groupby(both["category"], sort=False):
        se = float(g.std(ddof=1) / np.sqrt(len(g))) if len(g) > 1 else 0.0
        rows.append({"category": cat, "difference": float(g.mean()), "se": se})
    out = pd.DataFrame(rows)
    overall = {"category": "overall", "difference": float(out["difference"].mean()),
               "se": float(np.sqrt((out["se"] ** 2).sum()) / len(out))}  # fmt: skip
    return pd.concat([out, pd.DataFrame([overall])], ignore_index=True)


def score_table(scores: pd.DataFrame) -> pd.DataFrame:
    """Scores with their Wilson 95 % interval, on the units the score counts.

    Levels in the noise categories, runs elsewhere (:func:`hppo.evaluation.realai.scores`);
    the overall row: the mean of the categories, no interval.
    """
    out = scores.copy()
    lows, highs = [], []
    for r in out.to_dict("records"):
        if r["category"] == "overall":
            lows.append(np.nan)
            highs.append(np.nan)
        else:
            lo, hi = wilson(int(r["passed"]), int(r["units"]))
            lows.append(lo)
            highs.append(hi)
    out["ci_low"], out["ci_high"] = lows, highs
    return out


def scores_markdown(title: str, command: str, settings: Sequence[str], table: pd.DataFrame,
                    verdicts: Sequence[str] = ()) -> str:  # fmt: skip
    """``scores.md``: the verdicts, the command, what ran, the score table (95 % CI)."""
    rows = []
    for r in table.to_dict("records"):
        lo, hi = float(r["ci_low"]), float(r["ci_high"])
        ci = "" if not np.isfinite(lo) else f"[{lo:.3f}, {hi:.3f}]"
        cat = str(r["category"])
        passed = "" if cat == "overall" else f"{int(r['passed'])} / {int(r['units'])} {r['unit']}"
        rows.append({"category": CATEGORY_TITLES.get(cat, cat), "passed": passed,
                     "score": f"{float(r['score']):.3f}", "95 % CI": ci,
                     "runs": int(r["runs"]), "successes": int(r["successes"]),
                     "fraction of runs": f"{float(r['fraction']):.3f}"})  # fmt: skip
    lines = [f"# {title}", ""]
    for i, v in enumerate(verdicts):  # a paragraph each, the first (the score) in bold
        lines += [f"**{v}**" if i == 0 else v, ""]
    lines += ["```", command, "```", ""]
    lines += [f"- {s}" for s in settings]
    lines += ["", markdown_table(pd.DataFrame(rows)),
              "Score of a category, the board's rule: in the two noise categories a level "
              "passes when more than half of its repeats succeed and the score is the "
              "fraction of levels that pass; elsewhere the fraction of runs that succeed. "
              "Overall: the mean of the six category scores.  `fraction of runs`: the "
              "successes over all runs of the category (overall: their mean), not the "
              "board's figure.  Intervals: Wilson, on the units the score counts.", ""]  # fmt: skip
    return "\n".join(lines)


def plot_scores(table: pd.DataFrame, path: Path, title: str) -> Path:
    """Bar plot of the category scores and the overall score.

    One group per controller when ``table`` has a ``controller`` column.
    """
    t = table if "controller" in table else table.assign(controller="")
    cats = list(dict.fromkeys(t["category"]))
    ctrls = list(dict.fromkeys(t["controller"]))
    fig = _new_figure(7.5, 4.0)
    ax = fig.add_subplot(1, 1, 1)
    width = 0.8 / len(ctrls)
    for j, c in enumerate(ctrls):
        g = t[t["controller"] == c].set_index("category").reindex(cats)
        xs = np.arange(len(cats)) + (j - (len(ctrls) - 1) / 2) * width
        bars = ax.bar(xs, g["score"], width, label=c or None)
        many = len(ctrls) > 2  # side-by-side labels would overlap: stand them upright
        for b, v in zip(bars, g["score"]):
            ax.annotate(f"{v:.2f}", (b.get_x() + b.get_width() / 2, v), ha="center",
                        va="bottom", fontsize=6 if many else 7,
                        rotation=90 if many else 0)  # fmt: skip
    ax.set_xticks(range(len(cats)), [CATEGORY_TITLES.get(c, c) for c in cats], rotation=20)
    ax.set_ylim(0, 1.15 if len(ctrls) > 2 else 1.08)
    ax.set_ylabel("score (the board's rule)")
    ax.set_title(title, fontsize=9)
    ax.grid(True, axis="y", alpha=0.3)
    if len(ctrls) > 1:
        ax.legend(fontsize="small")
    fig.savefig(path, dpi=110)
    return path


def plot_levels(runs: pd.DataFrame, path: Path, title: str) -> Path:
    """Success against the level of each category.

    The model category as a map (parameter x level, the fraction of runs that succeed), the
    noise, response and delay categories as curves, the perturbation runs against the
    largest pulse of their profile.
    """
    cats = list(dict.fromkeys(runs["category"]))
    cols = 3
    rows = int(np.ceil(len(cats) / cols))
    fig = _new_figure(11.0, 3.2 * rows)
    fig.suptitle(title, fontsize=9)
    for i, cat in enumerate(cats):
        ax = fig.add_subplot(rows, cols, i + 1)
        g = runs[runs["category"] == cat]
        if cat == "model":
            grid = g.pivot_table(index="parameter", columns="level_index", values="success",
                                 aggfunc="mean", sort=False)  # fmt: skip
            ax.imshow(grid.to_numpy(dtype=float), aspect="auto", cmap="RdYlGn", vmin=0, vmax=1,
                      interpolation="nearest")  # fmt: skip
            ax.set_yticks(range(len(grid.index)), [str(v) for v in grid.index], fontsize=7)
            ax.set_xlabel("level (low to high end of each range; green = success)", fontsize=8)
        elif cat == "perturbation":
            x = g["largest_pulse"] if "largest_pulse" in g else g["level"]
            ax.plot(x, g["success"].astype(float), "o", ms=4, alpha=0.6)
            ax.set_xlabel("largest pulse of the profile [N m]", fontsize=8)
        else:
            curve = g.groupby("level_index").agg(level=("level", "first"),
                                                 rate=("success", "mean"))  # fmt: skip
            ax.plot(curve["level"], curve["rate"], marker="o", ms=3)
            if g["repeat"].nunique() > 1:  # a level of repeats passes above half (the board's)
                ax.axhline(0.5, color="0.4", ls="--", lw=0.8, label="a level passes above")
                ax.legend(fontsize=7, loc="lower left")
            unit = {"velocity_noise": "sigma [rad/s]", "torque_noise": "sigma [N m]",
                    "torque_response": "k", "delay": "delay [s]"}.get(cat, "level")  # fmt: skip
            ax.set_xlabel(unit, fontsize=8)
        if cat != "model":
            ax.set_ylabel("success (fraction of runs)", fontsize=8)
            ax.set_ylim(-0.05, 1.05)
            ax.grid(True, alpha=0.3)
        ax.set_title(CATEGORY_TITLES.get(cat, cat), fontsize=9)
    fig.savefig(path, dpi=110)
    return path
