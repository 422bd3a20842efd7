"""The model folders ``hppo train`` saves while it trains: checkpoints and the best model.

- :class:`Checkpointer`: every ``every`` steps, ``checkpoints/step_<N>/``
  (:func:`checkpoint_dir`), a model folder (:func:`hppo.rl.model_io.save_model`:
  ``policy.pt``, ``normalization.npz``, ``model_meta.json``), written aside and renamed
  into place; after an interruption, one counted at the last whole rollout
  (:meth:`Checkpointer.save_interrupted`).
- :func:`latest_checkpoint`: the checkpoint ``resume=`` reads.
- :class:`SaveBestModel`: on a new best evaluation (a child of
  :class:`~hppo.rl.train_evaluation.EvalCallback`), that model (``hppo train``: in ``best/``).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from hppo.rl.model_format import is_model_folder
from hppo.rl.model_io import save_model
from hppo.rl.train_evaluation import EvalCallback


class Checkpointer(BaseCallback):
    """Save a loadable model folder every ``every`` steps under ``folder/step_<N>``."""

    def __init__(self, folder: str | Path, every: int, meta: dict[str, Any]) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.every = int(every)
        self.meta = meta
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every if self.every > 0 else 0

    def _on_step(self) -> bool:
        if self.every > 0 and self.num_timesteps >= self._next:
            self._next += self.every
            self.save()
        return True

    def _on_rollout_start(self) -> None:
        self._rollout_start, self._collecting = self.model.num_timesteps, True

    def _on_rollout_end(self) -> None:
        self._collecting = False  # the rollout is complete: PPO's update follows

    def save(self) -> Path:
        """A checkpoint folder, whole or not at all: written aside, then renamed into place."""
        steps = self.model.num_timesteps  # also right when called outside on_step (Ctrl-C)
        final = checkpoint_dir(self.folder, steps)
        tmp = final.with_name(f".{final.name}.tmp")  # not step_*: never taken for a checkpoint
        if tmp.exists():
            shutil.rmtree(tmp)
        save_model(tmp, self.model, self.meta)
        if final.exists():  # the same step count saved again (a periodic save, then Ctrl-C)
            shutil.rmtree(final)
        tmp.rename(final)
        return final

    def save_interrupted(self) -> Path:
        """A checkpoint after an interruption, counted at the last whole rollout.

        Steps of a rollout still being collected never reached the weights, so
        the model's step count goes back to that rollout's start: a resumed run
        then ends on the same rollout boundary as an uninterrupted one.
        """
        if getattr(self, "_collecting", False):
            self.model.num_timesteps = self._rollout_start
        return self.save()


def checkpoint_dir(folder: str | Path, steps: int) -> Path:
    """The checkpoint folder of ``steps`` in ``folder``: ``step_<steps>`` (10 digits, padded)."""
    return Path(folder) / f"step_{int(steps):010d}"


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The ``checkpoints/step_<N>`` folder with the most steps in a run folder, if any."""
    ck = sorted(p for p in (Path(run_dir) / "checkpoints").glob("step_*") if is_model_folder(p))
    return ck[-1] if ck else None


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
        save_model(self.folder, self.model, {**self.meta, "best_eval": self.parent.last_eval})
        return True
