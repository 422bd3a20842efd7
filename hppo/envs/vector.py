"""A Stable-Baselines3 ``VecEnv`` that steps all copies in one compiled call."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.utils import seeding
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from hppo.controllers.laws import held_law
from hppo.disturbances import Disturbance
from hppo.envs.core import EpisodeBatch, make_spaces
from hppo.envs.env import build_parts
from hppo.envs.plans import Control, control_of
from hppo.envs.stepping import END_STATE, EpisodeEnd
from hppo.envs.tasks import END_REASONS, TaskSpec
from hppo.estimation import Estimator
from hppo.plants import Plant
from hppo.validation import count

STEP_INFO: tuple[str, ...] = ("none", "verticality", "full")


class BatchedVecEnv(VecEnv):
    """``num_envs`` copies of an :class:`~hppo.envs.env.HppoEnv`, batched.

    Takes the same arguments as ``HppoEnv`` plus ``num_envs``.  Follows SB3's
    VecEnv contract: finished copies reset automatically, their last
    observation in ``info["terminal_observation"]``; a time-out sets
    ``info["TimeLimit.truncated"]``.  Copy ``i`` seeded with ``seed + i``
    (``seed()`` then ``reset()``) produces exactly what a single ``HppoEnv``
    reset with ``seed=seed + i`` produces.

    ``action_repeat = k`` holds each action for ``k`` control periods (the
    agent acts every ``k * dt`` seconds) and returns the summed reward; a copy
    whose episode ends inside the block stops there.

    ``step_info`` sets what the per-step ``info`` of a running copy holds:
    ``"none"`` (the default: an empty dict), ``"verticality"``, or
    ``"full"`` (``verticality``, ``state``, ``input``, ``time`` and
    ``max_verticality``, as :class:`~hppo.envs.env.HppoEnv` gives).  The
    info of a copy whose episode just ended is always full, with the keys
    above and ``max_verticality``, the episode's highest verticality (what
    hppo's training curves record).

    ``estimator``: observations are of its estimates (plant -> sensor ->
    estimator -> PPO; :class:`~hppo.envs.core.EpisodeBatch`).

    A step is one compiled call: without a disturbance (or one that only
    changes the plant's parameters) and without an estimator,
    :meth:`~hppo.envs.core.EpisodeBatch.step_restart` (the resets inside);
    otherwise the ``action_repeat`` periods with every hook, the sensor and
    the estimator, :meth:`~hppo.envs.core.EpisodeBatch.run_block`, then the
    resets.  A disturbance or estimator without a compiled form, or a
    subclass that changes a control period (``_inner_step``) without a
    compiled control (:attr:`control`), runs the periods one by one through
    Python, the hooks between them.
    """

    def __init__(
        self,
        num_envs: int = 1,
        plant: str | Plant[Any] = "cartpole",
        task: str | TaskSpec = "swingup_balance",
        action: str | None = None,
        preset: str = "paper",
        plant_overrides: dict[str, Any] | None = None,
        task_options: dict[str, Any] | None = None,
        disturbance: str | Disturbance = "none",
        disturbance_options: dict[str, Any] | None = None,
        render_mode: str | None = None,
        action_repeat: int = 1,
        step_info: str = "none",
        estimator: Estimator | None = None,
    ) -> None:
        if step_info not in STEP_INFO:
            raise ValueError(f"step_info must be one of {STEP_INFO}, got {step_info!r}")
        self.step_info = step_info
        self.full_info = step_info == "full"
        self.action_repeat = count("action_repeat", action_repeat)
        p, t, d = build_parts(
            plant, task, action, preset, plant_overrides, task_options, disturbance,
            disturbance_options,
        )  # fmt: skip
        self.plant, self.task, self.disturbance = p, t, d
        self.batch = EpisodeBatch(p, t, d, num_envs, estimator)
        self.render_mode = render_mode
        obs_space, act_space = make_spaces(p, t.spec.action)
        super().__init__(num_envs, obs_space, act_space)
        self._actions: np.ndarray | None = None
        self._rngs_seeded = False
        # one compiled call per step, unless a subclass changes what a period does
        self._compiled_step = type(self)._inner_step is BatchedVecEnv._inner_step
        #: what acts in each row in the compiled block (PPO's action, held); a subclass that
        #: changes a period sets its own, or None to run through Python
        self.control: Control | None = None
        if self._compiled_step and self.batch.compiled:
            self.control = control_of(held_law(), num_envs)

    # -- VecEnv API ----------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """SB3's ``reset``: every copy restarts, seeded as :meth:`seed` set (or on its generator).

        A copy not seeded again keeps its generator; ``options={"state": x0}`` starts it at
        ``x0``.
        """
        rngs = []
        for i, s in enumerate(self._seeds):
            if s is None and self._rngs_seeded:
                rngs.append(self.batch.rngs[i])
            else:
                rngs.append(seeding.np_random(s)[0])
        self.batch.rngs = rngs
        self._rngs_seeded = True
        rows = np.arange(self.num_envs)
        states = [o.get("state") for o in self._options]
        if any(s is not None for s in states):
            for i, s in enumerate(states):
                self.batch.reset_rows(np.array([i]), None if s is None else np.asarray(s))
        else:
            self.batch.reset_rows(rows)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = self.batch.infos()
        return self.batch.observe()

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions for :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        """SB3's ``step_wait``: ``action_repeat`` periods of every copy, in one compiled call.

        Through Python, period by period, when a part has no compiled form.

        Raises
        ------
        RuntimeError
            Without a :meth:`step_async` before.
        """
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None
        if self._compiled_step and self.batch.can_restart:
            return self._step_restart(actions)
        if self.control is not None and self.batch.compiled:
            out = self.batch.run_block(self.control, self.batch.normalized(actions),
                                       self.action_repeat)  # fmt: skip
            self.final_bonus = out.final_bonus
            return self._finish(out.reward, out.terminated, out.truncated, out.reason,
                                out.success)  # fmt: skip
        if self.action_repeat == 1:
            reward, terminated, truncated, reason, success = self._inner_step(actions, None, True)
        else:
            n = self.num_envs
            reward = np.zeros(n)
            terminated, truncated, success = (np.zeros(n, dtype=bool) for _ in range(3))
            reason = np.zeros(n, dtype=np.int64)
            active = np.ones(n, dtype=bool)
            for j in range(self.action_repeat):
                last = j == self.action_repeat - 1
                r, te, tr, rs, su = self._inner_step(actions, active, last)
                reward += r
                ended = te | tr
                terminated |= te
                truncated |= tr
                reason[ended] = rs[ended]
                success |= su
                active &= ~ended
                if not active.any():
                    break
        return self._finish(reward, terminated, truncated, reason, success)

    def _finish(self, reward: np.ndarray, terminated: np.ndarray, truncated: np.ndarray,
                reason: np.ndarray, success: np.ndarray) -> VecEnvStepReturn:  # fmt: skip
        """The step's infos, the episode ends and the resets, after its periods have run."""
        done = terminated | truncated
        infos = self._running_infos()
        obs = self.batch.observe()
        rows = np.flatnonzero(done)
        if rows.size:
            if not self.full_info:
                for i, info in zip(rows, self.batch.infos(rows)):
                    infos[i] = info
            for i in rows:
                infos[i]["terminal_observation"] = obs[i].copy()
                infos[i]["TimeLimit.truncated"] = bool(truncated[i])
                infos[i]["end_reason"] = END_REASONS[int(reason[i])]
                infos[i]["is_success"] = bool(success[i])
            self.batch.reset_rows(rows)
            obs[rows] = self.batch.observe(rows)
        return obs, reward.astype(np.float32), done, infos

    def _running_infos(self) -> list[dict[str, Any]]:
        if self.step_info == "none":
            return [{} for _ in range(self.num_envs)]
        return self.batch.infos(full=self.full_info)

    def _step_restart(self, actions: np.ndarray) -> VecEnvStepReturn:
        """``step_wait`` as one compiled call (:meth:`EpisodeBatch.step_restart`)."""
        obs, reward, done, rows, end_obs, ended = self.batch.step_restart(
            actions, self.action_repeat
        )
        infos = self._running_infos()
        for k, i in enumerate(rows.tolist()):
            e = EpisodeEnd._make(ended[k].tolist())
            infos[i] = {
                "state": ended[k, END_STATE], "verticality": e.verticality, "input": e.input,
                "time": e.time, "max_verticality": e.max_verticality,
                "terminal_observation": end_obs[k], "TimeLimit.truncated": e.truncated > 0,
                "end_reason": END_REASONS[int(e.reason)], "is_success": e.success > 0,
            }  # fmt: skip
        return obs, reward, done, infos

    def _inner_step(
        self, actions: np.ndarray, active: np.ndarray | None, last: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One control period of the batch (``last``: the block's final one)."""
        return self.batch.step(actions, active)

    def close(self) -> None:
        """Nothing to release."""
        pass

    def seed(self, seed: int | None = None) -> Sequence[int | None]:  # type: ignore[override]
        """Seed copy ``i`` with ``seed + i`` at the next :meth:`reset` (``seed`` None: random)."""
        if seed is None:
            seed = int(np.random.SeedSequence().generate_state(1)[0])
        self._seeds = [seed + i for i in range(self.num_envs)]
        return self._seeds

    def _indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """The batch's attribute ``attr_name`` once per copy of ``indices`` (one object has all)."""
        value = getattr(self, attr_name)
        return [value for _ in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set the batch's attribute ``attr_name`` (for every copy: one object holds them all)."""
        setattr(self, attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **kw: Any
    ) -> list[Any]:
        """The batch's method ``method_name`` called once; its result per copy of ``indices``."""
        out = getattr(self, method_name)(*method_args, **kw)
        return [out for _ in self._indices(indices)]

    def env_is_wrapped(
        self, wrapper_class: type[gym.Wrapper[Any, Any, Any, Any]], indices: VecEnvIndices = None
    ) -> list[bool]:
        """False for every copy: the copies are not Gymnasium envs, so none is wrapped."""
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """Each copy's current frame as an RGB array."""
        from hppo.envs.rendering import render_frame

        b = self.batch
        return [render_frame(self.plant, b.x[i], b.u[i], b.t[i]) for i in range(self.num_envs)]
