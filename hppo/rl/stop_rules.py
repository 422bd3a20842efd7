"""The callbacks that stop ``hppo train`` early, each recording why in ``stopped``.

- After each evaluation (children of :class:`~hppo.rl.train_evaluation.EvalCallback`):
  :class:`StopOnEvalMetric` (a metric reached a bar, optionally confirmed on other
  episodes), :class:`StopOnPlateau` (no gain for ``patience`` evaluations),
  :class:`StopOnPrune` (a search's pruner gave up on the run: ``hppo tune``) and
  :class:`AnyStop` (several of them, the first to fire stops).
- :class:`StopAfterSeconds`: stop training after a wall time.

Their settings are checked by :mod:`hppo.rl.stopping` (no torch there), which these
rules call again for a caller that builds them itself.  A callback's ``_on_step``
returns False to stop training.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from hppo.rl.stopping import check_metric, check_plateau
from hppo.rl.train_evaluation import EvalCallback


class _Stopper(BaseCallback):
    """A callback that stops training and records why in ``stopped`` (None until then)."""

    def __init__(self) -> None:
        super().__init__()
        self.stopped: dict[str, Any] | None = None
        self._t0 = math.nan

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def _wall(self) -> float:
        """Wall time since training began [s]."""
        return time.perf_counter() - self._t0

    def _stop(self, reason: str, wall: float, **extra: Any) -> bool:
        self.stopped = {"reason": reason, "env_steps": self.num_timesteps, "wall_time": wall,
                        **extra}  # fmt: skip
        return False


class StopOnEvalMetric(_Stopper):
    """Stop training once an evaluation's ``metric`` is ``>= bar`` (confirmed if asked).

    With ``confirm``, only once a confirmation on other episodes agrees.

    Child of an :class:`~hppo.rl.train_evaluation.EvalCallback` (``callback_after_eval``),
    as SB3's ``StopTrainingOnRewardThreshold``.  ``stopped`` then holds ``reason:
    "stop_when"``, the step count, the wall time since training began and
    that evaluation.

    ``confirm``: an evaluation on fresh episodes (e.g. a
    :class:`~hppo.rl.train_evaluation.MixedEvaluation` with other seeds) run when the bar is
    passed: training stops only if it passes too (the first of many noisy checks to pass
    favours a lucky checkpoint, the winner's curse); its figures are kept in
    ``stopped["confirmed"]``, and every confirmation that failed in ``refuted``.  A
    confirmed model is the one kept as the best
    (:meth:`~hppo.rl.train_evaluation.EvalCallback.keep_confirmed`), and a refuted best
    is scored by its confirmation
    (:meth:`~hppo.rl.train_evaluation.EvalCallback.rescore`), so the model kept is always
    one a confirmation measured when training stopped at the bar.
    """

    def __init__(self, metric: str, bar: float,
                 confirm: Callable[[Any], dict[str, float]] | None = None) -> None:  # fmt: skip
        super().__init__()
        self.metric = check_metric(metric, "stop_metric")
        self.bar = float(bar)
        self.confirm = confirm
        self.refuted: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        parent = self.parent
        assert isinstance(parent, EvalCallback), "StopOnEvalMetric is an EvalCallback's child"
        out = parent.last_eval
        if not out[self.metric] >= self.bar:
            return True
        if self.confirm is None:
            return self._stop("stop_when", self._wall(), **out)
        t0 = time.perf_counter()
        check = self.confirm(self.model)
        seconds = time.perf_counter() - t0
        if not check[self.metric] >= self.bar:
            self.refuted.append({"env_steps": float(self.num_timesteps), **check,
                                 "seconds": seconds})  # fmt: skip
            parent.rescore(check)
            return True
        parent.keep_confirmed(check)
        return self._stop("stop_when", self._wall(), **out, confirmed=check,
                          confirm_seconds=seconds)  # fmt: skip


class StopOnPlateau(_Stopper):
    """Stop training once the evaluations have stopped raising the best ``metric``.

    Once ``patience`` evaluations in a row have not raised it by ``min_delta`` (the
    evaluation curve has plateaued).

    Child of an :class:`~hppo.rl.train_evaluation.EvalCallback`, as SB3's
    ``StopTrainingOnNoModelImprovement``; ``stopped`` then holds ``reason: "plateau"``,
    the best value and when it was reached.  Its counters (:meth:`state`) go into the
    training state of every checkpoint, and a resumed run takes them back
    (:meth:`load_state`), so it stops at the evaluation the uninterrupted run stops at.
    """

    def __init__(self, metric: str, patience: int, min_delta: float = 0.01) -> None:
        super().__init__()
        self.metric = check_metric(metric, "plateau")
        self.patience, self.min_delta = check_plateau(patience, min_delta)
        self.best = -math.inf
        self.best_steps = 0
        self.since = 0

    def state(self) -> dict[str, Any]:
        """The counters the next evaluations are judged by (JSON-able)."""
        return {"metric": self.metric, "best": self.best, "best_steps": self.best_steps,
                "since": self.since}  # fmt: skip

    def load_state(self, state: dict[str, Any]) -> None:
        """Take back the counters of :meth:`state` (of a run resumed with the same metric).

        A state of another metric (``stop_metric`` changed on resume) is not taken: the
        new metric's curve starts afresh.
        """
        if state.get("metric") != self.metric:
            return
        self.best = float(state["best"])
        self.best_steps, self.since = int(state["best_steps"]), int(state["since"])

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback), "StopOnPlateau is an EvalCallback's child"
        value = float(self.parent.last_eval[self.metric])
        if value >= self.best + self.min_delta or self.best == -math.inf:
            self.best, self.best_steps, self.since = value, self.num_timesteps, 0
            return True
        self.since += 1
        if self.since < self.patience:
            return True
        return self._stop("plateau", self._wall(), best=self.best, best_steps=self.best_steps,
                          evaluations_without_gain=self.since)  # fmt: skip


class StopOnPrune(_Stopper):
    """Stop training when ``prune(env_steps, evaluation)``, told each evaluation, says so.

    Child of an :class:`~hppo.rl.train_evaluation.EvalCallback`, as SB3's stop rules.
    ``prune`` is a hyperparameter search's (``hppo tune``: it reports the evaluation to
    its Optuna trial and asks the pruner); ``stopped`` then holds ``reason: "pruned"`` and
    that evaluation.
    """

    def __init__(self, prune: Callable[[int, dict[str, float]], bool]) -> None:
        super().__init__()
        self.prune = prune

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback), "StopOnPrune is an EvalCallback's child"
        out = dict(self.parent.last_eval)
        if not self.prune(int(self.num_timesteps), out):
            return True
        return self._stop("pruned", self._wall(), **out)


class AnyStop(BaseCallback):
    """Several stop rules after each evaluation: training stops at the first that fires.

    ``stopped`` is that rule's record.
    """

    def __init__(self, rules: list[_Stopper]) -> None:
        super().__init__()
        self.rules = rules

    def _init_callback(self) -> None:
        for r in self.rules:
            r.parent = self.parent
            r.init_callback(self.model)

    def _on_training_start(self) -> None:
        for r in self.rules:
            r.on_training_start(self.locals, self.globals)

    def _on_step(self) -> bool:
        for r in self.rules:
            r.parent = self.parent
            if not r.on_step():
                return False
        return True

    @property
    def stopped(self) -> dict[str, Any] | None:
        """The record of the first rule that fired, or None."""
        return next((r.stopped for r in self.rules if r.stopped is not None), None)


class StopAfterSeconds(_Stopper):
    """Stop training after ``max_seconds`` of wall time; ``stopped`` then records it."""

    def __init__(self, max_seconds: float) -> None:
        super().__init__()
        self.max_seconds = float(max_seconds)

    def _on_step(self) -> bool:
        wall = self._wall()
        return wall <= self.max_seconds or self._stop("max_seconds", wall)
