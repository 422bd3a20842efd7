"""One trial of ``hppo tune``: its values, its run in its own folder, and its score.

:func:`suggest` draws the trial's value of each searched key (Optuna's
``trial.suggest_*``) and writes it as the override the command reads;
:func:`run_trial` composes the command's config with the search's overrides and those,
runs the command's task in the trial's folder (``<tune run>/<trial number>/``, with
``command.txt``, the command that reruns it, ``.hydra/overrides.yaml``, what ``hppo
report`` reads, and ``stdout.txt``, what the task printed) and scores its result with the
command's objective (:func:`hppo.runs.objective.objective_value`).  A training trial
reports each of its evaluations to Optuna (:class:`Reporter`), and stops there when the
pruner says so (:class:`~hppo.rl.stop_rules.StopOnPrune`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import shlex
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, open_dict
from omegaconf.errors import OmegaConfBaseException

from hppo.config.base import ConfigError
from hppo.config.search import choice_texts, from_choice, param_override
from hppo.runs.objective import objective_value, write_job_error

#: what a trial that ends writes into the tune run's folder: ``<run>/<number>/``
TRIAL_FILES = ("command.txt", "stdout.txt")


@dataclasses.dataclass
class Outcome:
    """How a trial ended.

    ``complete``; ``failed`` (its run was refused: scored the penalty); ``pruned``;
    ``interrupted`` (by ``interrupted_by``, a signal's name); ``fail`` (an error stopped
    the study there).
    """

    state: str
    value: float | None
    overrides: list[str]
    error: str | None = None
    interrupted_by: str | None = None


def suggest(trial: Any, params: Any) -> list[str]:
    """The trial's value of each searched key, drawn by Optuna, as ``key=value`` overrides.

    A categorical space's choices are drawn as their JSON text (:func:`choice_texts`):
    Optuna keeps numbers and words only, and a choice may be a list (``[64, 64]``).
    """
    out = []
    for name, p in params.items():
        key = str(name)
        value: Any
        if p.get("choices") is not None:
            value = from_choice(trial.suggest_categorical(key, choice_texts(p.choices)))
        elif p.get("integer"):
            value = trial.suggest_int(key, int(p.low), int(p.high), step=int(p.get("step") or 1),
                                      log=bool(p.get("log")))  # fmt: skip
        else:
            step = None if p.get("step") is None else float(p.step)
            value = trial.suggest_float(key, float(p.low), float(p.high), step=step,
                                        log=bool(p.get("log")))  # fmt: skip
        out.append(param_override(key, value))
    return out


def objective(result: Any, cfg: DictConfig) -> float:
    """The trial's score: ``cfg.objective`` of ``result``; ConfigError for a metric it lacks."""
    o = cfg.objective
    try:
        return objective_value(result, str(o.metric), penalty=float(o.penalty),
                               success_weight=float(o.success_weight))  # fmt: skip
    except ValueError as e:  # a misspelt metric: every trial would score the penalty
        raise ConfigError(str(e)) from None


#: the records of a training result an objective may read at each evaluation: the last
#: evaluation, or the best so far (the model ``best/`` keeps)
PRUNABLE = ("last_eval", "best_eval")


class Reporter:
    """Reports each evaluation of a training trial to Optuna; True: the pruner stops it.

    The value reported is the objective of the evaluation at the trial's env steps: as
    if it were the last (``objective.metric=last_eval.<eval metric>``), or, for
    ``best_eval.<eval metric>``, the best objective of the evaluations so far (in the
    study's direction), which the final objective can only equal or beat.
    """

    def __init__(self, trial: Any, cfg: DictConfig) -> None:
        self.trial = trial
        self.cfg = cfg
        self.error: ConfigError | None = None
        self.record = str(cfg.objective.metric).split(".", 1)[0]
        self.best: float | None = None

    def __call__(self, env_steps: int, evaluation: dict[str, float]) -> bool:
        """Report ``evaluation`` at ``env_steps``; whether the trial should stop (be pruned)."""
        try:
            value = objective({self.record: evaluation}, self.cfg)
        except ConfigError as e:  # the final objective raises it again, and stops the study
            self.error = e
            return False
        if self.record == "best_eval" and self.best is not None:
            better = max if self.trial.study.direction.name == "MAXIMIZE" else min
            value = better(value, self.best)
        self.best = value
        self.trial.report(value, int(env_steps))
        return bool(self.trial.should_prune())


def prunable(cfg: DictConfig) -> bool:
    """Whether a ``train`` trial's evaluations score as its objective does (:data:`PRUNABLE`)."""
    return str(cfg.objective.metric).split(".", 1)[0] in PRUNABLE


def _task(command: str) -> Callable[..., Any]:
    if command == "train":
        from hppo.commands.train import run_train

        return run_train
    from hppo.commands.evaluate import run_evaluate

    return run_evaluate


def _record(trial_dir: Path, command: str, overrides: Sequence[str]) -> str:
    """The trial's folder with its command line and overrides; returns the command line."""
    line = " ".join(["hppo", command, *map(shlex.quote, overrides)])
    (trial_dir / ".hydra").mkdir(parents=True, exist_ok=True)
    (trial_dir / "command.txt").write_text(line + "\n")
    (trial_dir / ".hydra" / "overrides.yaml").write_text(yaml.safe_dump(list(overrides)))
    return line


def run_trial(command: str, shared: Sequence[str], params: Any, base: DictConfig, trial: Any,
              trial_dir: Path) -> Outcome:  # fmt: skip
    """Run one trial of ``command`` in ``trial_dir``: its values, its run, its score.

    ``shared``: the overrides every trial has (the preset's, then the command line's);
    ``params``: the searched keys' spaces; ``base``: the config ``shared`` composes (its
    ``objective`` scores a trial that fails).  A trial whose config or run is refused (a
    ConfigError, a bad value: a design its values do not allow) scores
    ``objective.penalty`` and leaves ``error.txt``; a bad objective raises ConfigError (the
    study cannot go on); a training trial that Ctrl-C or SIGTERM stopped ends
    ``interrupted``.
    """
    from hppo.config.compose import compose

    overrides = [*shared, *suggest(trial, params)]
    line = _record(trial_dir, command, overrides)
    reporter: Reporter | None = None
    try:
        cfg = compose(command, overrides, by="hppo tune")
        if "progress" in cfg:  # one bar: the trials'
            with open_dict(cfg):
                cfg.progress = False
        task = _task(command)
        with (trial_dir / "stdout.txt").open("w") as out, contextlib.redirect_stdout(out):
            if command == "train":
                reporter = Reporter(trial, cfg) if prunable(cfg) else None
                result = task(cfg, trial_dir, prune=reporter)
            else:
                result = task(cfg, trial_dir, line)
    except (ConfigError, ValueError, FileExistsError, OmegaConfBaseException) as e:
        write_job_error(trial_dir, e)
        msg = " ".join(str(e).split())
        return Outcome("failed", float(base.objective.penalty), overrides, error=msg)
    if reporter is not None and reporter.error is not None:
        raise reporter.error
    if isinstance(result, dict) and result.get("interrupted"):
        return Outcome("interrupted", None, overrides,
                       interrupted_by=str(result.get("interrupted_by")))  # fmt: skip
    stopped = result.get("stopped_early") if isinstance(result, dict) else None
    if stopped and stopped.get("reason") == "pruned":
        return Outcome("pruned", None, overrides)
    return Outcome("complete", objective(result, cfg), overrides)
