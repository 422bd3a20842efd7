"""The episode loop: a batch of episodes driven by an SB3-style policy, the one copy of it.

:func:`run_episodes` steps an :class:`~hppo.envs.core.EpisodeBatch` with a
controller until every row's episode has ended, and returns how each ended
(:class:`EpisodeEnds`).  ``hppo evaluate`` and ``hppo compare``
(:func:`hppo.experiments.simulate.simulate`, which records what the metrics
need through a :class:`Recorder`) and the evaluation during training run
their episodes through it.

Sampling convention (zero-order hold): sample ``k`` (``t_k = k dt``) holds
the true state ``x_k`` *before* the ``k``-th control period and the input
``u_k`` (and controller mode ``m_k``) applied over ``[t_k, t_k + dt)``.  An
episode that ended after ``L`` periods has states ``x_0 .. x_L`` and inputs
``u_0 .. u_{L-1}``.  Rows that have ended keep being stepped (their actions
zeroed) until every row has ended, but nothing after their end counts.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Protocol

import numpy as np
from gymnasium.utils import seeding

from hppo.disturbances.base import Disturbance
from hppo.envs.core import EpisodeBatch
from hppo.envs.tasks import END_REASONS, Task, TaskSpec
from hppo.estimation import Estimator
from hppo.plants.base import Plant
from hppo.types import FloatArray


def evaluation_batch(
    plant: Plant[Any], spec: TaskSpec, disturbance: Disturbance, episodes: int,
    estimator: Estimator | None = None,
) -> EpisodeBatch:  # fmt: skip
    """``episodes`` rows of the task for controllers' ``predict``, on continuous inputs.

    ``estimator``: between the sensor and the controller (see :class:`EpisodeBatch`).

    Every controller's ``predict`` returns the normalised input ``u / limit``
    (a discrete policy's push left/right is -1/+1), so the episodes run on
    the continuous input: the same physical forces as the discrete action space.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1, got {episodes}")
    task = Task(plant, dataclasses.replace(spec, action="continuous"))
    return EpisodeBatch(plant, task, disturbance, int(episodes), estimator)


def seed_rows(batch: EpisodeBatch, seed: int, start_states: FloatArray | None = None) -> None:
    """New episodes in every row, row ``i`` drawing from ``seeding.np_random(seed + i)``.

    So row ``i`` reproduces a single :class:`~hppo.envs.env.HppoEnv` reset with
    ``seed=seed + i``.  ``start_states`` (4,) or (n, 4) replace the task's draw
    (the disturbance's ``reset_rows`` still applies, e.g. ``random_init``).
    """
    batch.rngs = [seeding.np_random(seed + i)[0] for i in range(batch.n)]
    start = None if start_states is None else np.asarray(start_states, dtype=np.float64)
    batch.reset_rows(np.arange(batch.n), start)


class Recorder(Protocol):
    """What :func:`run_episodes` tells a recorder; ``live`` (n,) bool marks the rows concerned."""

    def state(self, k: int, batch: EpisodeBatch, live: np.ndarray) -> None:
        """Sample ``k``: the batch's true state ``x_k`` of the ``live`` rows."""

    def action(self, k: int, batch: EpisodeBatch, mode: np.ndarray | None,
               live: np.ndarray) -> None:  # fmt: skip
        """Period ``k`` has run: ``batch.u`` holds ``u_k``; ``mode`` the controller's ``m_k``."""


@dataclasses.dataclass
class EpisodeEnds:
    """How each of ``n`` episodes ended.

    Attributes
    ----------
    steps : ndarray (n,) of int
        Episode lengths ``L`` in control periods.
    reason : ndarray (n,) of int
        Index into :data:`hppo.envs.tasks.END_REASONS`.
    success : ndarray (n,) of bool
        The task's ``is_success`` at the end.
    returns : ndarray (n,)
        Sum of the task's rewards over the episode.
    max_verticality : ndarray (n,)
        Highest verticality of the episode (its start state included).
    """

    steps: np.ndarray
    reason: np.ndarray
    success: np.ndarray
    returns: FloatArray
    max_verticality: FloatArray

    @property
    def end_reasons(self) -> np.ndarray:
        """``reason`` as names."""
        return np.array([END_REASONS[int(r)] for r in self.reason])


def run_episodes(
    batch: EpisodeBatch,
    controller: Any,
    max_steps: int,
    *,
    recorder: Recorder | None = None,
    deterministic: bool = True,
) -> EpisodeEnds:
    """Run the batch's current episodes (already reset) to their end.

    Parameters
    ----------
    batch : EpisodeBatch
        Reset by the caller (its rows' generators and start states set, e.g.
        by :func:`seed_rows`).
    controller : SB3-style policy
        ``predict(obs, state, episode_start, deterministic)`` on the
        *measured* observations; its ``mode`` attribute (per row), when it
        has one, goes to the recorder.
    max_steps : int
        The task's time limit in control periods (every row has ended by then).
    recorder : Recorder, optional
    deterministic : bool
    """
    n = batch.n
    steps = np.full(n, max_steps, dtype=np.int64)
    reason = np.full(n, END_REASONS.index("time_limit"), dtype=np.int64)
    success = np.zeros(n, dtype=bool)
    returns = np.zeros(n)
    max_vert = np.full(n, np.nan)
    running = np.ones(n, dtype=bool)
    has_mode = hasattr(controller, "mode")
    episode_start = np.ones(n, dtype=bool)
    for k in range(max_steps):
        if recorder is not None:
            recorder.state(k, batch, running)
        obs = batch.observe()
        with np.errstate(all="ignore"):
            actions, _ = controller.predict(obs, None, episode_start, deterministic=deterministic)
        episode_start = np.zeros(n, dtype=bool)
        mode = np.asarray(controller.mode, dtype=np.float64).reshape(n) if has_mode else None
        actions = np.array(actions, copy=True).reshape(n, -1)
        actions[~running] = 0  # ended rows: a valid action (index 0 if discrete), not recorded
        reward, terminated, truncated, why, ok = batch.step(actions)
        returns[running] += reward[running]
        if recorder is not None:
            recorder.action(k, batch, mode, running)
        ended = running & (terminated | truncated)
        steps[ended] = k + 1
        reason[ended] = why[ended]
        success[ended] = ok[ended]
        max_vert[ended] = batch.max_vert[ended]
        running &= ~ended
        if recorder is not None:
            recorder.state(k + 1, batch, ended)  # the terminal state of rows that just ended
        if not np.any(running):
            break
    else:
        if recorder is not None:
            recorder.state(max_steps, batch, running)
        max_vert[running] = batch.max_vert[running]
    return EpisodeEnds(steps=steps, reason=reason, success=success, returns=returns,
                       max_verticality=max_vert)  # fmt: skip
