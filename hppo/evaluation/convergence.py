"""When a training run has converged: two rules over the learning curve, one over evaluations.

Two read ``learning_curve.csv`` (one row per training episode, written by
:class:`hppo.rl.learning_curve.EpisodeLogger`) and answer with the 1-based
episode ``k`` of the first full ``window``-episode rolling window (episodes
``k - window + 1 .. k``, in the order they finished) that meets the bar, or
None if none does.

- :func:`episodes_to_converge`, the toolkit's rule (:func:`converge_rule`):

  - ``swingup`` / ``swingup_balance`` (acrobot and cart–pole): the rolling
    *rate of the task's own success* (the ``success`` column, the env's
    ``is_success``: for ``swingup_balance`` every angle error below the
    task's ``success_angle`` over its last ``hold_window`` seconds, i.e. the
    hold bar; for ``swingup`` the verticality reaching
    ``swingup_verticality`` once) ``>= 0.9``;
  - ``balance`` (either plant): the rolling mean *return* (+1 per step)
    ``>= 0.95 * max_steps``: 475 of 500 for Gymnasium's cart–pole (dt
    0.02 s, 10 s), 950 of 1000 at the paper's dt 0.01 s.

- :func:`paper_episodes_to_converge`, **the paper's rule**
  (:func:`paper_converge_rule`), for the swing-up tasks only (None for
  ``balance``): the rolling mean of the episode's *maximum verticality*
  ``> 0.9`` (the paper's switch bar).  It measures nothing: an episode's
  maximum verticality passes 0.9 as soon as the pendulum swings near upright
  once, which untrained exploration already does with PPO acting every
  0.1 s (the acrobot most readily), so the bar can be met from the first
  window on with nothing learnt.  It is kept so that the paper's numbers
  have their own definition beside them.

Training episodes are stochastic (PPO samples its actions) and, under ``disturbance=robust``,
disturbed, so a policy that holds every deterministic start can still fail the rolling
training rate.  The third rule measures the policy itself:

- :func:`eval_convergence`, **the evaluation-based rule** (:data:`EVAL_CONVERGE_METRIC`):
  the environment steps (and the training episodes finished by then) until the periodic
  deterministic evaluation on fresh starts (``hppo train``'s, on its evaluation seeds)
  first reaches ``eval/success_rate >= 0.9`` *and stays there at the next evaluation*.  A
  run that stopped at a pass its stop rule confirmed on fresh episodes has no next
  evaluation: the confirmation counts as that next evaluation.

``hppo train`` writes all three into ``train_summary.json``
(:func:`convergence_summary`: ``episodes_to_converge`` with the rule it
applied, ``converge_metric``, ``paper_episodes_to_converge`` with
``paper_converge_metric``, and ``eval_convergence_steps`` / ``eval_convergence_episodes``
with ``eval_converge_metric``); ``hppo compare`` reports them (:func:`run_convergence`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Literal

import numpy as np
import pandas as pd

from hppo.controllers.switching import PAPER_VERTICALITY
from hppo.envs.tasks import TaskSpec

#: episodes of the rolling window of both rules
CONVERGE_WINDOW = 20
#: balance: the rolling mean return must reach this fraction of the episode's steps
BALANCE_RETURN_FRACTION = 0.95  # 475 of 500 for CartPole-v1's 500 steps
#: swing-up tasks: the rolling rate of the task's success must reach this (a share of
#: episodes, not a verticality)
SWINGUP_SUCCESS_RATE = 0.9
# the paper's rule: the rolling mean maximum verticality must exceed the paper's switch bar
# (PAPER_VERTICALITY, hppo.controllers.switching's)

SWINGUP_TASKS = ("swingup", "swingup_balance")

#: the evaluation-based rule: this metric of the deterministic evaluation must reach ``bar``
#: and stay there at the next evaluation (or the stop rule's confirmation)
EVAL_CONVERGE_METRIC: dict[str, Any] = {
    "metric": "eval/success_rate", "bar": 0.9, "op": ">=", "stays": "the next evaluation",
}  # fmt: skip


@dataclasses.dataclass(frozen=True)
class ConvergeRule:
    """A learning-curve column, the bar its rolling mean must meet (``op``) and the window."""

    column: str
    bar: float
    op: Literal[">=", ">"]
    window: int = CONVERGE_WINDOW

    def as_dict(self) -> dict[str, Any]:
        """What ``train_summary.json`` records (``converge_metric``)."""
        return {"column": self.column, "bar": self.bar, "window": self.window, "op": self.op}

    def first_episode(self, curve: pd.DataFrame) -> int | None:
        """The 1-based episode closing the first full window that meets the bar, or None."""
        if len(curve) < self.window:
            return None
        roll = curve[self.column].astype(float).rolling(self.window).mean().to_numpy()
        ok = roll >= self.bar if self.op == ">=" else roll > self.bar
        hits = np.flatnonzero(ok)
        return int(hits[0]) + 1 if hits.size else None


def converge_rule(
    plant_name: str, task: str, max_steps: int, window: int = CONVERGE_WINDOW
) -> ConvergeRule:
    """The toolkit's rule for a plant and task (the same for both plants)."""
    if task == "balance":
        return ConvergeRule("return", BALANCE_RETURN_FRACTION * max_steps, ">=", window)
    return ConvergeRule("success", SWINGUP_SUCCESS_RATE, ">=", window)


