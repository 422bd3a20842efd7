"""How compare's learners learnt: ``convergence.csv`` (three rules) and the learning curves.

- :func:`convergence_table`: per (plant, learner, seed) the three convergence rules of
  :mod:`hppo.evaluation.convergence`, each in its own labelled columns: (a) the paper's
  rule, (b) the rolling rate of the training episodes' success, (c) the deterministic
  evaluations on fresh starts (the main runs', ``eval_convergence_steps`` /
  ``eval_convergence_episodes``, with the run's budget where it never got there).
- :func:`learning_curves_figure`: ``<plant>_learning_curves.png``, the evaluations' success
  rate and the training episodes' rolling success rate against environment steps, PPO and
  the hybrid on the same axes (:func:`hppo.reports.curves.plot_learning_curves`: a band
  where at least 3 seeds cover a point, else each seed's line).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hppo.commands.compare.models import Models
from hppo.evaluation.convergence import (
    EVAL_CONVERGE_METRIC,
    describe_eval_rule,
    describe_rule,
    run_convergence,
)
from hppo.reports.curves import CurvePanel, plot_learning_curves

#: the columns of ``convergence.csv``
CONVERGENCE_COLUMNS = [
    "plant", "controller", "seed", "episodes", "paper_episodes", "steps",
    "eval_convergence_steps", "eval_convergence_episodes", "eval_budget",
    "episodes_rule", "paper_episodes_rule", "eval_rule",
]  # fmt: skip


def curve_protocol(plant: str) -> str:
    """The protocol whose learning curves the learning-curve rules read (a) and (b).

    The cart-pole's Gym balance runs (``convergence``), the acrobot's main runs.
    """
    return "convergence" if plant == "cartpole" else "main"


def rule_label(rule: dict[str, Any] | None) -> str:
    """A learning-curve rule, labelled (a) (the paper's) or (b) (the training success rate)."""
    if rule is None:
        return ""
    which = "(b) training success" if rule["column"] == "success" else "(a) the paper's"
    return f"{which}: {describe_rule(rule)}"


def _summary(folder: Path) -> dict[str, Any]:
    return dict(json.loads((folder / "train_summary.json").read_text()))


def convergence_table(models: Models) -> pd.DataFrame:
    """The three convergence rules per (plant, learner, seed), from the training runs.

    ``episodes`` (the toolkit's rule: the cart-pole's (a) return bar on the Gym balance
    task, the acrobot's (b) training success rate) and ``paper_episodes`` (the paper's
    max-verticality rule, (a) on the swing-up task) from the runs of
    :func:`curve_protocol`, ``steps`` their length; ``eval_convergence_steps`` /
    ``eval_convergence_episodes`` ((c),
    :func:`~hppo.evaluation.convergence.eval_convergence`) from the main runs, with
    ``eval_budget`` (their ``total_steps``) for a seed that never got there; NaN where a
    seed never got there or a rule does not apply.  ``*_rule``: each rule in words.
    """
    rows = []
    for (plant, learner, proto, seed), folder in sorted(models.items(), key=str):
        if proto != curve_protocol(plant):
            continue
        conv = run_convergence(folder)
        main = models.get((plant, learner, "main", seed))
        ev = run_convergence(main) if main is not None else {}
        budget = None
        if main is not None:
            meta = json.loads((main / "model_meta.json").read_text())
            budget = meta.get("config", {}).get("total_steps")
        e, pe = conv["episodes_to_converge"], conv["paper_episodes_to_converge"]
        es, ee = ev.get("eval_convergence_steps"), ev.get("eval_convergence_episodes")
        ev_rule = ev.get("eval_converge_metric") or EVAL_CONVERGE_METRIC
        rows.append({"plant": plant, "controller": learner, "seed": seed,
                     "episodes": np.nan if e is None else float(e),
                     "paper_episodes": np.nan if pe is None else float(pe),
                     "steps": _summary(folder).get("num_timesteps"),
                     "eval_convergence_steps": np.nan if es is None else float(es),
                     "eval_convergence_episodes": np.nan if ee is None else float(ee),
                     "eval_budget": np.nan if budget is None else float(budget),
                     "episodes_rule": rule_label(conv["converge_metric"]),
                     "paper_episodes_rule": rule_label(conv["paper_converge_metric"]),
                     "eval_rule": f"(c) evaluations: {describe_eval_rule(ev_rule)}"})  # fmt: skip
    return pd.DataFrame(rows, columns=CONVERGENCE_COLUMNS)


def eval_convergence_text(protocol: dict[str, Any]) -> str:
    """The definition of the (c) rows, for the report."""
    early = [int(k) for k in protocol.get("eval_early") or () if int(k) < protocol["eval_every"]]
    when = (f"at {', '.join(f'{k:,}' for k in early)} steps, then every "
            if early else "every ")  # fmt: skip
    scenarios = ", ".join(protocol["eval_scenarios"])
    return (
        f"(c) by the evaluations: the main runs' deterministic evaluation on fresh starts "
        f"({protocol['eval_episodes']} per scenario of {scenarios}, "
        f"{when}{protocol['eval_every']:,} steps) first reaches "
        f"{EVAL_CONVERGE_METRIC['metric']} >= {EVAL_CONVERGE_METRIC['bar']:g} and stays "
        "there at the next evaluation (a run that stopped at a pass its stop rule "
        "confirmed on fresh episodes: the confirmation is that next evaluation); median "
        "over seeds, a seed that never gets there within its budget counting as infinite"
    )


def learning_curves(plant: str, models: Models) -> pd.DataFrame:
    """The main runs' curves against environment steps, one frame for both panels.

    Rows of the evaluations (``eval_success``: each evaluation's ``eval/success_rate``) and
    of the training episodes (``success``), with ``job``, ``learner``, ``seed`` and
    ``env_steps``; each panel reads the rows where its column is set.
    """
    frames = []
    for (pl, learner, proto, seed), folder in sorted(models.items(), key=str):
        if (pl, proto) != (plant, "main"):
            continue
        name = f"{learner}-{seed}"
        job: dict[str, Any] = {"job": name, "learner": learner, "seed": seed}
        evs = _summary(folder).get("evaluations") or []
        frames.append(pd.DataFrame(
            [{**job, "env_steps": float(e["env_steps"]),
              "eval_success": float(e["eval/success_rate"])} for e in evs],
            columns=[*job, "env_steps", "eval_success"]))  # fmt: skip
        curve = folder / "learning_curve.csv"
        if curve.is_file():
            c = pd.read_csv(curve, usecols=["env_steps", "success"]).astype(float)
            frames.append(c.assign(job=name, learner=learner, seed=seed))
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame()


def learning_curves_figure(out: Path, plant: str, models: Models, protocol: dict[str, Any],
                           labels: dict[str, str], colours: dict[str, str],
                           window: int) -> Path | None:  # fmt: skip
    """``<plant>_learning_curves.png`` of the main runs (:func:`learning_curves`)."""
    bar = float(EVAL_CONVERGE_METRIC["bar"])
    panels = [
        CurvePanel("eval_success", "evaluation success rate\n(deterministic, fresh starts)",
                   (bar, f"(c)'s bar (>= {bar:g})"), (-0.03, 1.03), window=1),
        CurvePanel("success", f"training episodes' success\n({window}-episode rate)",
                   (bar, f"(b)'s bar (>= {bar:g})"), (-0.03, 1.03)),
    ]  # fmt: skip
    return plot_learning_curves(
        learning_curves(plant, models), panels, ["learner"], out / f"{plant}_learning_curves.png",
        window, labels=labels, colours=colours, x="env_steps",
        title=f"{plant}: learning curves ({protocol['task']}, {protocol['preset']} preset, "
              f"{protocol['action']} actions)\nmean and 95 % CI over seeds where >= 3 seeds "
              "cover a point, else each seed")  # fmt: skip
