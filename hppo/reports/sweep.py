"""A Hydra multirun read back: its jobs, their status, overrides and results.

A sweep (``hppo evaluate -m ...`` or ``hppo train -m ...``, any launcher or
sweeper) writes one folder per job, ``<sweep>/<job number>/``, each with
``.hydra/overrides.yaml`` and the job's own results; ``<sweep>/multirun.yaml``
holds the sweep's overrides.  This module reads those files only (overrides
with Hydra's own override parser; no config composition, no torch):
:func:`scan_sweep` lists the jobs with their status, :func:`read_overrides`
and :func:`expected_jobs` read the overrides, :func:`read_evaluate_jobs` and
:func:`read_train_jobs` the results with the overrides as columns.

Failed or missing jobs are listed, not fatal: a job folder without results
(with :data:`JOB_ERROR_FILE` the CLI wrote when it failed, when there is one)
and job numbers absent although ``multirun.yaml`` implies them.  The report
is :mod:`hppo.reports.sweep_report`, the command line :mod:`hppo.cli.report`,
what a job hands its sweeper :mod:`hppo.runs.objective`.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import pandas as pd
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.core.override_parser.types import Override, ValueType
from hydra.errors import HydraException

#: written by the CLI into a job folder whose task raised (first line: the message)
JOB_ERROR_FILE = "error.txt"
#: overrides that replicate a run rather than change it: never a grouping key by default
REPLICATE_KEYS: tuple[str, ...] = ("seed",)
#: learning-curve columns drawn for train sweeps
CURVE_METRICS: tuple[str, ...] = ("return", "success", "max_verticality")
#: ``<sweep>`` entries that are not jobs
NOT_JOBS = ("report", ".submitit")


# --------------------------------------------------------------------- reading jobs
@dataclasses.dataclass
class Job:
    """One job folder of a sweep (or a job number the sweep should have)."""

    num: int | None
    path: Path | None
    overrides: dict[str, Any]
    kind: str | None = None  #: evaluate | train | robustness | None (no results)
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
        elif (d / "scores.csv").is_file() and (d / "runs.csv").is_file():
            job.kind = "robustness"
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


# ------------------------------------------------------------------ reading results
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
_TRAIN_IDS = ("run_dir", "model", "checkpoint", "interrupted",
              *(f"{r}.{k}" for r in ("converge_metric", "paper_converge_metric")
                for k in ("column", "bar", "window", "op")),
              "paper_converge_metric")  # fmt: skip
#: (episodes to converge, its flag) of the toolkit's rule and of the paper's
_CONVERGENCE = (("episodes_to_converge", "converged"),
                ("paper_episodes_to_converge", "paper_converged"))  # fmt: skip


def _train_row(job: Job, window: int) -> tuple[dict[str, Any], pd.DataFrame | None]:
    assert job.path is not None
    flat: dict[str, Any] = {}
    summ = job.path / "train_summary.json"
    if summ.is_file():
        try:
            flat = _flatten(json.loads(summ.read_text()))
        except (OSError, ValueError) as e:
            job.reason = f"unreadable train_summary.json: {e}"
    row = {k: v for k, v in flat.items() if k not in _TRAIN_IDS}
    for key, flag in _CONVERGENCE:
        if key in row:
            etc = row[key]
            row[key] = math.nan if etc is None else etc
            row[flag] = float(etc is not None)
    if flat.get("paper_converge_metric", "") is None:  # the paper's rule: swing-up tasks only
        row["paper_converged"] = math.nan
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


def read_evaluate_jobs(
    jobs: Sequence[Job], table: str = "episodes.csv", kind: str = "evaluate"
) -> tuple[list[pd.DataFrame], dict[str, str]]:
    """Each evaluate job's ``episodes.csv`` with its overrides as columns.

    Or the ``table`` of the jobs of ``kind`` (a robustness job's ``scores.csv``).

    Returns
    -------
    frames : list of DataFrame
        One per readable job: ``job``, the override columns, the episodes.
    columns : dict
        Override key -> column name (``override.<key>`` where a result
        column has the key's name but other values).  A job whose table
        cannot be read is marked failed, with the reason.
    """
    tables: dict[Any, pd.DataFrame] = {}
    for j in jobs:
        assert j.path is not None
        try:
            tables[j.num] = pd.read_csv(j.path / table)
        except (OSError, ValueError, pd.errors.EmptyDataError) as e:
            j.kind, j.status, j.reason = None, "failed", f"unreadable {table}: {e}"
    ok = [j for j in jobs if j.kind == kind]
    columns = _override_columns(ok, tables)
    return [_attach(tables[j.num], j, columns) for j in ok], columns


def read_train_jobs(
    jobs: Sequence[Job], window: int
) -> tuple[pd.DataFrame, pd.DataFrame | None, dict[str, str]]:
    """Train jobs: ``train_summary.json`` and ``learning_curve.csv`` with the overrides.

    Returns
    -------
    table : DataFrame
        One row per job: ``job``, overrides, the flattened summary, and
        ``final_<column>`` (the curve's mean over its last ``window`` episodes).
    curves : DataFrame or None
        One row per job x training episode (+ ``job`` and overrides); None
        when no job has a curve.
    columns : dict
        Override key -> column name, as :func:`read_evaluate_jobs`.
    """
    rows = [(j, *_train_row(j, window)) for j in jobs]
    frames = {j.num: pd.DataFrame([r]) for j, r, _ in rows}
    for j, _, c in rows:
        if c is not None:
            frames[j.num] = pd.concat([frames[j.num], c], axis=1)
    cols = _override_columns(jobs, frames)
    table = pd.DataFrame(
        [{"job": j.num, **{c: j.overrides.get(k) for k, c in cols.items() if c not in r}, **r}
         for j, r, _ in rows]
    )  # fmt: skip
    curves = [_attach(c, j, cols) for j, _, c in rows if c is not None]
    return table, (pd.concat(curves, ignore_index=True) if curves else None), cols


def sweep_command(jobs: Sequence[Job]) -> str:
    """The command that ran the sweep (a job's ``command.txt``), or ``""``."""
    for j in jobs:
        if j.path is not None and (j.path / "command.txt").is_file():
            return _first_line(j.path / "command.txt")
    return ""