def paper_converge_rule(task: str, window: int = CONVERGE_WINDOW) -> ConvergeRule | None:
    """The paper's rule (rolling mean max verticality > 0.9); None for ``balance``."""
    if task not in SWINGUP_TASKS:
        return None
    return ConvergeRule("max_verticality", PAPER_VERTICALITY, ">", window)


def _read(curve: pd.DataFrame | str | Path) -> pd.DataFrame:
    return pd.read_csv(curve) if isinstance(curve, (str, Path)) else curve


def episodes_to_converge(
    curve: pd.DataFrame | str | Path,
    plant_name: str,
    task: str,
    max_steps: int,
    window: int = CONVERGE_WINDOW,
) -> int | None:
    """Training episodes until the rolling success rate (balance: mean return) meets its bar.

    See the module docstring: the swing-up tasks need a ``window``-episode
    rate of the task's success ``>= 0.9``, ``balance`` a mean return ``>=
    0.95 * max_steps``.

    >>> df = pd.DataFrame({"return": [10.0] * 5 + [500.0] * 30})
    >>> episodes_to_converge(df, "cartpole", "balance", 500)
    24
    >>> df = pd.DataFrame({"success": [0] * 10 + [1] * 30})
    >>> episodes_to_converge(df, "acrobot", "swingup_balance", 2000)  # 18 of 20 at episode 28
    28
    """
    return converge_rule(plant_name, task, max_steps, window).first_episode(_read(curve))


def paper_episodes_to_converge(
    curve: pd.DataFrame | str | Path, task: str, window: int = CONVERGE_WINDOW
) -> int | None:
    """The paper's rule: episodes until the rolling mean max verticality is ``> 0.9``.

    None for ``balance`` (the rule is the paper's for swing-up) and when no
    window passes; as the module docstring says, it need not measure learning.

    >>> df = pd.DataFrame({"max_verticality": [0.99] * 25, "success": [0] * 25})
    >>> paper_episodes_to_converge(df, "swingup_balance")  # the first window
    20
    """
    rule = paper_converge_rule(task, window)
    return None if rule is None else rule.first_episode(_read(curve))


def eval_convergence(
    evaluations: Sequence[Mapping[str, Any]],
    stopped: Mapping[str, Any] | None = None,
    curve: pd.DataFrame | None = None,
) -> dict[str, int | None]:
    """Steps and training episodes until the evaluations reach 0.9 and stay there.

    The first evaluation (of ``evaluations``, each with its ``env_steps``, in order) with
    ``eval/success_rate >= 0.9`` whose next evaluation is ``>= 0.9`` too; the last one
    counts when ``stopped`` (``train_summary.json``'s ``stopped_early``) is a stop at it
    that a confirmation on fresh episodes passed (``stopped["confirmed"]``: the next
    evaluation).  ``episodes``: the training episodes of ``curve`` finished by then.

    >>> evs = [{"env_steps": k, "eval/success_rate": r}
    ...        for k, r in ((5, 0.95), (10, 0.5), (20, 0.92), (30, 0.97))]
    >>> eval_convergence(evs)  # 5 dropped at 10; 20 stayed at 30
    {'steps': 20, 'episodes': None}
    >>> eval_convergence(evs[:3])  # 20 is the last: nothing says it stayed
    {'steps': None, 'episodes': None}
    >>> stop = {"reason": "stop_when", "env_steps": 20, "confirmed": {"eval/success_rate": 0.93}}
    >>> eval_convergence(evs[:3], stop)
    {'steps': 20, 'episodes': None}
    """
    metric, bar = str(EVAL_CONVERGE_METRIC["metric"]), float(EVAL_CONVERGE_METRIC["bar"])
    evs: list[Mapping[str, Any]] = []
    for e in evaluations:  # one per step count: a repeat (the final model's) is no new check
        if metric not in e:
            continue
        if evs and float(evs[-1]["env_steps"]) == float(e["env_steps"]):
            evs[-1] = e
        else:
            evs.append(e)
    confirmed = dict((stopped or {}).get("confirmed") or {})
    steps: int | None = None
    for i, e in enumerate(evs):
        if not float(e[metric]) >= bar:
            continue
        if i + 1 < len(evs):
            after: Mapping[str, Any] | None = evs[i + 1]
        elif confirmed and int((stopped or {}).get("env_steps", -1)) == int(e["env_steps"]):
            after = confirmed
        else:
            after = None
        if after is not None and float(after.get(metric, np.nan)) >= bar:
            steps = int(e["env_steps"])
            break
    episodes = None
    if steps is not None and curve is not None:
        episodes = int((curve["env_steps"].to_numpy() <= steps).sum())
    return {"steps": steps, "episodes": episodes}


