"""What ``hppo train`` reports when it ends.

``train_summary.json``'s record (the stop rule, the evaluations, convergence) and the lines
it prints.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig
from stable_baselines3 import PPO

from hppo.commands.train_envs import EnvFactory, setting
from hppo.evaluation.convergence import convergence_line, convergence_summary
from hppo.rl.checkpoints import checkpoint_dir
from hppo.rl.model_format import MODEL_FILE, is_model_folder
from hppo.rl.stopping import STOP_METRIC
from hppo.rl.train_callbacks import TrainCallbacks
from hppo.rl.train_evaluation import EvalCallback

log = logging.getLogger(__name__)


def summary(run_dir: Path, model: PPO, factory: EnvFactory, steps_done: int, wall: float,
             cbs: TrainCallbacks, last_eval: dict[str, float],
             interrupted: str | None) -> dict[str, Any]:  # fmt: skip
    """What ``train_summary.json`` holds (see :func:`run_train`)."""
    plant, spec = factory.plant, factory.spec
    max_steps = spec.max_steps(plant.dt)
    curve = run_dir / "learning_curve.csv"
    df = pd.read_csv(curve) if curve.is_file() else None
    n_episodes = 0 if df is None else len(df)
    ck = checkpoint_dir(run_dir / "checkpoints", model.num_timesteps)
    best = run_dir / "best"
    evaluations = [] if cbs.evaluation is None else cbs.evaluation.history
    return {
        "run_dir": str(run_dir), "model": str(run_dir / MODEL_FILE),
        "num_timesteps": int(model.num_timesteps), "episodes": n_episodes,
        **convergence_summary(df, plant.name, spec.name, max_steps, evaluations, cbs.stopped),
        "wall_time": wall,
        "steps_per_second": steps_done / wall if wall > 0 and steps_done else math.nan,
        "last_eval": last_eval, "stopped_early": cbs.stopped,
        "evaluations": evaluations,
        "interrupted": interrupted is not None, "interrupted_by": interrupted,
        "checkpoint": str(ck) if interrupted and is_model_folder(ck) else None,
        "best_eval": {} if cbs.evaluation is None else cbs.evaluation.best_eval,
        "stop_rule": _stop_rule(factory.cfg),
        "stop_refuted": _refuted(cbs),
        "stop_score": _stop_score(cbs, factory.cfg),
        "eval_episodes": None if cbs.evaluation is None else _eval_episodes(cbs.evaluation),
        "best": str(best) if is_model_folder(best) else None,  # a path that is there
    }  # fmt: skip


def learning_curve_figure(
    run_dir: Path, factory: EnvFactory, evaluations: list[dict[str, Any]] | None = None
) -> Path | None:
    """``learning_curve.png``: the run's evaluations, return, success and verticality.

    Against environment steps: the deterministic evaluations' success rate (``evaluations``,
    when there are any), then the training episodes' return, success and verticality, each
    a rolling mean over :data:`~hppo.reports.CURVE_WINDOW` episodes (one run: no
    interval); None when no episode ended.
    """
    from hppo.reports import CURVE_WINDOW
    from hppo.reports.curves import CurvePanel, plot_learning_curves

    curve = run_dir / "learning_curve.csv"
    df = pd.read_csv(curve) if curve.is_file() else None
    if df is None or df.empty:
        return None
    w = CURVE_WINDOW
    rolling = f"(rolling mean, {w} episodes)"
    panels = [CurvePanel("return", f"return\n{rolling}"),
              CurvePanel("success", f"success rate\n{rolling}", ylim=(-0.02, 1.02)),
              CurvePanel("max_verticality", f"max verticality\n{rolling}")]  # fmt: skip
    evs = pd.DataFrame([{"env_steps": e["env_steps"], "eval_success": e["eval/success_rate"]}
                        for e in evaluations or () if "eval/success_rate" in e])  # fmt: skip
    if not evs.empty:
        panels.insert(0, CurvePanel("eval_success", "evaluation success rate\n(deterministic)",
                                    ylim=(-0.02, 1.02), window=1))  # fmt: skip
        df = pd.concat([df, evs], ignore_index=True)
    plant, spec, cfg = factory.plant, factory.spec, factory.cfg
    title = (
        f"hppo train: {setting(cfg, 'controller.name')} on the {plant.name} "
        f"({plant.preset}), {spec.name}, seed {setting(cfg, 'seed')}"
    )
    return plot_learning_curves(df.assign(job=0), panels, [], run_dir / "learning_curve.png",
                                w, title=title, x="env_steps")  # fmt: skip


def _refuted(cbs: TrainCallbacks) -> list[dict[str, float]]:
    """The passing evaluations a confirmation on fresh episodes did not confirm."""
    rule = None if cbs.evaluation is None else cbs.evaluation.callback
    rules = getattr(rule, "rules", [rule])
    return [r for s in rules for r in getattr(s, "refuted", [])]


def _stop_score(cbs: TrainCallbacks, cfg: DictConfig) -> dict[str, Any] | None:
    """The figure a confirmed stop reports: the confirmation's, with its Wilson 95 % CI.

    ``metric``, ``value``, ``ci`` and ``episodes`` (those the value is a rate of: every
    scenario's for the mix, one scenario's for ``eval/min_success_rate``), ``env_steps``
    and the passing evaluation's own value (``evaluation``); None unless training stopped
    at a confirmed pass.
    """
    from hppo.reports.stats import wilson

    stopped = cbs.stopped or {}
    confirmed = stopped.get("confirmed")
    metric = setting(cfg, "stop_metric")
    if stopped.get("reason") != "stop_when" or not confirmed or metric is None:
        return None
    if not str(metric).endswith("success_rate"):  # not a rate: no Wilson interval
        return None
    per = int(setting(cfg, "stop_confirm"))
    scenarios = max(1, len(setting(cfg, "eval_scenarios") or ()))
    n = per * scenarios if metric == STOP_METRIC else per
    value = float(confirmed[metric])
    lo, hi = wilson(round(value * n), n)
    return {"metric": str(metric), "value": value, "ci": [lo, hi], "episodes": n,
            "env_steps": int(stopped["env_steps"]),
            "evaluation": float(stopped[metric])}  # fmt: skip


def _stop_rule(cfg: DictConfig) -> dict[str, Any] | None:
    metric, bar, patience = (
        setting(cfg, "stop_metric"),
        setting(cfg, "stop_at"),
        setting(cfg, "plateau_evals"),
    )
    if metric is None and patience is None:
        return None
    rule: dict[str, Any] = {} if metric is None else {
        "metric": str(metric), "bar": float(bar),
        "confirm_episodes": int(setting(cfg, "stop_confirm"))}  # fmt: skip
    if patience is not None:
        rule["plateau"] = {
            "metric": str(metric or STOP_METRIC),
            "evaluations": int(patience),
            "delta": float(setting(cfg, "plateau_delta")),
        }
    return rule


def _eval_episodes(cb: EvalCallback) -> int | None:
    n = getattr(cb.evaluation, "episodes", None)
    return None if n is None else int(n)


def print_outcome(result: dict[str, Any], steps_done: int) -> None:
    """What ``hppo train`` prints at its end."""
    run_dir, steps, wall = result["run_dir"], result["num_timesteps"], result["wall_time"]
    if result["interrupted"]:
        saved = "checkpoint saved" if result["checkpoint"] else "no checkpoint of it (inside " \
            "PPO's update): the last one stands"  # fmt: skip
        print(f"hppo train: interrupted ({result['interrupted_by']}) at {steps} steps; "
              f"{saved}. Continue with resume={run_dir}")  # fmt: skip
        return
    print(
        f"trained {steps_done} steps ({steps} in all) in {wall:.1f} s, "
        f"{result['episodes']} episodes; {convergence_line(result)}"
    )
    evals = ", ".join(f"{k} {v:.4g}" for k, v in result["last_eval"].items())
    if evals:
        print(f"final evaluation: {evals}")
    verdict = _verdict(result)
    if verdict:
        print(verdict)
    if result["best"] is not None:
        print(f"model: {result['best']} (the best evaluation; the last one: "
              f"{Path(run_dir) / MODEL_FILE})")  # fmt: skip
    else:
        print(f"model: {Path(run_dir) / MODEL_FILE}")
    print(f"written to {run_dir}")


def _verdict(result: dict[str, Any]) -> str:
    """One line: did the best evaluated model meet the stop bar, with the rates measured."""
    best, stop = result["best_eval"], result.get("stop_rule")
    if not best:
        return ""
    key = "eval/success_rate"
    parts = [f"{k.split('/')[1]} {v:.2f}" for k, v in best.items()
             if k.startswith("eval/") and k.endswith("/success_rate") and k != key]  # fmt: skip
    rates = f"success {best[key]:.2f}" + (f" ({', '.join(parts)})" if parts else "")
    n = result.get("eval_episodes")
    where = f"at {int(best['env_steps'])} steps, {n} evaluation episodes; kept in {result['best']}"
    stopped = result.get("stopped_early") or {}
    plateau = (
        (
            f" (stopped: its curve plateaued, {stopped['evaluations_without_gain']} "
            "evaluations without a gain)"
        )
        if stopped.get("reason") == "plateau"
        else ""
    )
    if stop is None or "bar" not in stop:
        return f"verdict: best evaluation {rates} {where}{plateau}"
    metric, bar = stop["metric"], float(stop["bar"])
    value = float(best.get(metric, float("nan")))
    score = result.get("stop_score")
    if score is not None:  # the confirmation is the figure: the passing check was one of many
        lo, hi = score["ci"]
        return (f"verdict: holds: {metric} {score['value']:.3f} [{lo:.3f}, {hi:.3f}] >= {bar:g} "
                f"confirmed on {score['episodes']} fresh episodes "
                f"({stop['confirm_episodes']} per scenario) at {score['env_steps']} steps "
                f"(the evaluation that passed: {score['evaluation']:.2f}); kept in "
                f"{result['best']}")  # fmt: skip
    refuted = best.get("refuted_by")
    if value >= bar and refuted is not None:
        return (f"verdict: did not hold: the best evaluation's {metric} {value:.2f} >= {bar:g} "
                f"was refuted on fresh episodes ({refuted[metric]:.2f}); best {rates} {where}; "
                "train longer (total_steps=...)")  # fmt: skip
    if value >= bar:
        return f"verdict: holds: {metric} {value:.2f} >= {bar:g}; {rates} {where}"
    if plateau:
        return f"verdict: did not reach {metric} >= {bar:g}: best {rates} {where}{plateau}"
    return (
        f"verdict: did not reach {metric} >= {bar:g} within {result['num_timesteps']} steps: "
        f"best {rates} {where}; train longer (total_steps=...)"
    )
