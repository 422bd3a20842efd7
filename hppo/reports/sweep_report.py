"""``report.md``, tables and plots of a sweep: what ``hppo report`` writes.

:func:`build_report` reads a sweep with :mod:`hppo.reports.sweep` and writes
into ``out_dir``, refreshed on every call (a report on a sweep still running
can be redone)::

    jobs.csv              one row per job: number, status, reason, overrides
    episodes.csv          evaluate: one row per job x episode (episodes.csv + overrides)
    robustness_scores.csv robustness: one row per job x category (scores.csv + overrides);
                          robustness_scores.png their bars, one group per job
    robustness_paired.csv robustness: each job x category minus the best job, unit by unit
                          (their units.csv), with the paired difference's standard error
    learning_curves.csv   train: one row per job x training episode (+ overrides)
    eval_curves.csv       train: one row per job x evaluation during training (+ overrides)
    train_jobs.csv        train: one row per job (train_summary.json + final returns)
    summary.csv           mean, 95 % CI per metric, grouped by the swept overrides
    <metric>_vs_<key>.png evaluate: the metric against a swept parameter, CI error bars
    learning_curve_<column>.png  train: against environment steps, mean over seeds with a
                          95 % CI band where >= 3 seeds cover a point (else each seed);
                          ``eval_success``: the deterministic evaluations' success rate
    report.md             all of it in Markdown (:mod:`hppo.reports.sweep_markdown`)
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd

from hppo.reports import CURVE_WINDOW
from hppo.reports.curves import CurvePanel, plot_learning_curves
from hppo.reports.figures import plot_metric_vs
from hppo.reports.sweep import (
    CURVE_METRICS,
    Job,
    _attach,
    read_evaluate_jobs,
    read_train_jobs,
    scan_sweep,
    sweep_command,
    swept_keys,
)
from hppo.reports.sweep_markdown import Section, sweep_markdown
from hppo.reports.tables import markdown_table, summarize, unit_of, write_csv, write_text

#: the metrics plotted against swept parameters when present (evaluate sweeps)
HEADLINE_METRICS: tuple[str, ...] = (
    "success_rate",
    "rms_angle_error_deg",
    "verticality_score",
    "longest_hold_s",
    "swingup_time_s",
    "recovery_time_s",
    "mean_abs_u",
    "tv_u_per_s",
)
#: the metrics of a train sweep's compact summary when present
TRAIN_HEADLINE: tuple[str, ...] = (
    "episodes_to_converge",
    "converged",
    "paper_episodes_to_converge",
    "paper_converged",
    "final_return",
    "final_success",
    "final_max_verticality",
    "last_eval.eval/mean_return",
    "last_eval.eval/success_rate",
)


def _grouped_summary(df: pd.DataFrame, by: Sequence[str], metrics: Sequence[str]) -> pd.DataFrame:
    """tables.summarize over ``metrics`` per group of ``by`` (numeric keys sort numerically)."""
    by = list(by)
    cols = [c for c in metrics if c in df.columns]
    frames = []
    groups = df.groupby(by, sort=False, dropna=False) if by else [((), df)]
    for key, g in sorted(groups, key=lambda kg: _natural(kg[0])):
        key_t = key if isinstance(key, tuple) else (key,)
        s = summarize(g[cols])
        for j, (b, v) in enumerate(zip(by, key_t)):
            s.insert(j, str(b), cast(Any, v))
        frames.append(s)
    if not frames:
        return summarize(df[cols])
    return pd.concat(frames, ignore_index=True)


def _natural(key: Any) -> tuple[Any, ...]:
    """Sort key: numbers by value, texts with numbers naturally (``[32,32]`` < ``[128,128]``)."""
    key_t = key if isinstance(key, tuple) else (key,)
    out: list[Any] = []
    for v in key_t:
        if isinstance(v, bool | int | float | np.number) and not pd.isna(v):
            out.append((0, float(v), ""))
        else:
            parts = re.split(r"(\d+(?:\.\d+)?)", str(v))
            out.append((1, 0.0, tuple((0, float(p), "") if i % 2 else (1, 0.0, p)
                                      for i, p in enumerate(parts))))  # fmt: skip
    return tuple(out)


def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "x"


def _metric_columns(df: pd.DataFrame, columns: Mapping[str, str]) -> list[str]:
    skip = {"job", *columns.values()}
    return [c for c in df.columns if c not in skip or c == "success"]


#: the unit of each plant's input (``input_unit`` of :data:`hppo.plants.PLANTS`: the reports
#: import no plant; ``tests/reports/test_sweep.py`` checks the two agree)
INPUT_UNITS: dict[str, str] = {"cartpole": "N", "acrobot": "N m", "pendubot": "N m"}
#: what :data:`~hppo.reports.tables.UNITS` says of an input of either plant
_EITHER = "N or N m"


def plant_unit(metric: str, plants: Sequence[str]) -> str:
    """``metric``'s unit for the plants that ran: ``N`` (cart-pole) or ``N m`` (acrobot).

    :func:`~hppo.reports.tables.unit_of` with its ``N or N m`` made the one plant's unit;
    a sweep over both plants keeps ``N or N m`` (one axis for both).

    >>> plant_unit("mean_abs_u", ["acrobot"]), plant_unit("tv_u_per_s", ["cartpole"])
    ('N m', 'N/s')
    """
    unit = unit_of(metric)
    units = {INPUT_UNITS.get(str(p)) for p in plants}
    if _EITHER not in unit or len(units) != 1 or None in units:
        return unit
    (one,) = units
    grouped = str(one) if " " not in str(one) else f"({one})"  # N/s, (N m)/s
    return unit.replace(f"({_EITHER})", grouped).replace(_EITHER, str(one))


def _evaluate_plots(summary: pd.DataFrame, by: Sequence[str], metrics: Sequence[str],
                    out_dir: Path, plants: Sequence[str]) -> list[Path]:  # fmt: skip
    plots = []
    for x in by:
        others = [b for b in by if b != x]
        for m in metrics:
            p = plot_metric_vs(summary, m, x, others, out_dir / f"{_safe(m)}_vs_{_safe(x)}.png",
                               unit=plant_unit(m, plants))  # fmt: skip
            if p is not None:
                plots.append(p)
    return plots


def _curve_plots(curves: pd.DataFrame, by: Sequence[str], metrics: Sequence[str],
                 out_dir: Path, window: int) -> list[Path]:  # fmt: skip
    plots = []
    for col in metrics:
        path = out_dir / f"learning_curve_{_safe(col)}.png"
        p = plot_learning_curves(curves, col, by, path, window)
        if p is not None:
            plots.append(p)
    return plots


def _eval_curves(jobs: Sequence[Job], columns: Mapping[str, str]) -> pd.DataFrame | None:
    """Each train job's evaluations during training (``train_summary.json``), with overrides.

    One row per job x evaluation: ``env_steps`` and ``eval_success`` (its
    ``eval/success_rate``); None when no job has any.
    """
    frames = []
    for j in jobs:
        summ = None if j.path is None else j.path / "train_summary.json"
        try:
            evs = json.loads(summ.read_text()).get("evaluations") if summ else None
        except (OSError, ValueError):
            evs = None
        rows = [(float(e["env_steps"]), float(e["eval/success_rate"])) for e in evs or ()
                if "env_steps" in e and "eval/success_rate" in e]  # fmt: skip
        if rows:
            df = pd.DataFrame(rows, columns=["env_steps", "eval_success"])
            frames.append(_attach(df, j, columns))
    return pd.concat(frames, ignore_index=True) if frames else None


def _eval_plot(evals: pd.DataFrame, by: Sequence[str], out_dir: Path) -> Path | None:
    panel = CurvePanel("eval_success", "evaluation success rate\n(deterministic, fresh starts)",
                       ylim=(-0.03, 1.03), window=1)  # fmt: skip
    return plot_learning_curves(evals, [panel], by, out_dir / "learning_curve_eval_success.png",
                                1, x="env_steps")  # fmt: skip


def build_report(sweep_dir: Path, out_dir: Path, *, by: Sequence[str] | None = None,
                 metrics: Sequence[str] | None = None,
                 window: int = CURVE_WINDOW) -> dict[str, Any]:  # fmt: skip
    """Read every job of ``sweep_dir`` and write the report files into ``out_dir``.

    Parameters
    ----------
    sweep_dir, out_dir : Path
        The sweep folder and where the report goes (refreshed on every call).
    by : sequence of str, optional
        Override keys to group by; default :func:`swept_keys`.
    metrics : sequence of str, optional
        What to plot; default :data:`HEADLINE_METRICS` / :data:`CURVE_METRICS`.
    window : int
        Episodes of the learning curves' rolling mean.

    Returns
    -------
    dict
        ``jobs`` (every :class:`Job`), ``read`` (how many could be read),
        ``problems`` (the jobs not ``ok``), ``files`` (written) and ``by``
        (the grouping columns).
    """
    jobs = scan_sweep(sweep_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    given = by is not None
    by = list(by) if by is not None else swept_keys(jobs)
    ev_frames, ev_cols = read_evaluate_jobs([j for j in jobs if j.kind == "evaluate"])
    rb_frames, rb_cols = read_evaluate_jobs([j for j in jobs if j.kind == "robustness"],
                                            "scores.csv", "robustness")  # fmt: skip
    tr_jobs = [j for j in jobs if j.kind == "train"]
    train, curves, tr_cols = read_train_jobs(tr_jobs, window) if tr_jobs else (None, None, {})
    columns = {**rb_cols, **tr_cols, **ev_cols}
    by_cols = [columns.get(k, k) for k in by]
    frames = [f for f in (*ev_frames, *rb_frames, train) if f is not None]
    absent = [c for c in by_cols if frames and not any(c in f.columns for f in frames)]
    if absent and given:
        raise ValueError(f"--by {', '.join(absent)}: no such column in the jobs' results; "
                         "use an override key of the sweep (see jobs.csv)")  # fmt: skip
    tables: dict[str, pd.DataFrame] = {"jobs.csv": _jobs_table(jobs, columns)}
    sections: list[Section] = []
    plots: list[Path] = []
    if ev_frames:
        episodes = tables["episodes.csv"] = pd.concat(ev_frames, ignore_index=True)
        summary = _grouped_summary(episodes, _present(by_cols, episodes),
                                   _metric_columns(episodes, columns))  # fmt: skip
        sections.append(Section("evaluate", summary, HEADLINE_METRICS))
        plants = sorted(set(episodes["plant"].astype(str))) if "plant" in episodes else []
        plots += _evaluate_plots(summary, _present(by_cols, episodes),
                                 metrics or HEADLINE_METRICS, out_dir, plants)  # fmt: skip
    if train is not None:
        tables["train_jobs.csv"] = train
        summary = _grouped_summary(train, _present(by_cols, train),
                                   _metric_columns(train, columns))  # fmt: skip
        sections.append(Section("train", summary, TRAIN_HEADLINE))
    if curves is not None:
        tables["learning_curves.csv"] = curves
        plots += _curve_plots(curves, _present(by_cols, curves), metrics or CURVE_METRICS,
                              out_dir, window)  # fmt: skip
    evals = _eval_curves(tr_jobs, tr_cols) if tr_jobs else None
    if evals is not None:
        tables["eval_curves.csv"] = evals
        png = _eval_plot(evals, _present(by_cols, evals), out_dir)
        plots += [png] if png is not None else []
    extra, figures = "", []
    if rb_frames:
        scores = tables["robustness_scores.csv"] = pd.concat(rb_frames, ignore_index=True)
        paired = _paired_to_best(scores, [j for j in jobs if j.kind == "robustness"])
        if paired is not None:
            tables["robustness_paired.csv"] = paired
        extra, png = _robustness_section(scores, _present(by_cols, scores), out_dir, paired)
        figures.append(png)  # linked from its own section, not again under Figures
    if sections:
        tables["summary.csv"] = pd.concat([s.summary.assign(kind=s.kind) for s in sections],
                                          ignore_index=True)  # fmt: skip
    files = [write_csv(t, out_dir / name, overwrite=True) for name, t in tables.items()]
    md = sweep_markdown(sweep_dir, jobs, by_cols, sections, plots, window=window,
                        command=sweep_command(jobs))  # fmt: skip
    files += [*plots, *figures, write_text(out_dir / "report.md", md + extra, overwrite=True)]
    return {
        "jobs": jobs,
        "read": sum(1 for j in jobs if j.kind is not None),
        "problems": [j for j in jobs if j.status != "ok"],
        "files": files,
        "by": by_cols,
    }


#: the paired comparison's column in the sweep report's robustness table
PAIRED_COLUMN = "overall - best (paired SE)"


def _paired_to_best(scores: pd.DataFrame, jobs: Sequence[Job]) -> pd.DataFrame | None:
    """``robustness_paired.csv``: every job's scores minus the best job's, unit by unit.

    The best job: the highest overall score.  Per job and category the paired difference and
    its standard error (:func:`hppo.reports.robustness.paired_difference`, on the jobs'
    ``units.csv``); NaN for a job whose units differ from the best's (another protocol,
    split or seed).  None with fewer than two jobs or without the best's ``units.csv``
    (runs older than it).
    """
    from hppo.reports.robustness import paired_difference

    overall = scores[scores["category"] == "overall"].set_index("job")["score"]
    paths = {j.num: j.path / "units.csv" for j in jobs if j.path is not None}
    best = int(cast(int, overall.idxmax())) if len(overall) else -1
    if len(overall) < 2 or best not in paths or not paths[best].is_file():
        return None
    base = pd.read_csv(paths[best])
    rows = []
    for job in overall.index:
        path = paths.get(job)
        diff = paired_difference(base, pd.read_csv(path)) if path and path.is_file() else None
        for r in diff.to_dict("records") if diff is not None else [{"category": "overall"}]:
            rows.append({"job": int(job), "best_job": best, "category": r["category"],
                         "difference": r.get("difference", np.nan),
                         "se": r.get("se", np.nan)})  # fmt: skip
    return pd.DataFrame(rows)


def _robustness_section(scores: pd.DataFrame, by: Sequence[str], out_dir: Path,
                        paired: pd.DataFrame | None = None) -> tuple[str, Path]:  # fmt: skip
    """Markdown of the robustness jobs (a row per job, a column per category) and their bars.

    With ``paired`` (:func:`_paired_to_best`), a last column: each job's overall minus the
    best job's, with the paired standard error.
    """
    from hppo.reports.robustness import CATEGORY_TITLES, plot_scores

    keys = [k for k in by if k != "controller"]
    label = scores["controller"].astype(str)
    for k in keys:
        label = label + f", {k}=" + scores[k].astype(str)

    def clash(lab: pd.Series) -> bool:
        return bool((lab + "|" + scores["category"].astype(str)).duplicated().any())

    if clash(label):
        # jobs the swept keys do not tell apart (a sweep over seed): one row each, by its seed
        # when that tells them apart, else by its job number
        by_job = label + ", job " + scores["job"].astype(str)
        by_seed = label + ", seed=" + scores["seed"].astype(str) if "seed" in scores else by_job
        label = by_job if clash(by_seed) else by_seed
    scores = scores.assign(controller=label)
    wide = scores.pivot_table(index="controller", columns="category", values="score",
                              sort=False).reset_index()  # fmt: skip
    cats = [c for c in dict.fromkeys(scores["category"]) if c in wide.columns]
    wide = wide[["controller", *cats]].rename(columns=CATEGORY_TITLES).round(3)
    note = ""
    if paired is not None:
        job_of = scores.drop_duplicates("controller").set_index("controller")["job"]
        p = paired[paired["category"] == "overall"].set_index("job")
        wide[PAIRED_COLUMN] = [_paired_cell(p.loc[job_of[c]]) if job_of[c] in p.index else ""
                               for c in wide["controller"]]  # fmt: skip
        note = (f" The last column: each job's overall minus the best job's (job "
                f"{int(paired['best_job'].iloc[0])}), counted unit by unit on the same levels "
                "and seeds, with the standard error of that paired difference "
                "(`robustness_paired.csv` per category); a gap within about two of them is "
                "not a difference these runs can tell.")  # fmt: skip
    png = plot_scores(scores, out_dir / "robustness_scores.png",
                      "Robustness (RealAIGym protocol, hppo's re-implementation)")  # fmt: skip
    text = ["", "## Robustness scores", "",
            markdown_table(wide),
            _robustness_rule(scores) + note, "",
            f"![{png.stem}]({png.name})", ""]  # fmt: skip
    return "\n".join(text), png


def _paired_cell(r: pd.Series) -> str:
    """``-0.011 (0.007)``; ``best`` for the best job; ``other units`` when not paired."""
    if int(r.name) == int(r["best_job"]):  # type: ignore[call-overload]
        return "best"
    if not np.isfinite(r["difference"]):
        return "other units"
    return f"{r['difference']:+.3f} ({r['se']:.3f})"


def _robustness_rule(scores: pd.DataFrame) -> str:
    """How the jobs' scores were counted: the board's rule, or (older runs) runs alone."""
    if "units" in scores:
        rule = ("Each category scored by the board's rule (a noise level passes when more than "
                "half of its repeats succeed; elsewhere the fraction of runs); overall: their "
                "mean.")  # fmt: skip
    else:
        rule = "Fraction of successful runs per category; overall: their mean."
    if "board_comparable" in scores:
        ok = scores.groupby("controller", sort=False)["board_comparable"].all()
        other = [str(c) for c, v in ok.items() if not bool(v)]
        if other:
            rule += f" Not the board's figure: {', '.join(other)} (see each job's scores.md)."
    return rule


def _present(by: Sequence[str], df: pd.DataFrame) -> list[str]:
    """The grouping columns ``df`` has (a key one kind of job records and the other not)."""
    return [c for c in by if c in df.columns]


def _jobs_table(jobs: Sequence[Job], columns: Mapping[str, str]) -> pd.DataFrame:
    """``jobs.csv``: number, status, kind, reason, folder and overrides of every job."""
    return pd.DataFrame(
        [{"job": j.num, "status": j.status, "kind": j.kind or "", "reason": j.reason,
          "folder": str(j.path) if j.path else "",
          **{columns.get(k, k): v for k, v in j.overrides.items()}} for j in jobs]
    )  # fmt: skip
