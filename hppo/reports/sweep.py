"""A Hydra multirun read back: its jobs, their overrides, and the report on them.

A sweep (``hppo evaluate -m ...`` or ``hppo train -m ...``, any launcher or
sweeper) writes one folder per job, ``<sweep>/<job number>/``, each with
``.hydra/overrides.yaml`` and the job's own results; ``<sweep>/multirun.yaml``
holds the sweep's overrides.  The report reads those files only (with
Hydra's override parser; no config composition, no torch) and writes into
``out_dir`` (``hppo report``: ``<sweep>/report``), refreshed on every call, so
a report on a sweep still running can be redone::

    jobs.csv              one row per job: number, status, reason, overrides
    episodes.csv          evaluate: one row per job x episode (episodes.csv + overrides)
    learning_curves.csv   train: one row per job x training episode (+ overrides)
    train_jobs.csv        train: one row per job (train_summary.json + final returns)
    summary.csv           mean, 95 % CI per metric, grouped by the swept overrides
    <metric>_vs_<key>.png evaluate: the metric against a swept parameter, CI error bars
    learning_curve_<column>.png  train: mean over seeds with a 95 % CI band
    report.md             all of it in Markdown

Failed or missing jobs are listed, not fatal: a job folder without results
(with ``error.txt`` the CLI wrote when it failed, when there is one) and job
numbers absent although ``multirun.yaml`` implies them.  The command line
``hppo report`` is :mod:`hppo.cli.report`; what a job hands its sweeper (the
objective, ``error.txt``) is :mod:`hppo.experiments.objective`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, cast

import numpy as np
import pandas as pd
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override, ValueType
from hydra.errors import HydraException

from hppo.reports.figures import CURVE_WINDOW, plot_learning_curves, plot_metric_vs
from hppo.reports.stats import format_ci
from hppo.reports.tables import summarize
from hppo.reports.tables import summary_markdown as to_markdown

#: written by the CLI into a job folder whose task raised (first line: the message)
JOB_ERROR_FILE = "error.txt"
#: overrides that replicate a run rather than change it: never a grouping key by default
REPLICATE_KEYS: tuple[str, ...] = ("seed",)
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
#: learning-curve columns drawn for train sweeps
CURVE_METRICS: tuple[str, ...] = ("return", "max_verticality")
#: ``<sweep>`` entries that are not jobs
NOT_JOBS = ("report", ".submitit")


# --------------------------------------------------------------------- reading jobs
@dataclasses.dataclass
class Job:
    """One job folder of a sweep (or a job number the sweep should have)."""

    num: int | None
    path: Path | None
    overrides: dict[str, Any]
    kind: str | None = None  #: evaluate | train | None (no results)
    status: str = "ok"  #: ok | failed | incomplete | missing
    reason: str = ""


def _load_yaml(path: Path) -> Any:
    try:
        return yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError):
        return None


#: what a deleted key (``~key``) holds in the tables
DELETED = "(deleted)"
_PARSER = OverridesParser.create()


def _parse(text: str) -> Override | None:
    """One override as Hydra parses it; None if Hydra's grammar refuses it."""
    try:
        return _PARSER.parse_override(text)
    except (HydraException, ValueError):  # OverrideParseException is a HydraException
        return None


def _column_key(o: Override) -> str:
    """The table column of an override: its key without ``+``/``~``, with ``@package``."""
    return o.key_or_group if o.package is None else f"{o.key_or_group}@{o.package}"


def _typed(o: Override) -> Any:
    """An override's value as Hydra types it (``1e-3`` float, ``yes`` text, ``'a,b'`` text).

    Lists and dicts are kept as Hydra writes them back (``[32,32]``), so a
    table cell stays one hashable value to group by.
    """
    if o.is_delete():
        return DELETED
    if o.is_sweep_override():  # not in a job's own overrides; kept as the text
        return o.get_value_string()
    value = o.value()
    if isinstance(value, list | dict):
        return o.get_value_element_as_str()
    return value


def read_overrides(job_dir: Path) -> dict[str, Any]:
    """``key -> value`` of ``<job>/.hydra/overrides.yaml``, values typed as Hydra types them.

    ``+key`` and ``~key`` give the column ``key`` (a deleted key holds
    :data:`DELETED`); an entry Hydra's grammar refuses keeps the text after
    its first ``=``.
    """
    raw = _load_yaml(job_dir / ".hydra" / "overrides.yaml") or []
    out: dict[str, Any] = {}
    for item in raw if isinstance(raw, list) else []:
        o = _parse(str(item))
        if o is None:
            key, _, value = str(item).partition("=")
            out[key.lstrip("+~")] = value
        else:
            out[_column_key(o)] = _typed(o)
    return out


