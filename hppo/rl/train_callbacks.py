"""The callbacks of one ``hppo train`` run, together: :class:`TrainCallbacks`.

- :class:`~hppo.rl.learning_curve.EpisodeLogger`: the learning curve, progress bar
  and ``train/...`` metrics.
- :class:`~hppo.rl.checkpoints.Checkpointer`: the periodic checkpoints.
- :class:`~hppo.rl.stop_rules.StopAfterSeconds`: the time limit.
- :class:`~hppo.rl.train_evaluation.EvalCallback`: the evaluations, with its children
  :class:`~hppo.rl.checkpoints.SaveBestModel` and a stop rule of :mod:`hppo.rl.stop_rules`.

:attr:`TrainCallbacks.stopped` says why training stopped early (a stop rule fired),
and :meth:`TrainCallbacks.final_evaluation` gives the run's last evaluation.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from hppo.rl.checkpoints import Checkpointer
from hppo.rl.learning_curve import EpisodeLogger
from hppo.rl.stop_rules import StopAfterSeconds
from hppo.rl.train_evaluation import EvalCallback


@dataclasses.dataclass
class TrainCallbacks:
    """The callbacks of one training run (those not in use are None)."""

    episodes: EpisodeLogger
    checkpoints: Checkpointer
    time_limit: StopAfterSeconds | None = None
    evaluation: EvalCallback | None = None

    def all(self) -> list[BaseCallback]:
        """In the order SB3 is to call them."""
        cbs = [self.episodes, self.checkpoints, self.time_limit, self.evaluation]
        return [c for c in cbs if c is not None]

    @property
    def stopped(self) -> dict[str, Any] | None:
        """Why training stopped early (the time limit first), or None."""
        rule = None if self.evaluation is None else self.evaluation.callback
        for c in (self.time_limit, rule):
            stopped = getattr(c, "stopped", None)
            if stopped is not None:
                return stopped  # type: ignore[no-any-return]
        return None

    def final_evaluation(self, trained: bool) -> dict[str, float]:
        """The evaluation that stopped training, else (if ``trained``) one of the final model.

        That evaluation: the one a stop rule passed (``stop_when``; its confirmation on
        fresh episodes when one confirmed it) or a search's pruner gave up on (``pruned``).
        """
        stopped = self.stopped
        if stopped is not None and stopped["reason"] in ("stop_when", "pruned"):
            # a confirmed stop reports its confirmation (more, fresh episodes)
            src = stopped.get("confirmed") or stopped
            return {k: v for k, v in src.items() if k.startswith("eval/")}
        if self.evaluation is None or not trained:
            return {}
        self.evaluation.evaluate()
        return self.evaluation.last_eval
