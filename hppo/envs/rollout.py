"""The episode loop: a batch of episodes driven by an SB3-style policy, the one copy of it.

:func:`run_episodes` steps an :class:`~hppo.envs.core.EpisodeBatch` with a
controller until every row's episode has ended, and returns how each ended
(:class:`EpisodeEnds`).  ``hppo evaluate``, ``hppo compare`` and ``hppo
robustness`` (:func:`hppo.evaluation.simulate.simulate`, which records what
the metrics need in a :class:`Trajectory`) and the evaluation during training
run their episodes through it.

Sampling convention (zero-order hold): sample ``k`` (``t_k = k dt``) holds
the true state ``x_k`` *before* the ``k``-th control period and the input
``u_k`` (and controller mode ``m_k``) applied over ``[t_k, t_k + dt)``.  An
episode that ended after ``L`` periods has states ``x_0 .. x_L`` and inputs
``u_0 .. u_{L-1}``.  A row whose episode has ended is not stepped again.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np
from gymnasium.utils import seeding

from hppo.disturbances.base import Disturbance
from hppo.envs.core import EpisodeBatch
from hppo.envs.plans import Plan, plan_of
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


@dataclasses.dataclass
class Trajectory:
    """Per-sample record of ``n`` episodes of at most ``K`` control periods.

    The sampling convention of the module docstring; NaN where an episode has no sample.

    Attributes
    ----------
    x : ndarray (n, K + 1, 4)
        True states: ``x[i, k]`` before period ``k``; ``x[i, L]`` the state episode ``i``
        ended in.
    u : ndarray (n, K + 1)
        The input applied over period ``k`` (after the actuator, within the limit); NaN
        from sample ``L`` on.
    mode : ndarray (n, K + 1)
        The controller's mode for ``u_k`` (0 swing-up / the only law, 1 balance; NaN if
        the controller has none, and from sample ``L`` on).
    """

    x: FloatArray
    u: FloatArray
    mode: FloatArray

    @classmethod
    def empty(cls, n: int, K: int) -> Trajectory:
        """An empty record (NaN) for ``n`` episodes of at most ``K`` periods."""
        return cls(x=np.full((n, K + 1, 4), np.nan), u=np.full((n, K + 1), np.nan),
                   mode=np.full((n, K + 1), np.nan))  # fmt: skip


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
    trajectory: Trajectory | None = None,
    deterministic: bool = True,
    progress: Callable[[int], object] | None = None,
    compiled: bool | None = None,
) -> EpisodeEnds:
    """Run the batch's current episodes (already reset) to their end.

    The whole control period runs compiled (:meth:`EpisodeBatch.run_block`) when the
    controller, the disturbance and the estimator have compiled forms: a classical
    controller's episodes in one call (in chunks, with ``progress``), a policy's (PPO,
    the hybrid) one call per decision, its action held over its ``action_repeat``
    periods.  Otherwise (or ``compiled=False``) period by period through Python, the
    reference the compiled path is tested against; both give the same numbers.  Rows
    whose episode has ended are no longer stepped: ``batch.x`` ends holding each row's
    last state.

    Parameters
    ----------
    batch : EpisodeBatch
        Reset by the caller (its rows' generators and start states set, e.g.
        by :func:`seed_rows`).
    controller : SB3-style policy
        ``predict(obs, state, episode_start, deterministic)`` on the
        *measured* observations; its ``mode`` attribute (per row), when it
        has one, goes to the trajectory.
    max_steps : int
        The task's time limit in control periods (every row has ended by then).
    trajectory : Trajectory, optional
        Filled with the episodes' samples.
    deterministic : bool
    progress : callable, optional
        ``progress(k)`` after every ``k`` control periods.
    compiled : bool, optional
        Force the path (True raises if the compiled one does not apply); None: compiled
        when it applies.
    """
    plan = None
    if compiled is not False and batch.compiled:
        plan = plan_of(controller, batch.n)
        if plan is not None and plan.policy is not None and not deterministic:
            plan = None  # a stochastic policy draws for every row every period
    if compiled and plan is None:
        raise ValueError(f"{type(controller).__name__} with this disturbance and estimator "
                         "has no compiled form")  # fmt: skip
    if plan is not None:
        return _run_compiled(batch, plan, max_steps, trajectory, deterministic, progress)
    return _run_python(batch, controller, max_steps, trajectory, deterministic, progress)


#: control periods per compiled call of a classical controller's episodes when a progress
#: callback is given (it is told after each)
PROGRESS_CHUNK = 250


def _ends(n: int, max_steps: int) -> EpisodeEnds:
    return EpisodeEnds(steps=np.full(n, max_steps, dtype=np.int64),
                       reason=np.full(n, END_REASONS.index("time_limit"), dtype=np.int64),
                       success=np.zeros(n, dtype=bool), returns=np.zeros(n),
                       max_verticality=np.full(n, np.nan))  # fmt: skip


def _run_compiled(
    batch: EpisodeBatch, plan: Plan, max_steps: int, trajectory: Trajectory | None,
    deterministic: bool, progress: Callable[[int], object] | None,
) -> EpisodeEnds:  # fmt: skip
    n = batch.n
    ends = _ends(n, max_steps)
    running = np.ones(n, dtype=bool)
    batch.start_control(plan.control, np.arange(n))
    chunk = plan.block or (PROGRESS_CHUNK if progress is not None else max_steps)
    held = np.zeros(n)
    k = 0
    while k < max_steps and running.any():
        periods = min(chunk, max_steps - k)
        if plan.policy is not None:
            held = plan.policy.held_inputs(batch.observe(), deterministic)
        out = batch.run_block(plan.control, held, periods, live=running, acc=ends.returns,
                              trajectory=trajectory)  # fmt: skip
        ended = running & (out.terminated | out.truncated)
        ends.steps[ended] = batch.steps[ended]
        ends.reason[ended] = out.reason[ended]
        ends.success[ended] = out.success[ended]
        ends.max_verticality[ended] = batch.max_vert[ended]
        running &= ~ended
        k += periods
        if progress is not None:
            progress(periods)
    _finish(batch, ends, running, max_steps, trajectory)
    return ends


def _finish(batch: EpisodeBatch, ends: EpisodeEnds, running: np.ndarray, max_steps: int,
            trajectory: Trajectory | None) -> None:  # fmt: skip
    """Rows still running at ``max_steps``: their highest verticality and last state."""
    ends.max_verticality[running] = batch.max_vert[running]
    if trajectory is not None and running.any():
        trajectory.x[running, max_steps] = batch.x[running]


def _run_python(
    batch: EpisodeBatch, controller: Any, max_steps: int, trajectory: Trajectory | None,
    deterministic: bool, progress: Callable[[int], object] | None,
) -> EpisodeEnds:  # fmt: skip
    n = batch.n
    ends = _ends(n, max_steps)
    running = np.ones(n, dtype=bool)
    has_mode = hasattr(controller, "mode")
    episode_start = np.ones(n, dtype=bool)
    for k in range(max_steps):
        if trajectory is not None:
            trajectory.x[running, k] = batch.x[running]
        obs = batch.observe()
        with np.errstate(all="ignore"):
            actions, _ = controller.predict(obs, None, episode_start, deterministic=deterministic)
        episode_start = np.zeros(n, dtype=bool)
        actions = np.array(actions, copy=True).reshape(n, -1)
        actions[~running] = 0  # ended rows: a valid action (index 0 if discrete), not recorded
        if trajectory is not None and has_mode:
            trajectory.mode[running, k] = np.asarray(controller.mode, dtype=np.float64)[running]
        reward, terminated, truncated, why, ok = batch.step(actions, running)
        ends.returns[running] += reward[running]
        if trajectory is not None:
            trajectory.u[running, k] = batch.u[running]
        ended = running & (terminated | truncated)
        ends.steps[ended] = k + 1
        ends.reason[ended] = why[ended]
        ends.success[ended] = ok[ended]
        ends.max_verticality[ended] = batch.max_vert[ended]
        running &= ~ended
        if trajectory is not None:
            trajectory.x[ended, k + 1] = batch.x[ended]  # the terminal state of rows that ended
        if progress is not None:
            progress(1)
        if not np.any(running):
            break
    _finish(batch, ends, running, max_steps, trajectory)
    return ends
