"""A trained PPO policy as a :class:`~hppo.controllers.base.Controller`.

:meth:`PPOController.from_folder` loads a saved model folder through
:func:`hppo.rl.model_io.load_policy` (``policy.pt``, ``normalization.npz``,
``model_meta.json``, read without unpickling anything; a legacy SB3
``model.zip`` only with ``trust_model=True``).

:func:`check_fits` refuses a model that cannot drive the plant, the action space or
the observation size it is asked to, and one trained on another preset, task,
estimator, control period or input limit unless ``controller.allow_mismatch=true``
(a policy trained on one preset, evaluated on another, is a robustness test; the
differences are recorded in ``PPOController.meta["mismatch"]``), with a
:class:`ModelMismatch` that names each difference
(``hppo.config.builders.load_controller`` builds the PPO or the hybrid from a
folder and turns it into a config error).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3.common.distributions import CategoricalDistribution, DiagGaussianDistribution
from stable_baselines3.common.policies import ActorCriticPolicy

from hppo.controllers import laws
from hppo.controllers.base import Controller
from hppo.envs.core import DISCRETE_INPUTS
from hppo.envs.tasks import TaskSpec
from hppo.plants.base import Plant
from hppo.rl.model_io import load_policy
from hppo.types import FloatArray


class ModelMismatch(ValueError):
    """A trained model cannot drive the plant or action space it is asked to."""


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
    model : SB3 policy or PPO
        Anything with SB3's ``predict(obs, deterministic=...)``.
    obs_norm : VecNormalize-like, optional
        Anything with ``normalize_obs(obs)`` (a VecNormalize, a
        :class:`~hppo.rl.vecnormalize_state.Normalization`); None = no normalisation.
    action : {"continuous", "discrete"}
        The action space the model was trained with.
    meta : dict, optional
    """

    action_kinds: ClassVar[tuple[str, ...]] = ("continuous", "discrete")
    name: ClassVar[str] = "ppo"

    def __init__(
        self,
        plant: Plant[Any],
        model: Any,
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
        """Restart the action-repeat blocks of ``rows`` (the buffers sized anew for a new batch)."""
        if self._count.shape[0] != self.n:
            self._count = np.zeros(self.n, dtype=np.int64)
            self._held = np.zeros((self.n, 1), dtype=np.float32)
        self._count[rows] = 0

    @classmethod
    def from_folder(
        cls, plant: Plant[Any], folder: str | Path, *, trust_model: bool = False
    ) -> PPOController:
        """The model saved in ``folder`` or a file in it (:func:`~hppo.rl.model_io.load_policy`).

        Raises :class:`~hppo.rl.model_format.ModelFileError` for a folder that cannot be
        loaded safely (a legacy one without ``trust_model``).
        """
        policy, norm, meta = load_policy(folder, trust_model=trust_model)
        discrete = isinstance(policy.action_space, spaces.Discrete)
        action = meta.get("action") or ("discrete" if discrete else "continuous")
        return cls(plant, policy, norm, action, meta)

    def normalize(self, obs: np.ndarray) -> np.ndarray:
        """Observations (n, d) float32 normalised as in training (as given without a normaliser)."""
        o = np.atleast_2d(np.asarray(obs, dtype=np.float32))
        if self.obs_norm is None or not getattr(self.obs_norm, "norm_obs", True):
            return o
        return np.asarray(self.obs_norm.normalize_obs(o), dtype=np.float32)

    def predict_native(self, observation: np.ndarray, deterministic: bool = True) -> np.ndarray:
        """The model's own actions for raw observations (discrete: indices)."""
        obs = self.normalize(observation)
        if deterministic:
            fast = deterministic_actions(self.model, obs)
            if fast is not None:
                return fast
        a, _ = self.model.predict(obs, deterministic=deterministic)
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
        """SB3-style call: normalised inputs (n, 1) float32, each held ``action_repeat`` calls."""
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

    def law(self) -> Any:
        """``HELD``: the compiled period holds the action :meth:`held_inputs` gives.

        Given once per block of ``action_repeat`` periods (:mod:`hppo.envs.chain`).
        """
        return laws.held_law()

    def held_inputs(self, observation: np.ndarray, deterministic: bool = True) -> FloatArray:
        """The normalised inputs (n,) of a new action for every row.

        What :meth:`predict` returns at a block's start.
        """
        obs = np.atleast_2d(np.asarray(observation))
        a = self.to_inputs(self.predict_native(obs, deterministic), obs.shape[0])
        return a.reshape(-1).astype(np.float64)

    def control(self, x: FloatArray) -> FloatArray:
        """Physical input for true states ``x`` (observed without noise)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        a, _ = self.predict(self.plant.observe(x).astype(np.float32))
        return a.reshape(-1).astype(np.float64) * self.plant.input_limit  # type: ignore[no-any-return]

    def describe(self) -> dict[str, Any]:
        """Name and the model's meta (plant, preset, task, action, PPO settings, steps)."""
        keys = ("plant", "preset", "task", "action", "controller", "ppo", "num_timesteps")
        out = {"controller": self.name, **{k: self.meta.get(k) for k in keys}}
        if self.meta.get("mismatch"):  # run on purpose where it was not trained
            out["mismatch"] = list(self.meta["mismatch"])
        return out


def deterministic_actions(model: Any, obs: np.ndarray) -> np.ndarray | None:
    """SB3's ``predict(obs, deterministic=True)`` for a batch, without its per-call overhead.

    The batch is (n, d) of normalised observations; None for a model it does not cover.

    The same torch operations in the same order as SB3's (the actor's features, its MLP
    and ``action_net``; a Gaussian's mean clipped to the action space, a categorical's
    most probable action), so the actions are bit-identical, in less than half the time:
    SB3 also switches every module to eval mode and builds the distribution object on
    each call, which is most of an evaluation's time for these small networks.
    """
    policy = getattr(model, "policy", model)
    if type(policy) is not ActorCriticPolicy or policy.squash_output:
        return None
    gaussian = type(policy.action_dist) is DiagGaussianDistribution
    if not (gaussian or type(policy.action_dist) is CategoricalDistribution):
        return None
    if policy.training:
        policy.set_training_mode(False)  # as SB3's predict does
    obs_space, act_space = policy.observation_space, policy.action_space
    with th.no_grad():
        x = th.as_tensor(np.asarray(obs).reshape((-1, *(obs_space.shape or ()))))
        features = policy.extract_features(x, policy.pi_features_extractor)
        assert isinstance(features, th.Tensor)  # a Box observation's flattened features
        z = policy.action_net(policy.mlp_extractor.forward_actor(features))
        if gaussian:
            assert isinstance(act_space, spaces.Box)
            a = z.numpy().reshape((-1, *act_space.shape))
            return np.clip(a, act_space.low, act_space.high)
        # torch's Categorical(logits=z).probs, then SB3's mode: argmax
        probs = th.softmax(z - z.logsumexp(dim=-1, keepdim=True), dim=-1)
        return np.asarray(th.argmax(probs, dim=1).numpy())


def _recorded(meta: dict[str, Any], *path: str) -> Any:
    """``meta[path[0]][path[1]]...``, or None where the model does not record it."""
    value: Any = meta
    for key in path:
        value = value.get(key) if isinstance(value, dict) else None
    return value


def check_fits(
    meta: dict[str, Any],
    plant: Plant[Any],
    task_spec: TaskSpec,
    where: str,
    *,
    estimator: str | None = None,
    allow_mismatch: bool = False,
    controller: str | None = None,
) -> list[str]:
    """Check that a model trained per ``meta`` is asked to drive what it was trained for.

    Two kinds of difference.  The plant, the action space and the observation size (and
    a model that does not record them) make it unable to run: always a
    :class:`ModelMismatch`.  The preset, the task, the estimator, the control period,
    the input limit and the controller it was trained in (``ppo`` alone or inside the
    ``hybrid``; ``controller`` None: not checked) let it run, wrongly unless on purpose
    (a robustness test): a ModelMismatch too, unless ``allow_mismatch``.

    Returns
    -------
    list of str
        The differences allowed (``"preset paper -> realaigym"``), for the record.

    Raises
    ------
    ModelMismatch
        One line naming each difference, what it was trained on and what it is asked.
    """
    obs_dim = len(plant.observe(plant.hanging)[0])
    fixed = [("plant", meta.get("plant"), plant.name),
             ("action space", meta.get("action"), task_spec.action),
             ("observation size", meta.get("obs_dim"), obs_dim)]  # fmt: skip
    # what the model was trained on, where it records it (an older model: None, not checked)
    trained_estimator = _recorded(meta, "config", "estimator", "name")
    loose = [("preset", meta.get("preset"), plant.preset),
             ("task", meta.get("task"), task_spec.name),
             ("estimator", trained_estimator, estimator),
             ("dt", _recorded(meta, "plant_describe", "dt"), plant.dt),
             ("input_limit", _recorded(meta, "plant_describe", "input_limit"),
              plant.input_limit),
             ("controller", meta.get("controller"), controller)]  # fmt: skip
    unknown = [name for name, was, _ in fixed if was is None]
    if unknown:
        raise ModelMismatch(
            f"model {where} does not record its {', '.join(unknown)}, so it cannot be checked "
            "against what it is asked to drive; retrain it with this version of hppo"
        )
    cannot = [f"{name} {was} -> {now}" for name, was, now in fixed if was != now]
    differ = [f"{name} {was} -> {now}" for name, was, now in loose
              if was is not None and now is not None and not _same(was, now)]  # fmt: skip
    if cannot:
        raise ModelMismatch(f"model {where} cannot drive this ({'; '.join(cannot)})")
    if differ and not allow_mismatch:
        as_trained = (f", run it as trained with estimator={trained_estimator}"
                      if trained_estimator is not None and trained_estimator != estimator
                      and estimator is not None else "")  # fmt: skip
        raise ModelMismatch(
            f"model {where} was trained on another {'; '.join(differ)}; train one for this"
            f"{as_trained}, or run it anyway with controller.allow_mismatch=true (a robustness "
            "test)"
        )
    return differ


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return bool(np.isclose(float(a), float(b), rtol=1e-12, atol=0.0))
    return bool(a == b)