def _job_number(job_dir: Path) -> int | None:
    hy = _load_yaml(job_dir / ".hydra" / "hydra.yaml")
    try:
        return int(hy["hydra"]["job"]["num"])
    except (TypeError, KeyError, ValueError):
        pass
    return int(job_dir.name) if job_dir.name.isdigit() else None


def _job_count(o: Override) -> int | None:
    """How many jobs one override expands to in the basic sweeper (None: not countable).

    A glob needs Hydra's config repository to list the group's options, and
    an interval is a search space, not a list; neither is countable here.
    """
    if not o.is_sweep_override():
        return 1
    if not o.is_discrete_sweep() or o.value_type == ValueType.GLOB_CHOICE_SWEEP:
        return None
    try:
        return sum(1 for _ in o.sweep_iterator())
    except (HydraException, ValueError):  # range with step 0
        return None


def expected_jobs(sweep_dir: Path) -> int | None:
    """Number of jobs ``multirun.yaml`` implies (basic sweeper product, Optuna ``n_trials``).

    The basic sweeper's expansion, as Hydra does it: ``hydra.sweeper.params``
    then the command line's task overrides, the later of the same key (with
    its ``+``/``~`` prefix) winning; the product of the number of values of
    each.  None when it cannot be known (another sweeper without
    ``n_trials``, a glob or interval, an override Hydra's grammar refuses).
    """
    doc = _load_yaml(sweep_dir / "multirun.yaml")
    try:
        hydra = doc["hydra"]
    except (TypeError, KeyError):
        return None
    sweeper = hydra.get("sweeper") or {}
    if "basic_sweeper" not in str(sweeper.get("_target_", "")):
        n = sweeper.get("n_trials")
        return int(n) if isinstance(n, int) else None
    texts = [f"{k}={v}" for k, v in (sweeper.get("params") or {}).items()]
    texts += [str(t) for t in (hydra.get("overrides") or {}).get("task") or []]
    counts: dict[str, int | None] = {}
    for text in texts:
        o = _parse(text)
        if o is None:
            return None
        counts[o.get_key_element()] = _job_count(o)
    total = 1
    for n in counts.values():
        if n is None:
            return None
        total *= n
    return total


def _first_line(path: Path) -> str:
    try:
        return path.read_text().strip().splitlines()[0]
    except (OSError, IndexError):
        return ""


def scan_sweep(sweep_dir: Path) -> list[Job]:
    """Every job folder of ``sweep_dir`` with its status, plus the missing job numbers."""
    jobs: list[Job] = []
    for d in sorted(p for p in sweep_dir.iterdir() if p.is_dir() and p.name not in NOT_JOBS):
        if not ((d / ".hydra").is_dir() or d.name.isdigit()):
            continue
        job = Job(num=_job_number(d), path=d, overrides=read_overrides(d))
        if (d / "episodes.csv").is_file():
            job.kind = "evaluate"
        elif (d / "train_summary.json").is_file():
            job.kind = "train"
        elif (d / "learning_curve.csv").is_file():
            job.kind, job.status = "train", "incomplete"
            job.reason = "learning_curve.csv but no train_summary.json (still running or killed)"
        else:
            job.status = "failed"
            err = _first_line(d / JOB_ERROR_FILE)
            job.reason = err or "no results (the job failed, or has not finished)"
        if job.status == "ok" or job.status == "incomplete":
            err = _first_line(d / JOB_ERROR_FILE)
            if err:
                job.reason = f"{job.reason}; error.txt: {err}" if job.reason else err
        jobs.append(job)
    n = expected_jobs(sweep_dir)
    seen = {j.num for j in jobs if j.num is not None}
    top = max([*seen, -1]) + 1
    for k in range(max(n or 0, top)):
        if k not in seen:
            why = "no job folder" + (f" (multirun.yaml implies {n} jobs)" if n else "")
            jobs.append(Job(num=k, path=None, overrides={}, status="missing", reason=why))
    jobs.sort(key=lambda j: (j.num is None, j.num if j.num is not None else 0, str(j.path)))
    return jobs


