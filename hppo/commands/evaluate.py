"""``hppo evaluate``: run a controller on a task under a disturbance, many episodes at once.

config -> objects (:func:`hppo.config.builders.build_evaluation`) ->
episodes (:func:`hppo.evaluation.simulate.simulate`) -> one row per
episode (:func:`hppo.evaluation.metrics.episode_metrics`) -> files
(:mod:`hppo.reports`).  Every layer is usable without Hydra.
"""

from __future__ import annotations

import hashlib
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from hppo.config import builders
from hppo.evaluation.metrics import (
    HOLD_VERTICALITY,
    divergence_warning,
    episode_metrics,
    trajectory_table,
)
from hppo.evaluation.simulate import EvalResult, simulate
from hppo.reports.evaluation import (
    PLOT_FILES,
    evaluation_figures,
    evaluation_markdown,
    summary_lines,
)
from hppo.reports.stats import mean_ci, wilson
from hppo.reports.tables import describe_text, summarize, write_csv, write_text
from hppo.runs import resources, tracking
from hppo.runs.folders import command_line, refuse_overwrite
from hppo.validation import count

OUTPUT_FILES: tuple[str, ...] = ("episodes.csv", "trajectories.csv", "summary.csv", "summary.md")


def _run_id(cfg: DictConfig) -> str:
    """A deterministic id of the resolved config (no timestamp): ``evaluate-<8 hex>``."""
    d = {k: cfg[k] for k in cfg if k not in tracking.NOT_RUN_KEYS}
    text = OmegaConf.to_yaml(OmegaConf.create(d), resolve=True, sort_keys=True)
    return "evaluate-" + hashlib.sha1(text.encode()).hexdigest()[:8]


def _describe(obj: Any) -> str:
    d = getattr(obj, "describe", None)
    return describe_text(d()) if callable(d) else type(obj).__name__


def _settings(plant: Any, spec: Any, controller: Any, disturbance: Any, estimator: Any,
              ctrl: str, run: str, run_dir: Path, episodes: int,
              seed: int) -> list[str]:  # fmt: skip
    """The bullets of ``summary.md``, from the objects that ran."""
    limits = f"|u| ≤ {plant.input_limit:g} {plant.input_unit}"
    if plant.name == "cartpole":
        limits += f", |x| ≤ {float(getattr(plant, 'track_limit', np.nan)):g} m"
    if plant.velocity_limit:
        limits += f", rate limits {list(plant.velocity_limit)} rad/s"
    bar = ""
    if spec.name == "swingup_balance":
        bar = f", success = every angle error < {spec.success_angle:g}° over the last "
        bar += f"{spec.hold_window:g} s"
    return [
        f"run: `{run}` ({run_dir})",
        f"plant: {plant.name}, preset `{plant.preset}`, dt = {plant.dt:g} s, "
        f"{plant.integrator} × {plant.substeps}, limits: {limits}",
        f"plant parameters: {plant.describe()['params']}",
        f"task: {spec.name}, {spec.action} actions, {spec.episode_time:g} s{bar}",
        f"controller: {_describe(controller)}",
        f"disturbance: {_describe(disturbance)}",
        f"estimator: {_describe(estimator)}",
        f"episodes: {episodes}, seeds {seed} … {seed + episodes - 1}",
    ]


def _tables(result: EvalResult, metrics: pd.DataFrame, ids: dict[str, Any],
            seed: int) -> tuple[pd.DataFrame, pd.DataFrame]:  # fmt: skip
    """``episodes.csv`` (ids + metrics) and ``trajectories.csv`` (ids + per-step record)."""
    df = pd.concat([pd.DataFrame(ids), metrics], axis=1)
    traj = trajectory_table(result)
    for j, k in enumerate(("run", "controller", "scenario")):
        traj.insert(j, k, ids[k])
    if not traj.empty:
        traj.insert(list(traj.columns).index("episode") + 1, "seed", seed + traj["episode"])
    return df, traj


def _headline(df: pd.DataFrame, metrics: pd.DataFrame, run_dir: Path, run: str) -> dict[str, Any]:
    """What the task returns: success rate with its Wilson CI, every metric's mean."""
    episodes = len(df)
    n_ok = int(df["success"].sum())
    out: dict[str, Any] = {"run_dir": str(run_dir), "run": run, "episodes": episodes,
                           "success_rate": n_ok / episodes,
                           "success_ci": wilson(n_ok, episodes)}  # fmt: skip
    for c in metrics.columns:
        if c not in ("success", "end_reason"):
            out[c] = mean_ci(metrics[c].to_numpy(dtype=np.float64))[0]
    out["end_reasons"] = {str(a): int(b) for a, b in df["end_reason"].value_counts().items()}
    out["diverged"] = out["end_reasons"].get("diverged", 0)
    return out


