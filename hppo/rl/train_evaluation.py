"""Evaluating the policy while ``hppo train`` trains it.

- :class:`PolicyEvaluation`: deterministic episodes of the current policy with its
  observation statistics, through the toolkit's episode loop
  (:func:`hppo.envs.rollout.run_episodes`); :class:`MixedEvaluation`: several at once,
  one per scenario, their metrics averaged (and the worst scenario's success rate).
- :class:`EvalCallback`: at a few early points (``early``), then every ``eval_every``
  steps, an evaluation, logged as ``eval/...`` (:data:`hppo.rl.stopping.EVAL_METRICS`);
  its children
  :class:`~hppo.rl.checkpoints.SaveBestModel` (on a new best) and a stop rule of
  :mod:`hppo.rl.stop_rules` (after each evaluation), as SB3's
  ``EvalCallback(callback_on_new_best=..., callback_after_eval=...)``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EventCallback

from hppo.controllers.base import Controller
from hppo.controllers.switched import SwitchedController
from hppo.controllers.switching import SwitchRule
from hppo.disturbances.base import Disturbance
from hppo.envs.rollout import evaluation_batch, run_episodes, seed_rows
from hppo.envs.tasks import TaskSpec
from hppo.estimation import Estimator
from hppo.plants.base import Plant
from hppo.rl.policy import PPOController
from hppo.rl.stopping import EVAL_METRICS


class PolicyEvaluation:
    """Deterministic episodes of a policy under training, through the toolkit's episode loop.

    Each call runs ``episodes`` episodes batched with
    :func:`hppo.envs.rollout.run_episodes`, row ``i`` drawing from
    ``gymnasium.utils.seeding.np_random(seed + i)`` (so every evaluation sees
    the same starts, and a row reproduces a single env reset with
    ``seed=seed + i``).  The policy is the model as a
    :class:`~hppo.rl.policy.PPOController` (the model's current VecNormalize
    observation statistics, its action held for ``action_repeat`` control
    periods), inside :class:`~hppo.controllers.switched.SwitchedController`
    when a balancer and rule are given (the hybrid).

    The loop measures the state every control period, as ``hppo evaluate``
    does; :class:`~hppo.envs.vector.BatchedVecEnv` with ``action_repeat > 1``
    measures once per agent step, so under sensor noise the two draw
    different noise for PPO alone (the hybrid env measures every period).

    Parameters
    ----------
    plant : Plant
    spec : TaskSpec
        ``spec.action`` is the model's action space; the episodes run on the
        continuous input the policy's actions map to.
    disturbance : Disturbance
    episodes : int
        Number of episodes (>= 1), one batch row each.
    seed : int
    action_repeat : int
        Control periods per PPO action, as in training.
    balancer, rule : optional
        The hybrid's balancer and switch rule (both or neither).
    estimator : Estimator, optional
        Between the sensor and the policy, as in training.
    """

    def __init__(
        self,
        plant: Plant[Any],
        spec: TaskSpec,
        disturbance: Disturbance,
        episodes: int,
        seed: int,
        *,
        action_repeat: int = 1,
        balancer: Controller | None = None,
        rule: SwitchRule | None = None,
        estimator: Estimator | None = None,
    ) -> None:
        if (balancer is None) != (rule is None):
            raise ValueError("give both balancer and rule (the hybrid) or neither")
        self.plant = plant
        self.spec = spec
        self.seed = int(seed)
        self.action_repeat = int(action_repeat)
        self.balancer = balancer
        self.rule = rule
        self.batch = evaluation_batch(plant, spec, disturbance, int(episodes), estimator)

    @property
    def episodes(self) -> int:
        """Episodes per evaluation."""
        return int(self.batch.n)

    def controller(self, model: Any) -> Controller:
        """The policy of ``model`` (with its VecNormalize, if any) as the evaluated controller."""
        ppo = PPOController(self.plant, model, obs_norm=model.get_vec_normalize_env(),
                            action=self.spec.action,
                            meta={"action_repeat": self.action_repeat})  # fmt: skip
        if self.balancer is None or self.rule is None:
            return ppo
        return SwitchedController(self.plant, ppo, self.balancer, self.rule)

    def run(self, controller: Any) -> dict[str, float]:
        """The ``eval/...`` metrics of ``controller`` over the seeded episodes.

        ``eval/mean_length`` is in agent steps (``action_repeat`` control
        periods each, the last one possibly cut short by the episode's end);
        a switch counts if the controller's first switch to the balancer
        (``first_switch_step``) came before the episode ended;
        ``eval/min_success_rate`` is the success rate (one scenario: its worst is
        itself).
        """
        batch, n = self.batch, self.batch.n
        seed_rows(batch, self.seed)
        ends = run_episodes(batch, controller, batch.task.max_steps)
        first = getattr(controller, "first_switch_step", None)
        switched = np.zeros(n, bool) if first is None else (first >= 0) & (first < ends.steps)
        agent_steps = -(-ends.steps // self.action_repeat)
        success = float(np.mean(ends.success))
        return {
            "eval/mean_return": float(np.mean(ends.returns)),
            "eval/success_rate": success,
            "eval/min_success_rate": success,
            "eval/mean_length": float(np.mean(agent_steps)),
            "eval/max_verticality": float(np.mean(ends.max_verticality)),
            "eval/switch_rate": float(np.mean(switched)),
        }

    def __call__(self, model: Any) -> dict[str, float]:
        """Evaluate ``model``'s current deterministic policy."""
        return self.run(self.controller(model))


class MixedEvaluation:
    """Several :class:`PolicyEvaluation` at once, one per scenario; their metrics averaged.

    Returns every :data:`EVAL_METRICS` key as the mean over the scenarios
    (each scenario weighing the same: equal episode counts), except
    ``eval/min_success_rate``, the worst scenario's success rate, and
    ``eval/<scenario>/success_rate`` per scenario.  So the best model and a
    stop rule judge the policy on all of them at once, not on one lucky set
    of starts; ``stop_metric=eval/min_success_rate`` stops only once every
    scenario holds.
    """

    def __init__(self, evaluations: dict[str, PolicyEvaluation]) -> None:
        if not evaluations:
            raise ValueError("MixedEvaluation needs at least one scenario")
        self.evaluations = dict(evaluations)

    @property
    def episodes(self) -> int:
        """Episodes per evaluation, over all scenarios."""
        return sum(e.batch.n for e in self.evaluations.values())

    def __call__(self, model: Any) -> dict[str, float]:
        """Evaluate ``model`` in every scenario: mean metrics, the worst and each success rate."""
        per = {name: ev(model) for name, ev in self.evaluations.items()}
        out = {k: float(np.mean([m[k] for m in per.values()])) for k in EVAL_METRICS}
        out["eval/min_success_rate"] = min(m["eval/success_rate"] for m in per.values())
        for name, m in per.items():
            out[f"eval/{name}/success_rate"] = m["eval/success_rate"]
        return out


class EvalCallback(EventCallback):
    """Evaluate every ``eval_every`` steps and log ``eval/...``, as SB3's ``EvalCallback``.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(model) -> {metric: value}`` with the :data:`EVAL_METRICS`
        (e.g. a :class:`PolicyEvaluation`).
    eval_every : int
        Steps between evaluations; 0 = none during training (:meth:`evaluate`
        can still be called, e.g. after it).
    early : sequence of int
        Extra evaluations at these steps before the first of the ``eval_every`` grid
        (those below ``eval_every``), so that a curve that rises fast is resolved where
        it rises; ignored when ``eval_every`` is 0.
    callback_on_new_best : BaseCallback, optional
        Called (``on_step``) when an evaluation beats the best so far, by
        success rate, then mean return (e.g.
        :class:`~hppo.rl.checkpoints.SaveBestModel`).
    callback_after_eval : BaseCallback, optional
        Called after every evaluation during training (e.g.
        :class:`~hppo.rl.stop_rules.StopOnEvalMetric`); returning False stops training.

    Attributes
    ----------
    last_eval : dict
        The latest evaluation.
    history : list of dict
        Every evaluation with its ``env_steps``.
    best_eval : dict
        The best of them (by success rate, then mean return), with its ``env_steps``;
        a best whose pass a stop rule's confirmation refuted is scored by that
        confirmation instead (:meth:`rescore`).
    """

    def __init__(
        self,
        evaluate: Callable[[Any], dict[str, float]],
        eval_every: int,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
        early: Sequence[int] = (),
    ) -> None:
        super().__init__(callback_after_eval)
        self.evaluation = evaluate
        self.eval_every = int(eval_every)
        self.early = tuple(sorted({int(k) for k in early if 0 < int(k) < self.eval_every}))
        self.callback_on_new_best = callback_on_new_best
        if callback_on_new_best is not None:
            callback_on_new_best.parent = self
        self.best: tuple[float, float] | None = None
        self.best_eval: dict[str, Any] = {}
        self.last_eval: dict[str, float] = {}
        self.history: list[dict[str, Any]] = []
        self._next = 0

    def _init_callback(self) -> None:
        if self.callback_on_new_best is not None:
            self.callback_on_new_best.init_callback(self.model)

    def _on_training_start(self) -> None:
        super()._on_training_start()
        if self.eval_every > 0:
            self._next = self._after(self.num_timesteps)

    def _after(self, steps: int) -> int:
        """The first evaluation point past ``steps``: an early one, else the grid's next."""
        early = [k for k in self.early if k > steps]
        return early[0] if early else (steps // self.eval_every + 1) * self.eval_every

    def _on_step(self) -> bool:
        if self.eval_every <= 0 or self.num_timesteps < self._next:
            return True
        self._next = self._after(self.num_timesteps)
        return self.evaluate() and self._on_event()

    def rescore(self, confirmation: dict[str, float]) -> None:
        """The latest evaluation's pass was refuted by ``confirmation`` (more, fresh episodes).

        If that evaluation is the best so far, its score becomes the confirmation's, so a
        later evaluation that truly holds can replace a lucky best.
        """
        if self.best_eval is not self.history[-1]:
            return
        self.best = (confirmation["eval/success_rate"], confirmation["eval/mean_return"])
        self.best_eval = {**self.best_eval, "refuted_by": confirmation}

    def keep_confirmed(self, confirmation: dict[str, float]) -> bool:
        """Keep the model now as the best, its latest evaluation confirmed by ``confirmation``.

        Training stops at a confirmed pass: that model is the one kept and reported (the
        new-best callback saves it), even if an earlier evaluation scored higher.
        """
        saved = self.best_eval is self.history[-1]  # the new best already: kept
        self.best = (confirmation["eval/success_rate"], confirmation["eval/mean_return"])
        self.best_eval = {**self.history[-1], "confirmed": confirmation}
        return saved or self.callback_on_new_best is None or self.callback_on_new_best.on_step()

    def evaluate(self) -> bool:
        """Evaluate now, log and record it; False if the new-best callback says stop.

        The history's entry also holds the evaluation's wall time (``seconds``).
        """
        t0 = time.perf_counter()
        out = self.evaluation(self.model)
        seconds = time.perf_counter() - t0
        for k, v in out.items():
            self.logger.record(k, v)
        self.logger.dump(self.num_timesteps)
        self.last_eval = out
        self.history.append({"env_steps": float(self.num_timesteps), **out, "seconds": seconds})
        score = (out["eval/success_rate"], out["eval/mean_return"])
        if self.best is not None and score <= self.best:
            return True
        self.best = score
        self.best_eval = self.history[-1]
        return self.callback_on_new_best is None or self.callback_on_new_best.on_step()
