"""The model folders ``hppo train`` saves while it trains: checkpoints and the best model.

- :class:`Checkpointer`: every ``every`` steps (rounded up to whole rollouts), at a rollout
  boundary, ``checkpoints/step_<N>/`` (:func:`checkpoint_dir`), a model folder
  (``policy.pt``, ``normalization.npz``, ``model_meta.json``) with its training state
  (``training_state.npz``, :mod:`hppo.rl.training_state`), written aside and renamed into
  place (:func:`hppo.rl.model_io.save_model_aside`); after an interruption, the last
  rollout boundary's (:meth:`Checkpointer.save_interrupted`).
- :func:`latest_checkpoint`: the checkpoint ``resume=`` reads (the newest consistent one).
- :class:`SaveBestModel`: on a new best evaluation (a child of
  :class:`~hppo.rl.train_evaluation.EvalCallback`), that model (``hppo train``: in ``best/``),
  written aside and renamed into place as the checkpoints are.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from hppo.rl.model_format import is_model_folder
from hppo.rl.model_io import save_model_aside
from hppo.rl.train_evaluation import EvalCallback
from hppo.rl.training_state import TRAINING_STATE_FILE, TrainingState, capture, restore

log = logging.getLogger(__name__)


class Checkpointer(BaseCallback):
    """Save a loadable model folder every ``every`` steps under ``folder/step_<N>``.

    Only at rollout boundaries (after an update, before the next rollout), so a checkpoint
    counts only steps its weights were trained on; ``every`` is rounded up to a whole number
    of rollouts (``ppo.rollout_batch`` steps).  Each checkpoint holds the training state
    (:mod:`hppo.rl.training_state`) that resumes the run exactly, with the states of the
    callbacks in :attr:`callback_states` (a stop rule's counters); the state at the start
    of every rollout is kept in memory for :meth:`save_interrupted` and
    :meth:`boundary_state`.
    """

    def __init__(self, folder: str | Path, every: int, meta: dict[str, Any]) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.every = int(every)
        self.meta = meta
        self._next = 0
        #: the state at the start of the rollout being collected (None: none started)
        self._start: TrainingState | None = None
        self._phase = "boundary"  # "rollout": collecting; "update": PPO's update running
        #: name: a function giving that callback's state now (JSON-able), saved with each
        #: training state (:attr:`~hppo.rl.training_state.TrainingState.callbacks`)
        self.callback_states: dict[str, Callable[[], dict[str, Any]]] = {}

    def capture(self, model: Any = None) -> TrainingState:
        """The training state of ``model`` (default: this callback's) and of the callbacks."""
        states = {name: get() for name, get in self.callback_states.items()}
        return capture(self.model if model is None else model, states)

    def _on_training_start(self) -> None:
        rollout = int(self.model.n_steps * self.model.n_envs)  # type: ignore[attr-defined]
        if self.every > 0:
            rounded = -(-self.every // rollout) * rollout
            if rounded != self.every:
                log.info("checkpoint_every=%d rounded up to %d, a whole number of rollouts of "
                         "%d steps", self.every, rounded, rollout)  # fmt: skip
            self.every = rounded
            self._next = (self.model.num_timesteps // self.every + 1) * self.every

    def _on_rollout_start(self) -> None:
        self._start, self._phase = self.capture(), "rollout"
        self._due(self._start)

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self._phase = "update"  # the rollout is complete: PPO's update follows

    def _on_training_end(self) -> None:
        if self._phase == "update":  # learn ended after an update: a rollout boundary
            self._phase = "boundary"
            self._due(self.capture())

    def _due(self, state: TrainingState) -> None:
        if self.every > 0 and state.num_timesteps >= self._next:
            self._next = (state.num_timesteps // self.every + 1) * self.every
            self.save(state)

    def boundary_state(self, model: Any) -> TrainingState | None:
        """``model``'s training state at its last rollout boundary; None inside an update.

        Training stopped inside a rollout (by the time limit or a stop rule), the model,
        its envs and generators go back to that rollout's start, as
        :meth:`save_interrupted` does: its steps never reached the weights, so the run's
        model is that boundary's and ``resume=`` continues it exactly (``num_timesteps``
        is then the steps trained on).  ``model``: the one this callback checkpoints,
        also if it never started learning.
        """
        if self._phase == "rollout" and self._start is not None:
            restore(model, self._start)
            self._phase = "boundary"
        return self.capture(model) if self._phase == "boundary" else None

    def save(self, state: TrainingState | None = None) -> Path:
        """A checkpoint folder, whole or not at all (:func:`~hppo.rl.model_io.save_model_aside`).

        ``state``: the model's training state now (taken if not given).
        """
        state = self.capture() if state is None else state
        final = checkpoint_dir(self.folder, state.num_timesteps)
        return save_model_aside(final, self.model, self.meta, state)

    def save_interrupted(self) -> Path | None:
        """A checkpoint after an interruption, at the last rollout boundary (None: none).

        Steps of a rollout still being collected never reached the weights: the model, its
        envs and generators go back to that rollout's start (its state kept in memory), so
        the checkpoint, and the run folder's model after it, are that boundary's and a
        resumed run ends as an uninterrupted one.  Interrupted inside PPO's update (a
        second Ctrl-C), the weights are half updated: no checkpoint is written.
        """
        if self._phase == "update":
            return None
        if self._phase == "rollout" and self._start is not None:
            restore(self.model, self._start)
            self._phase = "boundary"
        return self.save()


def checkpoint_dir(folder: str | Path, steps: int) -> Path:
    """The checkpoint folder of ``steps`` in ``folder``: ``step_<steps>`` (10 digits, padded)."""
    return Path(folder) / f"step_{int(steps):010d}"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The ``checkpoints/step_<N>`` folder ``resume=`` reads in a run folder, if any.

    The one with the most steps among those with a training state (consistent: taken at a
    rollout boundary, :func:`is_consistent`), else (a run of an earlier hppo) among all.
    """
    ck = sorted(p for p in (Path(run_dir) / "checkpoints").glob("step_*") if is_model_folder(p))
    consistent = [p for p in ck if is_consistent(p)]
    found = consistent or ck
    return found[-1] if found else None


def is_consistent(folder: str | Path) -> bool:
    """Whether a model folder holds a training state, so a run resumes from it exactly."""
    return (Path(folder) / TRAINING_STATE_FILE).is_file()


class SaveBestModel(BaseCallback):
    """On a new best evaluation, keep that model in ``folder`` (with ``best_eval`` in its meta).

    PPO can get worse with more training, and the best evaluated policy is
    the one to use (SB3's ``EvalCallback`` keeps ``best_model`` for this).
    Child of an :class:`~hppo.rl.train_evaluation.EvalCallback` (``callback_on_new_best``).
    """

    def __init__(self, folder: str | Path, meta: dict[str, Any]) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.meta = dict(meta)

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback), "SaveBestModel is an EvalCallback's child"
        save_model_aside(self.folder, self.model, {**self.meta, "best_eval": self.parent.last_eval})
        return True
