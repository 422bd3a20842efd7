"""A trained SB3 PPO as a :class:`~hppo.controllers.base.Controller`, and loading it.

A saved model is a folder with

- ``model.zip``: the SB3 PPO (``PPO.save``);
- ``vecnormalize.pkl``: its VecNormalize observation statistics (if used);
- ``model_meta.json``: what it was trained on (plant name, preset and
  ``plant.describe()``, task, action space, observation size, hppo version,
  controller, PPO settings, the config, steps).

:func:`check_fits` refuses a model that does not fit the plant, the action
space or the observation size it is asked to drive, with a
:class:`ModelMismatch` that says both (``hppo.experiments.builders.load_controller``
builds the PPO or the hybrid from a folder and turns it into a config error).
A different preset or task is allowed (and is recorded in
``PPOController.meta``): a policy trained on one preset, evaluated on
another, is a robustness test.
"""

from __future__ import annotations

import json
import pickle
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from stable_baselines3 import PPO

from hppo.controllers.base import Controller
from hppo.envs.core import DISCRETE_INPUTS
from hppo.envs.tasks import TaskSpec
from hppo.plants.base import Plant
from hppo.types import FloatArray

MODEL_FILE = "model.zip"
NORM_FILE = "vecnormalize.pkl"
META_FILE = "model_meta.json"


class ModelMismatch(ValueError):
    """A trained model cannot drive the plant or action space it is asked to."""


def model_folder(model_path: str | Path) -> Path:
    """The folder holding ``model.zip`` for a path to the .zip or to a run folder."""
    p = Path(model_path).expanduser()
    if p.is_file() and p.suffix == ".zip":
        return p.parent
    if (p / MODEL_FILE).is_file():
        return p
    if p.with_suffix(".zip").is_file():
        return p.parent
    raise FileNotFoundError(
        f"no trained model at {str(model_path)!r}: give the model.zip or a run folder containing "
        f"{MODEL_FILE} (written by `hppo train`)"
    )


def read_meta(folder: str | Path) -> dict[str, Any]:
    f = Path(folder) / META_FILE
    if not f.is_file():
        return {}
    return json.loads(f.read_text())  # type: ignore[no-any-return]