def convergence_summary(
    curve: pd.DataFrame | None,
    plant_name: str,
    task: str,
    max_steps: int,
    evaluations: Sequence[Mapping[str, Any]] | None = None,
    stopped: Mapping[str, Any] | None = None,
) -> dict[str, Any]:
    """The convergence keys of ``train_summary.json`` for a learning curve (None: no curve).

    ``episodes_to_converge`` and ``converge_metric`` (the toolkit's rule,
    :meth:`ConvergeRule.as_dict`), ``paper_episodes_to_converge`` and
    ``paper_converge_metric`` (the paper's rule; both None for ``balance``), and
    ``eval_convergence_steps`` / ``eval_convergence_episodes`` with
    ``eval_converge_metric`` (:func:`eval_convergence` of ``evaluations`` and ``stopped``,
    the run's evaluations and its ``stopped_early``).
    """
    rule, paper = converge_rule(plant_name, task, max_steps), paper_converge_rule(task)
    ev = eval_convergence(evaluations or [], stopped, curve)
    return {
        "episodes_to_converge": None if curve is None else rule.first_episode(curve),
        "converge_metric": rule.as_dict(),
        "paper_episodes_to_converge": (
            None if curve is None or paper is None else paper.first_episode(curve)
        ),
        "paper_converge_metric": None if paper is None else paper.as_dict(),
        "eval_convergence_steps": ev["steps"],
        "eval_convergence_episodes": ev["episodes"],
        "eval_converge_metric": dict(EVAL_CONVERGE_METRIC),
    }


def run_convergence(run_dir: str | Path) -> dict[str, Any]:
    """The :func:`convergence_summary` keys of a finished ``hppo train`` run folder.

    Read from its ``train_summary.json``; a summary written before a rule was recorded
    (no ``paper_converge_metric`` or no ``eval_converge_metric``, e.g. a model in ``hppo
    compare``'s cache) is recomputed from the run's ``learning_curve.csv``,
    ``model_meta.json`` and the summary's evaluations, so that an old count is never
    reported as a newer rule's.
    """
    run = Path(run_dir)
    summary = json.loads((run / "train_summary.json").read_text())
    keys = ("episodes_to_converge", "converge_metric", "paper_episodes_to_converge",
            "paper_converge_metric", "eval_convergence_steps", "eval_convergence_episodes",
            "eval_converge_metric")  # fmt: skip
    if "paper_converge_metric" in summary and "eval_converge_metric" in summary:
        return {k: summary.get(k) for k in keys}
    meta = json.loads((run / "model_meta.json").read_text())
    spec = TaskSpec(name=meta["task"], duration=meta["task_spec"].get("duration"))
    curve_path = run / "learning_curve.csv"
    curve = pd.read_csv(curve_path) if curve_path.is_file() else None
    max_steps = spec.max_steps(float(meta["plant_describe"]["dt"]))
    return convergence_summary(curve, str(meta["plant"]), spec.name, max_steps,
                               summary.get("evaluations") or [],
                               summary.get("stopped_early"))  # fmt: skip


def describe_rule(rule: Mapping[str, Any]) -> str:
    """A rule (a ``converge_metric``) in words: ``20-episode rolling success rate >= 0.9``."""
    what = {"return": "mean return", "success": "rate of the task's success"}.get(
        str(rule["column"]), f"mean of the episode's {rule['column']}"
    )
    op = rule.get("op") or (">=" if rule["column"] == "return" else ">")
    return f"{rule['window']}-episode rolling {what} {op} {float(rule['bar']):g}"


def convergence_line(summary: Mapping[str, Any]) -> str:
    """Both rules' answers of a ``train_summary.json``, for ``hppo train``'s last lines."""
    paper = summary.get("paper_converge_metric")
    paper_text = (
        "n/a for this task"
        if paper is None
        else f"{summary.get('paper_episodes_to_converge')} ({describe_rule(paper)})"
    )
    line = (
        f"episodes to converge ({describe_rule(summary['converge_metric'])}): "
        f"{summary['episodes_to_converge']}; the paper's definition: {paper_text}"
    )
    ev = summary.get("eval_converge_metric")
    if ev is None:
        return line
    steps = summary.get("eval_convergence_steps")
    at = ("never" if steps is None
          else f"{steps} steps, {summary.get('eval_convergence_episodes')} episodes")  # fmt: skip
    return f"{line}; by the evaluations ({describe_eval_rule(ev)}): {at}"


def describe_eval_rule(rule: Mapping[str, Any]) -> str:
    """The evaluation-based rule in words."""
    return (f"deterministic {rule['metric']} {rule['op']} {float(rule['bar']):g} on fresh "
            f"starts, staying there at {rule['stays']}")  # fmt: skip
