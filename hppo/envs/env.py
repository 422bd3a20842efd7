"""The single Gymnasium environment: :class:`EpisodeBatch` with one copy."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from hppo.disturbances import Disturbance, make_disturbance
from hppo.envs.core import EpisodeBatch, make_spaces
from hppo.envs.tasks import END_REASONS, Task, TaskSpec
from hppo.estimation import Estimator
from hppo.plants import Plant, make_plant


def build_parts(
    plant: str | Plant[Any],
    task: str | TaskSpec,
    action: str | None,
    preset: str,
    plant_overrides: dict[str, Any] | None,
    task_options: dict[str, Any] | None,
    disturbance: str | Disturbance,
    disturbance_options: dict[str, Any] | None,
) -> tuple[Plant[Any], Task, Disturbance]:
    """Turn names or ready objects into a plant, a task and a disturbance."""
    p = plant if isinstance(plant, Plant) else make_plant(plant, preset, **(plant_overrides or {}))
    if isinstance(task, TaskSpec):
        spec = task
    else:
        opts = dict(task_options or {})
        if action is not None:
            opts["action"] = action
        spec = TaskSpec(name=task, **opts)  # type: ignore[arg-type]
    d = (
        disturbance
        if isinstance(disturbance, Disturbance)
        else make_disturbance(disturbance, **(disturbance_options or {}))
    )
    return p, Task(p, spec), d


class HppoEnv(gym.Env[np.ndarray, Any]):
    """Swing up and/or balance a cart–pole or an acrobot.

    ## Description
    A cart–pole (a pole on a cart pushed by a horizontal force) or an acrobot
    (two links, passive shoulder, torque at the elbow), simulated with the
    plant models of :mod:`hppo.plants`.  Angles are 0 hanging down and
    counter-clockwise positive; upright is ``pi`` (acrobot: ``(pi, 0)``).
    One of three tasks (:mod:`hppo.envs.tasks`): ``balance`` (keep it
    upright), ``swingup`` (reach upright once) and ``swingup_balance``
    (swing up, then hold upright to the end of the episode).

    ## Action Space
    ``continuous``: ``Box(-1, 1, (1,), float32)``, scaled to the force/torque
    limit ``plant.input_limit`` (paper preset: 20 N for the cart–pole, 10 N m
    for the acrobot); non-finite actions count as 0, others are clipped to
    [-1, 1].  ``discrete``: cart–pole ``Discrete(2)`` (push left, push right
    with the full limit), acrobot ``Discrete(3)`` (-limit, 0, +limit).

    ## Observation Space
    ``Box(low, high, float32)`` of the *measured* state (sensor noise acts
    here, never on the true state), angles as their cosine and sine.  Min
    and Max are the space's bounds: every entry is clipped to
    +-``OBS_BOUND`` (:mod:`hppo.envs.core`), which cosines and sines (always
    in [-1, 1]) never reach, and rates only if the simulation diverges.

    Cart–pole, shape (5,):

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | x (cart position [m]) | -1e6 | 1e6 |
    | 1 | x_dot (cart velocity [m/s]) | -1e6 | 1e6 |
    | 2 | cos_theta (cosine of the pole angle) | -1e6 | 1e6 |
    | 3 | sin_theta (sine of the pole angle) | -1e6 | 1e6 |
    | 4 | theta_dot (pole angular velocity [rad/s]) | -1e6 | 1e6 |

    Acrobot, shape (6,):

    | Num | Observation | Min | Max |
    |-----|-------------|-----|-----|
    | 0 | cos_theta1 (cosine of the shoulder angle) | -1e6 | 1e6 |
    | 1 | sin_theta1 (sine of the shoulder angle) | -1e6 | 1e6 |
    | 2 | cos_theta2 (cosine of the elbow angle, relative to link 1) | -1e6 | 1e6 |
    | 3 | sin_theta2 (sine of the elbow angle) | -1e6 | 1e6 |
    | 4 | theta1_dot (shoulder angular velocity [rad/s]) | -1e6 | 1e6 |
    | 5 | theta2_dot (elbow angular velocity [rad/s]) | -1e6 | 1e6 |

    ## Rewards
    ``balance``: +1 per step.  ``swingup`` and ``swingup_balance``: the
    paper's acrobot reward (eq. 15) with its sign fixed, and a documented
    cart–pole reward near [0, 1.1] per step, both with a bonus near upright;
    the formulas are in :mod:`hppo.envs.tasks`.  A step that diverges earns 0.

    ## Starting State
    Upright (``balance``) or hanging (swing-up tasks), plus
    ``U(-start_spread, start_spread)`` on every state channel (``task_options``,
    default 0.05); ``reset(options={"state": x0})`` starts from ``x0``.

    ## Episode End
    Terminated: an angle error beyond ``angle_limit`` (balance, default
    12 deg), the cart beyond ``track_limit`` (cart–pole, any task), the
    verticality reaching ``swingup_verticality`` (swingup), or a state that
    diverged, not finite or beyond ``DIVERGENCE_BOUND`` (1e6, end reason
    ``diverged``; the row keeps its last state within the bound).  Truncated: the episode's
    ``duration`` elapsed (default 10 s, 20 s for ``swingup_balance``).
    ``info["end_reason"]`` says which (:data:`hppo.envs.tasks.END_REASONS`),
    and ``info["is_success"]`` whether the task's bar was met.

    ## Arguments
    ``gymnasium.make("hppo/AcrobotSwingUpBalance-v0", preset="paper",
    plant_overrides={...}, task_options={...}, disturbance="impulse",
    disturbance_options={...}, render_mode="rgb_array")``.

    Parameters
    ----------
    plant : {"cartpole", "acrobot"} or Plant
        The plant by name (built from ``preset`` and ``plant_overrides``) or
        a ready one.
    task : {"balance", "swingup", "swingup_balance"} or TaskSpec
    action : {"continuous", "discrete"}, optional
        Overrides the task's action space.
    preset : str
        The plant's preset (``paper``, ``gymnasium``; acrobot also ``spong1994``, ``realaigym``).
    plant_overrides : dict, optional
        Plant settings or parameter fields, e.g. ``{"dt": 0.02, "pole_mass": 0.2}``.
    task_options : dict, optional
        :class:`~hppo.envs.tasks.TaskSpec` fields, e.g. ``{"duration": 5.0}``.
    disturbance : str or Disturbance
        ``none``, ``impulse``, ``sensor_noise``, ... (:mod:`hppo.disturbances`).
    disturbance_options : dict, optional
    render_mode : {"rgb_array"}, optional
    estimator : Estimator, optional
        Observations of its estimates instead of the measurements
        (:mod:`hppo.estimation`).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}  # noqa: RUF012

    def __init__(
        self,
        plant: str | Plant[Any] = "cartpole",
        task: str | TaskSpec = "swingup_balance",
        action: str | None = None,
        preset: str = "paper",
        plant_overrides: dict[str, Any] | None = None,
        task_options: dict[str, Any] | None = None,
        disturbance: str | Disturbance = "none",
        disturbance_options: dict[str, Any] | None = None,
        render_mode: str | None = None,
        estimator: Estimator | None = None,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']}, got {render_mode!r}"
            )
        p, t, d = build_parts(
            plant, task, action, preset, plant_overrides, task_options, disturbance,
            disturbance_options,
        )  # fmt: skip
        self.plant, self.task, self.disturbance = p, t, d
        self.batch = EpisodeBatch(p, t, d, 1, estimator)
        self.observation_space, self.action_space = make_spaces(p, t.spec.action)
        self.render_mode = render_mode
        self.metadata = {**self.metadata, "render_fps": round(1.0 / p.dt)}
        self._needs_reset = True

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Gymnasium's ``reset``, seeded by ``seed``; ``options={"state": x0}`` starts at ``x0``."""
        super().reset(seed=seed)
        self.batch.rngs = [self.np_random]
        state = None if options is None else options.get("state")
        self.batch.reset_rows(np.array([0]), None if state is None else np.asarray(state))
        self._needs_reset = False
        return self.batch.observe()[0], self.batch.row_info(0)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Gymnasium's ``step``: one control period; the last ``info`` has the episode's ending.

        The ending is ``info["end_reason"]`` and ``info["is_success"]``.

        Raises
        ------
        RuntimeError
            Before :meth:`reset`, and after an episode has ended.
        """
        if self._needs_reset:
            raise RuntimeError("call reset() before step(), and after an episode has ended")
        reward, terminated, truncated, reason, success = self.batch.step(np.asarray(action)[None])
        info = self.batch.row_info(0)
        done = bool(terminated[0] or truncated[0])
        if done:
            info["end_reason"] = END_REASONS[int(reason[0])]
            info["is_success"] = bool(success[0])
            self._needs_reset = True
        obs = self.batch.observe()[0]
        return obs, float(reward[0]), bool(terminated[0]), bool(truncated[0]), info

    def render(self) -> np.ndarray | None:  # type: ignore[override]
        """The frame as an RGB array (``render_mode="rgb_array"``), else a warning and None."""
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array'")
            return None
        from hppo.envs.rendering import render_frame

        return render_frame(self.plant, self.batch.x[0], self.batch.u[0], self.batch.t[0])