class PPOController(Controller):
    """A trained PPO policy behind the ``predict`` contract.

    ``predict`` takes *raw* observations (as the env emits them), normalises
    them with the training statistics, and returns normalised continuous
    inputs in [-1, 1] of shape (n, 1); a discrete policy's actions are mapped
    to their inputs (cart–pole -1, +1; acrobot -1, 0, +1), which drive the
    plant exactly as the discrete env would.  :meth:`predict_native` returns
    the policy's own actions (indices for a discrete policy), for stepping
    the env it was trained in.

    Parameters
    ----------
    plant : Plant
    model : PPO
    obs_norm : VecNormalize-like, optional
        Anything with ``normalize_obs(obs)``; None = no normalisation.
    action : {"continuous", "discrete"}
        The action space the model was trained with.
    meta : dict, optional
    """

    action_kinds: ClassVar[tuple[str, ...]] = ("continuous", "discrete")
    name: ClassVar[str] = "ppo"

    def __init__(
        self,
        plant: Plant[Any],
        model: PPO,
        obs_norm: Any = None,
        action: str = "continuous",
        meta: dict[str, Any] | None = None,
    ) -> None:
        super().__init__(plant)
        self.model = model
        self.obs_norm = obs_norm
        self.action = action
        self.meta = dict(meta or {})
        self._fractions = np.asarray(DISCRETE_INPUTS[plant.name], dtype=np.float64)
        #: the policy acts every ``action_repeat`` control periods, as in training
        self.action_repeat = int(self.meta.get("action_repeat") or 1)
        self._held = np.zeros((0, 1), dtype=np.float32)
        self._count = np.zeros(0, dtype=np.int64)

    def reset_rows(self, rows: np.ndarray) -> None:
        if self._count.shape[0] != self.n:
            self._count = np.zeros(self.n, dtype=np.int64)
            self._held = np.zeros((self.n, 1), dtype=np.float32)
        self._count[rows] = 0

    @classmethod
    def from_folder(cls, plant: Plant[Any], folder: str | Path) -> PPOController:
        folder = model_folder(folder)
        meta = read_meta(folder)
        model = PPO.load(folder / MODEL_FILE, device="cpu")
        norm = None
        if (folder / NORM_FILE).is_file():
            with (folder / NORM_FILE).open("rb") as f:
                norm = pickle.load(f)  # VecNormalize without its venv
        action = meta.get("action") or (
            "discrete" if model.action_space.__class__.__name__ == "Discrete" else "continuous"
        )
        return cls(plant, model, norm, action, meta)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        o = np.atleast_2d(np.asarray(obs, dtype=np.float32))
        if self.obs_norm is None or not getattr(self.obs_norm, "norm_obs", True):
            return o
        return np.asarray(self.obs_norm.normalize_obs(o), dtype=np.float32)

    def predict_native(self, observation: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The model's own actions for raw observations (discrete: indices)."""
        a, _ = self.model.predict(self.normalize(observation), deterministic=deterministic)
        return np.asarray(a)

    def to_inputs(self, actions: np.ndarray, n: int) -> np.ndarray:
        """Native actions -> normalised continuous inputs (n, 1) float32."""
        if self.action == "discrete":
            a = self._fractions[np.asarray(actions).reshape(n).astype(np.int64)]
        else:
            a = np.clip(np.asarray(actions, dtype=np.float64).reshape(n), -1.0, 1.0)
        return np.where(np.isfinite(a), a, 0.0).astype(np.float32).reshape(n, 1)

    def predict(
        self,
        observation: FloatArray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        obs = np.atleast_2d(np.asarray(observation))
        n = self.start_episodes(obs.shape[0], episode_start)
        if self.action_repeat == 1:
            return self.to_inputs(self.predict_native(obs, deterministic), n), None
        fresh = self._count == 0  # a new block starts: take the policy's new action
        # inside every row's block a deterministic policy's output is not used: skip it
        # (the whole batch is evaluated when any row starts one, so the numbers do not
        # depend on which rows do)
        if fresh.any() or not deterministic:
            a = self.to_inputs(self.predict_native(obs, deterministic), n)
            self._held[fresh] = a[fresh]
        self._count = (self._count + 1) % self.action_repeat
        return self._held.copy(), None

    def control(self, x: FloatArray) -> FloatArray:
        """Physical input for true states ``x`` (observed without noise)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        a, _ = self.predict(self.plant.observe(x).astype(np.float32))
        return a.reshape(-1).astype(np.float64) * self.plant.input_limit  # type: ignore[no-any-return]

    def describe(self) -> dict[str, Any]:
        keys = ("plant", "preset", "task", "action", "controller", "ppo", "num_timesteps")
        return {"controller": self.name, **{k: self.meta.get(k) for k in keys}}


def check_fits(meta: dict[str, Any], plant: Plant[Any], task_spec: TaskSpec, where: str) -> None:
    """Raise ModelMismatch if a model trained per ``meta`` cannot drive ``plant``, ``task_spec``."""
    obs_dim = len(plant.observe(plant.hanging)[0])
    trained = (
        f"plant={meta.get('plant')} (preset {meta.get('preset')}), task={meta.get('task')}, "
        f"action={meta.get('action')}, obs_dim={meta.get('obs_dim')}"
    )
    asked = (
        f"plant={plant.name} (preset {plant.preset}), task={task_spec.name}, "
        f"action={task_spec.action}, obs_dim={obs_dim}"
    )
    bad = []
    if meta.get("plant") not in (None, plant.name):
        bad.append("plant")
    if meta.get("action") not in (None, task_spec.action):
        bad.append("action space")
    if meta.get("obs_dim") not in (None, obs_dim):
        bad.append("observation size")
    if bad:
        raise ModelMismatch(
            f"model {where} does not fit ({', '.join(bad)}): it was trained on {trained}; "
            f"asked to drive {asked}"
        )
