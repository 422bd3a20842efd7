"""Tasks over a plant: start states, rewards, termination and success, batched.

Three tasks, each for both plants; the observation and action spaces are
the env's (:class:`hppo.envs.env.HppoEnv`).

## Description
- ``balance``: keep the pole (acrobot: both links) upright.
- ``swingup``: bring it from hanging to upright once.
- ``swingup_balance``: swing up, then hold upright for the rest of a long
  episode.

## Starting State
Upright (``balance``) or hanging (``swingup``, ``swingup_balance``), plus
``U(-start_spread, start_spread)`` on every state channel (default 0.05, as
CartPole-v1).

## Rewards
``balance``: +1 per step.  ``swingup`` and ``swingup_balance``:

- acrobot (paper eq. 15 with the sign fixed):
  ``r = -(a1 (1 + cos th1) + a2 wrap(th2)^2 + a3 th1_dot^2 + a4 th2_dot^2)``
  plus ``upright_bonus`` (0.1) when ``|th1 - pi| < 5 deg``, minus
  ``acrobot_effort_weight (u / u_max)^2`` (ours; 0 by default, as published);
  the pendubot's default weight is 2 (:data:`hppo.task_spec.PLANT_EFFORT_WEIGHT`);
- pendubot (ours): the acrobot's with the tip's height for link 1's, ``a1 (1 - v)`` (``v``
  the verticality, 1 upright, -1 hanging), and the bonus only with both angle errors below
  5 deg: with the torque on the shoulder, raising link 1 alone (link 2 hanging) would earn
  the acrobot's height term and bonus in full;
- cart–pole (ours): ``r = (1 + v)/2 - c_x (x / x_max)^2 - c_w th_dot^2 - c_u (u / u_max)^2``
  plus the same bonus when ``|theta - pi| < 5 deg``; ``v = -cos th`` is the
  verticality, so ``r`` lies near [0, 1.1] and leaving the track (which ends
  the episode) forfeits all later reward.

With ``rate_cap`` (default None: no cap, as above) each squared rate counts up to ``rate_cap^2``
(``min(th_dot^2, rate_cap^2)``), so an episode whose joint runs away (negative friction
spinning it up) costs a bounded amount.

A step whose state diverges (see Episode End) or whose reward is not finite earns 0.

## Episode End
Terminated: ``balance`` when an angle error exceeds ``angle_limit``;
``swingup`` (with success) once the verticality reaches
``swingup_verticality``; the cart–pole in any task when the cart leaves the
track (``|x| > track_limit``); every task (reason ``diverged``) if a state
channel becomes NaN, infinite or larger than :data:`DIVERGENCE_BOUND` in
magnitude (1e6: a rate of 1e6 rad/s, a cart 1000 km away), the row keeping
the last state within it, so nothing after the divergence enters a metric.
Truncated: after ``duration`` (default 10 s; 20 s for ``swingup_balance``).
Success: ``balance`` truncated, not terminated; ``swingup`` swung up;
``swingup_balance`` truncated with every angle error below
``success_angle`` (and the cart inside the track) over the last
``hold_window`` seconds.

## Arguments
:class:`TaskSpec` (``task_options`` of the env), defined with the task names in
:mod:`hppo.task_spec` (without numba) and re-exported here.

The per-step functions (reward, end reason, the success check, verticality)
are one compiled loop over the batch, :func:`evaluate_rows`, reading the
task's settings by name from its :class:`TaskConstants`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.plants import kernels
from hppo.plants.base import Plant
from hppo.task_spec import (  # noqa: F401  (re-exported: hppo.envs.tasks.TaskSpec, ...)
    ACTIONS,
    ANGLE_LIMIT,
    BALANCE,
    DIVERGED,
    DIVERGENCE_BOUND,
    END_REASONS,
    RUNNING,
    SWINGUP,
    SWINGUP_BALANCE,
    SWUNG_UP,
    TASKS,
    TIME_LIMIT,
    TRACK_LIMIT,
    TaskSpec,
)
from hppo.types import FloatArray
from hppo.validation import INT64_MAX

_BONUS_ANGLE = float(np.deg2rad(5.0))


class TaskConstants(NamedTuple):
    """A task on a plant as the compiled episode code reads it (SI units, angles in rad).

    :attr:`Task.constants`; passed to compiled code as ``tuple(constants)``
    (see :mod:`hppo.plants.kernels`).
    """

    #: :data:`BALANCE`, :data:`SWINGUP` or :data:`SWINGUP_BALANCE`
    task: int
    #: control periods per episode (then truncated)
    max_steps: int
    #: swingup_balance: the success window starts here [s]
    hold_from: float
    #: cart-pole: |x| beyond this ends the episode (inf for the acrobot) [m]
    track_limit: float
    #: the plant's input limit (inputs are clipped to it)
    input_limit: float
    #: balance: an angle error beyond this ends the episode
    angle_limit: float
    #: swingup_balance: every angle error below this counts as holding
    success_angle: float
    #: swingup: success (and end) at this verticality
    swingup_verticality: float
    #: reward bonus per step with the first angle error below ``bonus_angle``
    upright_bonus: float
    bonus_angle: float
    #: cart-pole swing-up reward weights c_x, c_w, c_u (position, rate, effort)
    cart_position_weight: float
    cart_rate_weight: float
    cart_effort_weight: float
    #: acrobot swing-up reward weights a1..a4 (height, elbow angle, rate 1, rate 2)
    acrobot_height_weight: float
    acrobot_elbow_weight: float
    acrobot_rate1_weight: float
    acrobot_rate2_weight: float
    #: acrobot and pendubot effort weight (minus it times (u / u_max)^2)
    acrobot_effort_weight: float
    #: the swing-up rewards count each squared rate up to this squared [(rad/s)^2]
    rate_cap_squared: float
    #: start states: ``start + U(-start_spread, start_spread)`` on every channel
    start_spread: float
    start: tuple[float, float, float, float]


class Task:
    """A task bound to a plant: the batched functions an episode needs."""

    def __init__(self, plant: Plant[Any], spec: TaskSpec) -> None:
        self.plant = plant
        self.spec = spec
        self.max_steps = spec.max_steps(plant.dt)
        if self.max_steps > INT64_MAX:
            raise ValueError(
                f"task duration {spec.episode_time:g} s is {self.max_steps:.3g} control periods "
                f"of {plant.dt:g} s, more than an episode can count ({INT64_MAX}); use a "
                "shorter task.duration or a longer plant.dt"
            )
        self.hold_from = self.spec.episode_time - spec.hold_window
        if spec.name == "swingup_balance" and self.hold_from < 0:
            raise ValueError(
                f"task hold_window ({spec.hold_window} s) is longer than the episode "
                f"({spec.episode_time} s)"
            )
        self.track_limit = float(getattr(plant, "track_limit", np.inf))
        start = plant.upright if spec.name == "balance" else plant.hanging
        self._start = np.array(start, dtype=np.float64)
        self._start.flags.writeable = False
        cw, aw = spec.cartpole_weights, spec.acrobot_weights
        self.constants = TaskConstants(
            task=TASKS.index(spec.name),
            max_steps=self.max_steps,
            hold_from=self.hold_from,
            track_limit=self.track_limit,
            input_limit=plant.input_limit,
            angle_limit=float(np.deg2rad(spec.angle_limit)),
            success_angle=float(np.deg2rad(spec.success_angle)),
            swingup_verticality=float(spec.swingup_verticality),
            upright_bonus=float(spec.upright_bonus),
            bonus_angle=_BONUS_ANGLE,
            cart_position_weight=float(cw[0]),
            cart_rate_weight=float(cw[1]),
            cart_effort_weight=float(cw[2]),
            acrobot_height_weight=float(aw[0]),
            acrobot_elbow_weight=float(aw[1]),
            acrobot_rate1_weight=float(aw[2]),
            acrobot_rate2_weight=float(aw[3]),
            acrobot_effort_weight=spec.effort_weight(plant.name),
            rate_cap_squared=np.inf if spec.rate_cap is None else float(spec.rate_cap) ** 2,
            start_spread=float(spec.start_spread),
            start=(float(start[0]), float(start[1]), float(start[2]), float(start[3])),
        )

    @property
    def start_state(self) -> FloatArray:
        """The nominal start state (upright for balance, hanging otherwise), read-only."""
        return self._start

    def initial_states(self, rngs: Any) -> FloatArray:
        """One start state per generator, drawn as ``start + U(-spread, spread)``."""
        s = self.spec.start_spread
        x0 = np.zeros((len(rngs), 4))
        if s > 0:
            for k, r in enumerate(rngs):
                x0[k] = r.uniform(-s, s, size=4)
        x0 += self._start
        return x0

    def evaluate(
        self, x: FloatArray, u: FloatArray
    ) -> tuple[FloatArray, np.ndarray, np.ndarray, FloatArray]:
        """Reward, end reason, success check and verticality of every row, in one pass.

        ``x`` (n, 4): the states reached; ``u`` (n,): the inputs applied.
        Returns ``reward`` (n,), ``reason`` (n,) indices into END_REASONS (0 =
        none), ``holding`` (n,) whether each state meets the ``swingup_balance``
        bar, and the verticality (n,).
        """
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
        u = np.ascontiguousarray(np.asarray(u, dtype=np.float64).reshape(x.shape[0]))
        return evaluate_rows(self.plant.kernel, tuple(self.constants), x, u)  # type: ignore[no-any-return]

    def holding(self, x: FloatArray) -> np.ndarray:
        """Whether each state meets the success bar of ``swingup_balance``."""
        return self.evaluate(x, np.zeros(np.atleast_2d(x).shape[0]))[2]


class Evaluation(NamedTuple):
    """The task's verdict on one state (:func:`evaluate_row`)."""

    reward: float
    #: index into END_REASONS (:data:`RUNNING`: the episode goes on)
    reason: int
    #: whether the state meets the ``swingup_balance`` bar
    holding: bool
    verticality: float