def _override_columns(jobs: Sequence[Job], tables: Mapping[Any, pd.DataFrame]) -> dict[str, str]:
    """Override key -> column name.

    The key itself, except where a result column already has that name: when
    that column holds the override's value in every row (``plant=acrobot``
    and the ``plant`` column) the override *is* that column; otherwise
    (``seed=3`` and the per-episode seeds 3, 4, ...) it becomes
    ``override.<key>``.
    """
    keys: list[str] = []
    for j in jobs:
        keys += [k for k in j.overrides if k not in keys]
    taken = {"job"}.union(*(set(t.columns) for t in tables.values()))
    out: dict[str, str] = {}
    for k in keys:
        if k not in taken:
            out[k] = k
            continue
        same = all(
            k in tables[j.num].columns
            and (tables[j.num][k].astype(str) == str(j.overrides.get(k))).all()
            for j in jobs
        )
        out[k] = k if same and k != "job" else f"override.{k}"
    return out


def _attach(df: pd.DataFrame, job: Job, columns: Mapping[str, str]) -> pd.DataFrame:
    df = df.copy()
    df.insert(0, "job", job.num if job.num is not None else -1)
    j = 1
    for key, col in columns.items():
        if col in df.columns:  # the result's own column already holds the value
            continue
        df.insert(j, col, job.overrides.get(key))
        j += 1
    return df


def swept_keys(jobs: Sequence[Job], replicate: Sequence[str] = REPLICATE_KEYS) -> list[str]:
    """Override keys whose value differs between the jobs (``seed`` excluded).

    Failed jobs count too: a sweep whose only other value failed still groups
    by the swept key, so the table says which value the surviving rows have.
    """
    ok = [j for j in jobs if j.path is not None]
    keys: list[str] = []
    for j in ok:
        keys += [k for k in j.overrides if k not in keys]
    out = []
    for k in keys:
        vals = {json.dumps(j.overrides.get(k), sort_keys=True, default=str) for j in ok}
        if len(vals) > 1 and k not in replicate:
            out.append(k)
    return out


# ------------------------------------------------------------------------- tables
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


def _unit(metric: str) -> str:
    if metric.endswith("_per_s"):
        return ""
    for suffix, unit in (("_deg", "deg"), ("_steps", "steps"), ("_s", "s"), ("_rate", "1")):
        if metric.endswith(suffix):
            return unit
    return ""


