"""Batched evaluation episodes with the record the metrics need.

:func:`simulate` runs ``N`` episodes as one
:class:`~hppo.envs.core.EpisodeBatch` (row ``i`` seeded with ``seed + i``,
exactly like the vector env) through the toolkit's one episode loop,
:func:`hppo.envs.rollout.run_episodes`, and keeps per sample what
:func:`hppo.evaluation.metrics.episode_metrics` needs (sampling convention:
see :mod:`hppo.envs.rollout`; samples after an episode's end are NaN).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from hppo.disturbances import Combined, Disturbance, Impulse
from hppo.envs.rollout import Trajectory, evaluation_batch, run_episodes, seed_rows
from hppo.envs.tasks import TaskSpec
from hppo.estimation import Estimator
from hppo.plants.base import Plant
from hppo.types import FloatArray


@dataclasses.dataclass
class EvalResult:
    """What :func:`simulate` recorded; ``n`` episodes, ``K = max_steps + 1`` samples.

    Attributes
    ----------
    dt : float
        Control period [s]; ``t = arange(K) * dt``.
    angle_errors : ndarray (n, K, n_angles)
        Wrapped angle errors from upright of the *true* state [rad].
    verticality : ndarray (n, K)
    u : ndarray (n, K)
        Applied input (after the actuator disturbance and saturation) over
        ``[t_k, t_k + dt)``; NaN from sample ``L`` on.
    cart_x : ndarray (n, K) or None
        Cart position [m] (cart–pole only).
    mode : ndarray (n, K)
        Controller mode used for ``u_k`` (NaN where unknown or after the end).
    steps : ndarray (n,) of int
        Episode lengths ``L`` in control steps.
    end_reason : ndarray (n,) of str
    success : ndarray (n,) of bool
    switched : bool
        The controller switches between sub-controllers (has ``n_switches``).
    impulse : (start, end) in s, or None
        The push window, if the disturbance has one.
    states : ndarray (record, K, 4)
        Full true states of the first ``record`` episodes (NaN after the end).
    seeds : ndarray (n,) of int
        Seed of each row (``seed + i``).
    state_names, angle_names : tuple of str
    """

    dt: float
    angle_errors: FloatArray
    verticality: FloatArray
    u: FloatArray
    cart_x: FloatArray | None
    mode: FloatArray
    steps: np.ndarray
    end_reason: np.ndarray
    success: np.ndarray
    switched: bool = False
    impulse: tuple[float, float] | None = None
    states: FloatArray = dataclasses.field(default_factory=lambda: np.zeros((0, 0, 4)))
    seeds: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros(0, dtype=np.int64))
    state_names: tuple[str, ...] = ()
    angle_names: tuple[str, ...] = ()

    @property
    def n(self) -> int:
        """Number of episodes."""
        return int(self.verticality.shape[0])

    @property
    def t(self) -> FloatArray:
        """Time of each sample, ``k dt`` [s], shape (K,)."""
        return np.arange(self.verticality.shape[1], dtype=np.float64) * self.dt

    @property
    def valid(self) -> np.ndarray:
        """(n, K) True for the samples ``0 .. L`` of each episode."""
        k = np.arange(self.verticality.shape[1])
        return k[None, :] <= np.asarray(self.steps)[:, None]  # type: ignore[no-any-return]


def find_impulse(disturbance: Disturbance) -> tuple[float, float] | None:
    """The push window ``(start, end)`` [s] of an impulse (also inside ``combined``)."""
    parts = disturbance.parts if isinstance(disturbance, Combined) else [disturbance]
    for p in parts:
        if isinstance(p, Impulse):
            return p.start, p.start + p.duration
    return None


def derived(plant: Plant[Any], traj: Trajectory) -> tuple[FloatArray, FloatArray,
                                                           FloatArray | None]:  # fmt: skip
    """The angle errors, verticality and (cart-pole) cart position of a trajectory's states.

    Angle errors (n, K, n_angles), verticality (n, K) and, for a cart-pole, the cart's
    position (n, K; a view of the trajectory), of the true states.
    """
    n, K, _ = traj.x.shape
    x = traj.x.reshape(-1, plant.n_state)
    err = plant.angle_errors(x).reshape(n, K, -1)
    vert = plant.verticality(x).reshape(n, K)
    return err, vert, traj.x[:, :, 0] if plant.name == "cartpole" else None


def recorded_values(plant: Plant[Any]) -> tuple[int, int]:
    """float64 values :func:`simulate` holds per sample at most.

    Of every episode (its trajectory's state, input and mode, and the angle errors and
    verticality :func:`derived` from it) and of each of the first ``record`` episodes (its
    full state, a copy).  What :mod:`hppo.runs.resources` counts before a run.
    """
    return plant.n_state + 2 + len(plant.angle_index) + 1, plant.n_state


def simulate(
    plant: Plant[Any],
    task_spec: TaskSpec,
    disturbance: Disturbance,
    controller: Any,
    *,
    episodes: int,
    seed: int,
    record: int = 3,
    start_states: FloatArray | None = None,
    estimator: Estimator | None = None,
    progress: Callable[[int], object] | None = None,
) -> EvalResult:
    """Run ``episodes`` episodes batched and record what the metrics need.

    Row ``i`` draws from ``gymnasium.utils.seeding.np_random(seed + i)``, so
    it reproduces a single :class:`~hppo.envs.env.HppoEnv` reset with
    ``seed=seed + i`` and stepped with the same controller.  The controller
    sees the *measured* observations (sensor noise), or the ``estimator``'s
    estimates from them; the record holds the *true* states.

    Parameters
    ----------
    plant : Plant
        The nominal plant (the controller's model).
    task_spec : TaskSpec
    disturbance : Disturbance
    controller : SB3-style policy
        Anything with ``predict(obs, state, episode_start, deterministic)``;
        a ``mode`` attribute (per row) is recorded when present.
    episodes : int
        Number of episodes ``N >= 1`` (one batch row each).
    seed : int
    record : int
        Full states are kept for the first ``record`` episodes.
    start_states : array_like (4,) or (N, 4), optional
        Start states instead of the task's draw (the disturbance's
        ``reset_rows`` still applies, e.g. ``random_init``).
    estimator : Estimator, optional
        Between the sensor and the controller (None: the measurements).
    progress : callable, optional
        ``progress(k)`` after every ``k`` control periods of the batch.
    """
    if record < 0:
        raise ValueError(f"record must be >= 0, got {record}")
    batch = evaluation_batch(plant, task_spec, disturbance, episodes, estimator)
    seed_rows(batch, seed, start_states)
    task = batch.task
    traj = Trajectory.empty(episodes, task.max_steps)
    ends = run_episodes(batch, controller, task.max_steps, trajectory=traj, progress=progress)
    err, vert, cart_x = derived(plant, traj)
    return EvalResult(
        dt=plant.dt,
        angle_errors=err,
        verticality=vert,
        u=traj.u,
        cart_x=cart_x,
        mode=traj.mode,
        steps=ends.steps,
        end_reason=ends.end_reasons,
        success=ends.success,
        switched=hasattr(controller, "n_switches"),
        impulse=find_impulse(disturbance),
        states=traj.x[: min(record, episodes)].copy(),
        seeds=seed + np.arange(episodes, dtype=np.int64),
        state_names=tuple(plant.state_names),
        angle_names=tuple(plant.state_names[i] for i in plant.angle_index),
    )