@njit(cache=True, inline="always")
def evaluate_row(
    kind: int, c: TaskConstants, s0: float, s1: float, s2: float, s3: float, u: float
) -> Evaluation:  # pragma: no cover - compiled
    """Reward, end reason, success check and verticality of one state (:func:`evaluate_rows`)."""
    track = c.track_limit
    e1, e2, v = kernels.errors_and_verticality(kind, s0, s1, s2, s3)
    reason = RUNNING
    if kind == kernels.CARTPOLE and abs(s0) > track:
        reason = TRACK_LIMIT
    worst = max(abs(e1), abs(e2))
    if c.task == BALANCE:
        if reason == RUNNING and worst > c.angle_limit:
            reason = ANGLE_LIMIT
        reward = 1.0
    else:
        if c.task == SWINGUP and reason == RUNNING and v >= c.swingup_verticality:
            reason = SWUNG_UP
        up = abs(e1) if kind != kernels.PENDUBOT else max(abs(e1), abs(e2))
        b = c.upright_bonus if up < c.bonus_angle else 0.0
        if kind == kernels.CARTPOLE:
            reward = (
                0.5 * (1.0 + v)
                - c.cart_position_weight * (s0 / track) ** 2
                - c.cart_rate_weight * min(s3**2, c.rate_cap_squared)
            )
            reward = reward - c.cart_effort_weight * (u / c.input_limit) ** 2 + b
        else:
            height = 1.0 - v if kind == kernels.PENDUBOT else 1.0 + np.cos(s0)
            cost = (
                c.acrobot_height_weight * height
                + c.acrobot_elbow_weight * e2**2
                + c.acrobot_rate1_weight * min(s2**2, c.rate_cap_squared)
                + c.acrobot_rate2_weight * min(s3**2, c.rate_cap_squared)
                + c.acrobot_effort_weight * (u / c.input_limit) ** 2
            )
            reward = b - cost
    hold = worst < c.success_angle and (kind != kernels.CARTPOLE or abs(s0) <= track)
    return Evaluation(reward=reward, reason=reason, holding=hold, verticality=v)


@njit(cache=True)
def evaluate_rows(
    kind: int, constants: tuple[Any, ...], x: FloatArray, u: FloatArray
) -> tuple[FloatArray, np.ndarray, np.ndarray, FloatArray]:  # pragma: no cover - compiled
    """The batch loop behind :meth:`Task.evaluate` (see the module docstring for the formulas).

    ``kind``: the plant's kernel id; ``constants``: a :class:`TaskConstants`.
    """
    c = TaskConstants(*constants)
    n = x.shape[0]
    reward = np.empty(n)
    reason = np.zeros(n, dtype=np.int64)
    hold = np.empty(n, dtype=np.bool_)
    vert = np.empty(n)
    for i in range(n):
        ev = evaluate_row(kind, c, x[i, 0], x[i, 1], x[i, 2], x[i, 3], u[i])
        reward[i], reason[i], hold[i], vert[i] = ev.reward, ev.reason, ev.holding, ev.verticality
    return reward, reason, hold, vert