def _compact(summary: pd.DataFrame, by: Sequence[str], metrics: Sequence[str]) -> str:
    """Markdown: one row per group, one column per metric (mean ± CI half-width)."""
    metrics = [m for m in metrics if m in set(summary["metric"])]
    if not metrics:
        return ""
    head = [*by, *(f"{m} [{_unit(m)}]" if _unit(m) else m for m in metrics), "n"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    keyed = summary.groupby(list(by), sort=False, dropna=False) if by else [((), summary)]
    for key, g in keyed:
        key_t = key if isinstance(key, tuple) else (key,)
        cells = [str(v) for v in key_t]
        n = 0
        for m in metrics:
            r = g[g["metric"] == m]
            if r.empty:
                cells.append("n/a")
                continue
            r0 = r.iloc[0]
            mean, lo, hi = float(r0["mean"]), float(r0["ci_low"]), float(r0["ci_high"])
            if r0["interval"] == "wilson":
                ci = f"[{lo:.2g}, {hi:.2g}]" if np.isfinite(lo) else ""
                cells.append(f"{mean:.3g} {ci}".strip() if np.isfinite(mean) else "n/a")
            else:
                cells.append(format_ci(mean, lo, hi))
            n = max(n, int(r0["n"]))
        lines.append("| " + " | ".join([*cells, str(n)]) + " |")
    return "\n".join(lines) + "\n"


def _write_csv(df: pd.DataFrame, path: Path) -> Path:
    df.to_csv(path, index=False, float_format="%.6g", lineterminator="\n")
    return path


# ------------------------------------------------------------------------- report
def _safe(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", name).strip("_") or "x"


def _flatten(d: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{key}."))
        elif v is None or isinstance(v, bool | int | float | str):
            out[key] = v
    return out


#: train_summary.json keys that are not metrics
_TRAIN_IDS = ("run_dir", "model", "checkpoint", "converge_metric.column", "interrupted",
              "converge_metric.bar", "converge_metric.window")  # fmt: skip


def _train_row(job: Job, window: int) -> tuple[dict[str, Any], pd.DataFrame | None]:
    assert job.path is not None
    row: dict[str, Any] = {}
    summ = job.path / "train_summary.json"
    if summ.is_file():
        try:
            row = _flatten(json.loads(summ.read_text()))
        except (OSError, ValueError) as e:
            job.reason = f"unreadable train_summary.json: {e}"
    row = {k: v for k, v in row.items() if k not in _TRAIN_IDS}
    if "episodes_to_converge" in row:
        etc = row["episodes_to_converge"]
        row["episodes_to_converge"] = math.nan if etc is None else etc
        row["converged"] = float(etc is not None)
    curve = None
    path = job.path / "learning_curve.csv"
    if path.is_file():
        try:
            curve = pd.read_csv(path)
        except (OSError, ValueError, pd.errors.EmptyDataError):
            curve = None
    if curve is not None and not curve.empty:
        for c in CURVE_METRICS:
            if c in curve.columns:
                row[f"final_{c}"] = float(curve[c].astype(float).tail(window).mean())
    return row, curve


def build_report(sweep_dir: Path, out_dir: Path, *, by: Sequence[str] | None = None,
                 metrics: Sequence[str] | None = None,
                 window: int = CURVE_WINDOW) -> dict[str, Any]:  # fmt: skip
    """Read every job of ``sweep_dir`` and write the report files into ``out_dir``.

    Returns ``{"jobs": [...Job], "read": n, "problems": [...Job], "files": [...Path]}``.
    """
    jobs = scan_sweep(sweep_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    files: list[Path] = []
    by = list(by) if by is not None else swept_keys(jobs)
    ev_frames, tr_rows, curves = [], [], []
    ev_jobs = [j for j in jobs if j.kind == "evaluate"]
    tr_jobs = [j for j in jobs if j.kind == "train"]
    ev_cols: dict[str, str] = {}
    tr_cols: dict[str, str] = {}
    if ev_jobs:
        tables: dict[Any, pd.DataFrame] = {}
        for j in ev_jobs:
            assert j.path is not None
            try:
                tables[j.num] = pd.read_csv(j.path / "episodes.csv")
            except (OSError, ValueError, pd.errors.EmptyDataError) as e:
                j.kind, j.status, j.reason = None, "failed", f"unreadable episodes.csv: {e}"
        ev_jobs = [j for j in ev_jobs if j.kind == "evaluate"]
        ev_cols = _override_columns(ev_jobs, tables)
        ev_frames = [_attach(tables[j.num], j, ev_cols) for j in ev_jobs]
    if tr_jobs:
        for j in tr_jobs:
            row, curve = _train_row(j, window)
            tr_rows.append((j, row))
            if curve is not None:
                curves.append((j, curve))
        frames = {j.num: pd.DataFrame([r]) for j, r in tr_rows}
        for j, c in curves:
            frames[j.num] = pd.concat([frames[j.num], c], axis=1)
        tr_cols = _override_columns(tr_jobs, frames)
    columns = {**tr_cols, **ev_cols}
    by_cols = [columns.get(k, k) for k in by]
    problems = [j for j in jobs if j.status != "ok"]

    jobs_df = pd.DataFrame(
        [{"job": j.num, "status": j.status, "kind": j.kind or "", "reason": j.reason,
          "folder": str(j.path) if j.path else "",
          **{columns.get(k, k): v for k, v in j.overrides.items()}} for j in jobs]
    )  # fmt: skip
    files.append(_write_csv(jobs_df, out_dir / "jobs.csv"))
    summaries: list[tuple[str, pd.DataFrame, list[str]]] = []
    plots: list[Path] = []

    if ev_frames:
        episodes = pd.concat(ev_frames, ignore_index=True)
        files.append(_write_csv(episodes, out_dir / "episodes.csv"))
        skip = {"job", *columns.values()}
        mcols = [c for c in episodes.columns if c not in skip or c in ("success",)]
        summary = _grouped_summary(episodes, by_cols, mcols)
        summaries.append(("evaluate", summary, list(HEADLINE_METRICS)))
        wanted = list(metrics) if metrics else list(HEADLINE_METRICS)
        for x in by_cols:
            others = [b for b in by_cols if b != x]
            for m in wanted:
                p = plot_metric_vs(summary, m, x, others, out_dir / f"{_safe(m)}_vs_{_safe(x)}.png")
                if p is not None:
                    plots.append(p)
    if tr_rows:
        train_df = pd.DataFrame(
            [{"job": j.num, **{c: j.overrides.get(k) for k, c in tr_cols.items() if c not in r},
              **r} for j, r in tr_rows]
        )  # fmt: skip
        files.append(_write_csv(train_df, out_dir / "train_jobs.csv"))
        skip = {"job", *columns.values()}
        mcols = [c for c in train_df.columns if c not in skip]
        summary = _grouped_summary(train_df, by_cols, mcols)
        summaries.append(("train", summary, ["episodes_to_converge", "converged",
                                             "final_return", "final_max_verticality",
                                             "last_eval.eval/mean_return",
                                             "last_eval.eval/success_rate"]))  # fmt: skip
        if curves:
            curve_df = pd.concat([_attach(c, j, tr_cols) for j, c in curves], ignore_index=True)
            files.append(_write_csv(curve_df, out_dir / "learning_curves.csv"))
            for col in metrics or CURVE_METRICS:
                p = plot_learning_curves(
                    curve_df, col, by_cols, out_dir / f"learning_curve_{_safe(col)}.png", window
                )
                if p is not None:
                    plots.append(p)
    if summaries:
        summary_all = pd.concat([s.assign(kind=k) for k, s, _ in summaries], ignore_index=True)
        files.append(_write_csv(summary_all, out_dir / "summary.csv"))
    files += plots
    md = _markdown(sweep_dir, jobs, problems, by_cols, summaries, plots, window)
    (out_dir / "report.md").write_text(md)
    files.append(out_dir / "report.md")
    n_read = sum(1 for j in jobs if j.kind is not None)
    return {"jobs": jobs, "read": n_read, "problems": problems, "files": files, "by": by_cols}


def _command(jobs: Sequence[Job]) -> str:
    for j in jobs:
        if j.path is not None and (j.path / "command.txt").is_file():
            return _first_line(j.path / "command.txt")
    return ""


def _markdown(sweep_dir: Path, jobs: Sequence[Job], problems: Sequence[Job], by: Sequence[str],
              summaries: Sequence[tuple[str, pd.DataFrame, list[str]]], plots: Sequence[Path],
              window: int) -> str:  # fmt: skip
    n_ok = sum(1 for j in jobs if j.status == "ok")
    lines = [f"# Sweep report: {sweep_dir}", ""]
    cmd = _command(jobs)
    if cmd:
        lines += [f"Command: `{cmd}`", ""]
    lines += [
        f"- jobs: {len(jobs)} ({n_ok} ok, {len(problems)} failed, incomplete or missing)",
        f"- grouped by: {', '.join(f'`{b}`' for b in by) or '(nothing swept)'}",
        "- every number: mean ± half-width of the 95 % CI (Student t over episodes and "
        "seeds; success rate: Wilson)",
        "",
    ]
    if problems:
        lines += ["## Failed or missing jobs", "", "| job | status | reason | overrides |",
                  "|---|---|---|---|"]  # fmt: skip
        for j in problems:
            ov = " ".join(f"{k}={v}" for k, v in j.overrides.items())
            lines.append(f"| {j.num} | {j.status} | {j.reason} | `{ov}` |")
        lines.append("")
    for kind, summary, headline in summaries:
        what = "evaluation episodes" if kind == "evaluate" else "training runs (one per job)"
        lines += [f"## Summary over {what}", "", _compact(summary, by, headline)]
        units = {m: _unit(m) for m in summary["metric"].unique()}
        lines += ["<details><summary>every metric</summary>", "", to_markdown(summary, units),
                  "</details>", ""]  # fmt: skip
    if plots:
        lines += ["## Figures", ""]
        if any(p.name.startswith("learning_curve") for p in plots):
            lines += [f"Learning curves: each seed's curve smoothed over {window} episodes, "
                      "then mean and 95 % CI over seeds.", ""]  # fmt: skip
        lines += [f"![{p.stem}]({p.name})" for p in plots] + [""]
    lines += ["## Jobs", "", "| job | status | folder |", "|---|---|---|"]
    for j in jobs:
        lines.append(f"| {j.num} | {j.status} | {j.path.name if j.path else ''} |")
    return "\n".join(lines) + "\n"
