r"""Training PPO with the balancer in the loop: the hybrid as PPO's environment.

Design
------
:class:`HybridVecEnv` is a :class:`~hppo.envs.vector.BatchedVecEnv` in which
every row carries a *mode*, kept by the same
:class:`~hppo.controllers.switched.ModeTracker` as
:class:`~hppo.controllers.switched.SwitchedController` keeps it at
evaluation time:

1. When an observation :math:`o_k` is produced (reset or step), the switch
   rule updates the row's mode from the state in :math:`o_k` (measured, or the estimator's)
   (``ModeTracker.update(plant.state_from_obs(o_k))``, rows reset at an
   episode start).  The balancer's action for :math:`o_k` is computed then
   (``balancer.predict``, batched over all rows).
2. On ``step(a)`` the applied input is PPO's action in swing-up rows and the
   balancer's in balancing rows, ``u = where(mode, a_bal, a_ppo)``.  Discrete
   PPO actions are mapped to their normalised input (cart–pole: -1, +1;
   acrobot: -1, 0, +1), so the engine always runs with continuous inputs and
   the balancer can act with any force.
3. The episode carries on under the balancer until the task ends it, so the
   task's own reward, termination and ``is_success`` are those of the hybrid.
   PPO's action is *ignored* in balancing rows; from PPO's view the MDP has
   action-independent dynamics there, which leaves the policy gradient
   unbiased (those advantages average zero) and lets the critic learn the
   value of handing a state over.  The cost is that samples after the switch
   teach the actor nothing.

Reward shaping (``shaping=True``)
--------------------------------
The discounted return alone cannot tell PPO whether a hand-over was good: at
``gamma = 0.99`` and ``dt = 0.01 s`` the effective horizon is 1 s, but the
balancer may lose a poor hand-over 2–5 s later (the paper's acrobot).  So at
the step whose resulting state fires the switch (0 -> 1, not at an episode
start), PPO's reward gets

.. math::

    r_k \mathrel{+}= \frac{b}{H/2} \sum_{j=H/2}^{H}
        \mathbb{1}\big[\text{holding}(\hat x_{k+j})\big]

where :math:`\hat x` is a look-ahead rollout of the *balancer alone* on its
own nominal plant model from the true state at the switch, for ``lookahead``
seconds (``H`` steps, input saturated, no disturbance), and ``holding`` is the
task's success bar (every angle error below ``task.success_angle``, the cart
on the track).  So the bonus is the fraction of the second half of the
look-ahead in which the balancer holds the state: ~``b`` for a state inside
its region of attraction, 0 for one it drops.  A fall-back (1 -> 0, only
with non-latching rules) costs ``-b``, so chattering hand-overs cannot farm
bonuses.  The rollout is batched over the rows that switch in that step
(usually 0–2), at most once per episode per row with a latched rule.
``shaping=False`` is the paper's plain hand-over: the task's reward only.

Per-episode ``info`` at the end of an episode: ``switched`` (bool),
``switch_time`` (s of the first switch, NaN if none), ``n_switches``,
``shaping_bonus`` (total bonus of the episode).  Every step's info has
``hybrid_mode`` (0 swing-up, 1 balance).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

from hppo.controllers.base import Controller
from hppo.controllers.laws import HELD, held_law
from hppo.controllers.switched import ModeTracker
from hppo.controllers.switching import SwitchRule
from hppo.envs.core import DISCRETE_INPUTS
from hppo.envs.plans import control_of
from hppo.envs.vector import BatchedVecEnv
from hppo.types import FloatArray


class HybridVecEnv(BatchedVecEnv):
    """PPO swings up, ``balancer`` takes over when ``rule`` fires (see the module docs).

    Parameters
    ----------
    num_envs, plant, task, action, preset, plant_overrides, task_options,
    disturbance, disturbance_options, render_mode
        As :class:`~hppo.envs.vector.BatchedVecEnv`; the action space (what
        PPO outputs) follows ``task.action``.
    balancer : Controller
        Built for the same plant (its own model; e.g. the designed SMC).
    rule : SwitchRule
        ``update(x, balancing) -> balancing``, e.g. from ``make_switch``.
    shaping : bool
        Add the look-ahead hand-over bonus to PPO's reward.
    bonus : float
        ``b``: reward for a hand-over the balancer holds throughout the
        second half of the look-ahead (task reward units).
    lookahead : float
        Look-ahead horizon [s].
    """

    def __init__(
        self,
        num_envs: int = 1,
        *,
        balancer: Controller,
        rule: SwitchRule,
        shaping: bool = True,
        bonus: float = 10.0,
        lookahead: float = 2.0,
        **env_kw: Any,
    ) -> None:
        super().__init__(num_envs, **env_kw)
        self.modes = ModeTracker(rule, num_envs)
        if balancer.plant.name != self.plant.name:
            raise ValueError(
                f"balancer is built for {balancer.plant.name!r}, the env simulates "
                f"{self.plant.name!r}"
            )
        if not lookahead > 0:
            raise ValueError(f"lookahead must be > 0 s, got {lookahead}")
        self.balancer = balancer
        self.rule = rule
        self.shaping = bool(shaping)
        self.bonus = float(bonus)
        self.lookahead_steps = max(2, round(lookahead / self.plant.dt))
        self.ppo_discrete = self.batch.discrete
        self._fractions = np.asarray(DISCRETE_INPUTS[self.plant.name], dtype=np.float64)
        # the engine always receives normalised continuous inputs
        self.batch.discrete = False
        n = num_envs
        self.episode_bonus = np.zeros(n)
        self._a_bal = np.zeros(n)
        self._applied = np.zeros(n)  #: the last period's actions (the rule's hand-over)
        # the whole block compiled (hppo.envs.chain), when the balancer and the rule have
        # compiled forms (the toolkit's own do); else period by period in Python
        law, rule_of = balancer.law(), getattr(rule, "rule", None)
        if self.batch.compiled and law is not None and law.kind != HELD and callable(rule_of):
            self.control = control_of(
                held_law(), n, balancer=law, rule=rule_of(), modes=self.modes,
                shaping=(self.bonus, self.lookahead_steps) if self.shaping else None,
                episode_bonus=self.episode_bonus,
            )  # fmt: skip

    # -- modes ---------------------------------------------------------------------------
    @property
    def mode(self) -> np.ndarray:
        """Per row: True = the balancer acts."""
        return self.modes.mode.copy()

    @property
    def n_switches(self) -> np.ndarray:
        """Mode changes since each row's episode start."""
        return self.modes.n_switches.copy()

    @property
    def switch_time(self) -> np.ndarray:
        """Time [s] of each row's first switch to the balancer in its episode, NaN if none.

        The mode is updated once per control period from the episode start, so
        the tracker's step index of the switch is the batch's step count then.
        """
        first = self.modes.first_switch_step
        return np.where(first >= 0, first * self.plant.dt, np.nan)

    def _update_modes(
        self, obs: np.ndarray, start: np.ndarray, rows: np.ndarray | None = None
    ) -> np.ndarray:
        """Apply the rule to fresh observations; returns the change (+1 on, -1 off, 0).

        ``start`` (bool, n): rows at an episode start (reset first); ``rows``
        (bool, n): only these rows may change mode (default: all).
        """
        if start.any():
            self.modes.reset_rows(start)
            self.episode_bonus[start] = 0.0
        x = self.plant.state_from_obs(np.asarray(obs, dtype=np.float64))
        change = self.modes.update(x, rows)
        a, _ = self.balancer.predict(obs, None, start, True)
        self._a_bal = np.asarray(a, dtype=np.float64).reshape(self.num_envs)
        self.modes.hand_over(change, self._applied, self._a_bal, start)
        return change

    def lookahead_hold(self, x0: FloatArray) -> FloatArray:
        """Fraction of the second half of the look-ahead in which the balancer holds ``x0``.

        Rolls the balancer's control law on its own plant model (saturated,
        undisturbed) from states ``x0`` (m, 4); returns shape (m,).  This is a
        prediction inside the reward, not an evaluation, so it does not run
        through :func:`hppo.envs.rollout.run_episodes`: it steps true float64
        states with no sensor, no estimator and no task end.
        """
        bal = self.balancer
        model = bal.plant
        x = np.array(x0, dtype=np.float64, copy=True)
        H = self.lookahead_steps
        held = np.zeros(x.shape[0])
        with np.errstate(all="ignore"):
            for j in range(1, H + 1):
                u = np.clip(bal.control(x), -model.input_limit, model.input_limit)
                x = model.step(x, u.reshape(-1, 1))
                if j > H // 2:
                    ok = self.task.holding(x) & np.all(np.isfinite(x), axis=1)
                    held += ok
        return held / (H - H // 2)  # type: ignore[no-any-return]

    # -- VecEnv API ----------------------------------------------------------------------
    def reset(self) -> np.ndarray:
        """SB3's ``reset``, then each row's first mode from the rule (``info["hybrid_mode"]``)."""
        obs = super().reset()
        if self.control is not None:
            self.batch.start_control(self.control, np.arange(self.num_envs))
        else:
            self._update_modes(obs, np.ones(self.num_envs, dtype=bool))
        for i, info in enumerate(self.reset_infos):
            info["hybrid_mode"] = int(self.modes.mode[i])
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """PPO's actions as normalised inputs, kept for :meth:`step_wait`.

        Discrete: the fractions of the limit (:data:`~hppo.envs.core.DISCRETE_INPUTS`);
        continuous: clipped to [-1, 1].

        Raises
        ------
        ValueError
            For a discrete action out of range.
        """
        a = np.asarray(actions)
        if self.ppo_discrete:
            idx = a.reshape(self.num_envs).astype(np.int64)
            if np.any((idx < 0) | (idx >= len(self._fractions))):
                raise ValueError(f"discrete actions must be in 0..{len(self._fractions) - 1}")
            a_ppo = self._fractions[idx]
        else:
            a_ppo = np.clip(a.astype(np.float64).reshape(self.num_envs), -1.0, 1.0)
        super().step_async(a_ppo.reshape(self.num_envs, 1))

    def _inner_step(
        self, actions: np.ndarray, active: np.ndarray | None, last: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One control period: PPO's held action in swing-up rows, the balancer's in the others.

        Inside an action-repeat block (``not last``) the rule and the balancer
        see a fresh measurement after every period; the block's last
        measurement is handled by :meth:`step_wait`.
        """
        a_ppo = np.asarray(actions, dtype=np.float64).reshape(-1)
        u = np.where(self.modes.mode, self.modes.balancing_actions(self._a_bal), a_ppo)
        self._applied = u
        r, te, tr, reason, success = self.batch.step(u.reshape(self.num_envs, 1), active)
        if not last:
            going = ~(te | tr) if active is None else active & ~(te | tr)
            x_true = self.batch.x.copy()
            change = self._update_modes(self.batch.observe(), np.zeros_like(going), going)
            r = r + self._bonus(change, x_true, ~going)
        return r, te, tr, reason, success

    def _bonus(self, change: np.ndarray, x_true: FloatArray, done: np.ndarray) -> np.ndarray:
        """The shaping bonus for mode changes (see the module docs); zeros if shaping is off."""
        bonus = np.zeros(self.num_envs)
        if not self.shaping:
            return bonus
        on = np.flatnonzero((change > 0) & ~done)  # not a switch at an episode start
        if on.size:
            bonus[on] = self.bonus * self.lookahead_hold(x_true[on])
        bonus[change < 0] = -self.bonus
        self.episode_bonus += bonus
        return bonus

    def step_wait(self) -> VecEnvStepReturn:
        """SB3's ``step_wait`` with the hand-over: the rule's new modes and the shaping bonus.

        An ended episode's ``info`` also has ``switched``, ``switch_time``, ``n_switches`` and
        ``shaping_bonus``; every ``info`` has the row's ``hybrid_mode``.
        """
        obs, reward, done, infos = super().step_wait()
        done = np.asarray(done, dtype=bool)
        switch_time, n_switches = self.switch_time, self.modes.n_switches
        for i in np.flatnonzero(done):  # episode summaries, before the rows' state is reset
            infos[i]["switched"] = bool(np.isfinite(switch_time[i]))
            infos[i]["switch_time"] = float(switch_time[i])
            infos[i]["n_switches"] = int(n_switches[i])
            infos[i]["shaping_bonus"] = float(self.episode_bonus[i])
        if self.control is not None:  # the live rows decided in the block; the new ones now
            self.batch.start_control(self.control, np.flatnonzero(done))
            reward = (reward + self.final_bonus).astype(np.float32)
        else:
            x_true = self.batch.x.copy()
            change = self._update_modes(np.asarray(obs), done)
            reward = (reward + self._bonus(change, x_true, done)).astype(np.float32)
        for info, m in zip(infos, self.modes.mode.tolist()):
            info["hybrid_mode"] = int(m)
        return obs, reward, done, infos