def run_evaluate(cfg: DictConfig, run_dir: Path, command: str | None = None) -> dict[str, Any]:
    """The ``hppo evaluate`` task (:func:`evaluate_run`), tracked as ``logger`` says.

    Tracking: :mod:`hppo.runs.tracking`.
    """
    with tracking.tracked("evaluate", cfg, run_dir) as tracker:
        return tracker.finish(evaluate_run(cfg, run_dir, command))


def evaluate_run(cfg: DictConfig, run_dir: Path, command: str | None = None) -> dict[str, Any]:
    """Evaluate: simulate, write CSVs, summary and plots into ``run_dir``.

    Files (never overwritten: fails before simulating if any exists):
    ``episodes.csv`` (one row per episode: ``run, plant, preset, task,
    controller, scenario, seed, episode`` + :func:`episode_metrics`),
    ``trajectories.csv`` (per step of the first ``experiment.trajectories``
    episodes), ``summary.csv`` and ``summary.md`` (mean and 95 % CI, with the
    command line and the settings of what ran) and, if ``plots``,
    ``angles.png``, ``cart.png`` (cart–pole), ``input.png``, ``verticality.png``.

    Returns the headline figures: ``success_rate`` with ``success_ci``, and the
    mean of every metric.
    """
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    run_dir = Path(run_dir)
    plots = bool(cfg.get("plots", True))
    refuse_overwrite(run_dir, (*OUTPUT_FILES, *(PLOT_FILES if plots else ())), "evaluate")
    given = cfg.get("episodes")
    episodes = count("episodes", cfg.experiment.episodes if given is None else given)
    trajectories = count("experiment.trajectories", cfg.experiment.trajectories, 0)
    plant, spec, disturbance, controller, estimator = builders.build_evaluation(cfg)
    resources.require_memory(resources.evaluation_needs(plant, spec, episodes, trajectories))
    seed = int(cfg.seed)
    from tqdm.auto import tqdm

    # one batch: the bar counts its control periods (on a terminal; progress=false: never)
    with tqdm(total=spec.max_steps(plant.dt), desc=f"evaluate {episodes} episodes",
              unit="period", mininterval=0.5, leave=False,
              disable=None if bool(cfg.get("progress", True)) else True) as bar:  # fmt: skip
        result = simulate(plant, spec, disturbance, controller, episodes=episodes,
                          seed=seed, record=trajectories, estimator=estimator,
                          progress=None if bar.disable else bar.update)  # fmt: skip
    metrics = episode_metrics(result, balanced_from="start" if spec.name == "balance" else "auto")
    run, ctrl = _run_id(cfg), builders.controller_label(cfg.controller)
    ids: dict[str, Any] = {"run": run, "plant": plant.name, "preset": str(plant.preset),
                           "task": spec.name, "controller": ctrl, "scenario": disturbance.name,
                           "seed": result.seeds, "episode": np.arange(episodes)}  # fmt: skip
    df, traj = _tables(result, metrics, ids, seed)
    summary = summarize(df)
    run_dir.mkdir(parents=True, exist_ok=True)
    for name, table in (("episodes", df), ("trajectories", traj), ("summary", summary)):
        write_csv(table, run_dir / f"{name}.csv")
    cmd = command if command is not None else command_line()
    title = (f"{plant.name} ({plant.preset}) · {spec.name} · {ctrl} · {disturbance.name}"
             f" · estimator {estimator.name}")  # fmt: skip
    settings = _settings(plant, spec, controller, disturbance, estimator, ctrl, run, run_dir,
                         episodes, seed)  # fmt: skip
    diverged = divergence_warning(df["end_reason"])
    if diverged:
        settings.append(f"**warning**: {diverged}")
    write_text(run_dir / "summary.md", evaluation_markdown(
        title, cmd, settings, summary, "hppo.evaluation.metrics.episode_metrics"))  # fmt: skip
    if plots:
        switch = dict(zip(df["episode"].astype(int), df["switch_time_s"].astype(float)))
        track = float(getattr(plant, "track_limit", np.nan)) if plant.name == "cartpole" else None
        evaluation_figures(run_dir, traj, switch, title=title,
                           input_label=f"{plant.input_name} [{plant.input_unit}]",
                           hold_verticality=HOLD_VERTICALITY, track_limit=track)  # fmt: skip
    print(title)
    print(f"{episodes} episodes, seed {seed}; command: {cmd}")
    print("\n".join(summary_lines(summary)))
    print(f"written to {run_dir}")
    if diverged:
        print(f"hppo evaluate: warning: {diverged}", file=sys.stderr)
    return _headline(df, metrics, run_dir, run)
