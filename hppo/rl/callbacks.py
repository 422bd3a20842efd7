"""Stable-Baselines3 callbacks for ``hppo train``.

- :class:`EpisodeLogger`: one row per finished training episode into a CSV
  learning curve (``env_steps, wall_time, return, length, success,
  max_verticality, switched, switch_time``), a tqdm progress bar with the
  recent mean return and success rate, and ``train/...`` metrics.
- :class:`EvalCallback`: every ``eval_every`` steps an evaluation (e.g.
  :class:`PolicyEvaluation`: deterministic episodes of the current policy
  with its observation statistics, through the toolkit's episode loop),
  logged as ``eval/...``; its children :class:`SaveBestModel` (on a new
  best) and :class:`StopOnEvalMetric` (after each evaluation), as SB3's
  ``EvalCallback(callback_on_new_best=..., callback_after_eval=...)``.
- :class:`StopAfterSeconds`: stop training after a wall time.
- :class:`Checkpointer`: every ``every`` steps, ``checkpoints/step_<N>/``,
  a model folder (:func:`hppo.rl.model_io.save_model`: ``policy.pt``,
  ``normalization.npz``, ``model_meta.json``) and what ``resume=`` reads.

Returns are the raw task returns from :class:`~stable_baselines3.common.vec_env.VecMonitor`
(``info["episode"]``), never the normalised rewards PPO trains on.
A callback's ``_on_step`` returns False to stop training: :class:`EpisodeLogger`
once ``max_episodes`` episodes have finished (if given), :class:`StopOnEvalMetric`
and :class:`StopAfterSeconds` when their rule fires.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import shutil
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, EventCallback

from hppo.controllers.base import Controller
from hppo.controllers.switching import SwitchedController, SwitchRule
from hppo.disturbances.base import Disturbance
from hppo.envs.rollout import evaluation_batch, run_episodes, seed_rows
from hppo.envs.tasks import TaskSpec
from hppo.estimation import Estimator
from hppo.plants.base import Plant
from hppo.rl.model_io import is_model_folder, save_model
from hppo.rl.policy import PPOController
from hppo.rl.stopping import EVAL_METRICS, check_metric, check_plateau

CURVE_COLUMNS: tuple[str, ...] = (
    "episode",
    "env_steps",
    "wall_time",
    "return",
    "length",
    "success",
    "max_verticality",
    "switched",
    "switch_time",
    "end_reason",
)


class EpisodeLogger(BaseCallback):
    """Learning-curve CSV, progress bar and ``train/...`` metrics.

    Parameters
    ----------
    csv_path : path
        Appended to if it exists (a resumed run copies the old rows first).
    total_steps : int
        For the progress bar.
    window : int
        Episodes in the running means shown and logged.
    progress : bool
        Show the tqdm bar (on stderr).
    max_episodes : int, optional
        Stop training after this many episodes (counting ``start_episode``).
    start_episode : int
        Episodes already in the CSV (resume).
    """

    def __init__(
        self,
        csv_path: str | Path,
        total_steps: int,
        *,
        window: int = 20,
        progress: bool = True,
        max_episodes: int | None = None,
        start_episode: int = 0,
    ) -> None:
        super().__init__()
        self.csv_path = Path(csv_path)
        self.total_steps = int(total_steps)
        self.window = int(window)
        self.progress = progress
        self.max_episodes = max_episodes
        self.episodes = int(start_episode)
        self.returns: deque[float] = deque(maxlen=self.window)
        self.successes: deque[float] = deque(maxlen=self.window)
        self._t0 = 0.0
        self._wall0 = 0.0
        self._max_v = np.zeros(0)
        self._file: Any = None
        self._writer: Any = None
        self._bar: Any = None
        self._steps0 = 0

    def _on_training_start(self) -> None:
        n = self.training_env.num_envs
        self._max_v = np.full(n, -np.inf)
        new = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        if not new:  # continue the wall clock of a resumed run
            with self.csv_path.open() as f:
                rows = list(csv.DictReader(f))
            self._wall0 = float(rows[-1]["wall_time"]) if rows else 0.0
        self._file = self.csv_path.open("a", newline="")
        self._writer = csv.writer(self._file)
        if new:
            self._writer.writerow(CURVE_COLUMNS)
        self._t0 = time.perf_counter()
        self._steps0 = self.num_timesteps
        if self.progress:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=self.total_steps, initial=self.num_timesteps, unit="step",
                             dynamic_ncols=True, desc="train")  # fmt: skip

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals["infos"]
        dones = np.asarray(self.locals["dones"], dtype=bool)
        if "verticality" in infos[0]:  # per-step values (envs without an episode maximum)
            v = np.fromiter((i.get("verticality", np.nan) for i in infos), float, len(infos))
            self._max_v = np.fmax(self._max_v, v)
        wall = self._wall0 + time.perf_counter() - self._t0
        for i in np.flatnonzero(dones):
            info = infos[i]
            max_v = float(info.get("max_verticality", self._max_v[i]))
            ep = info.get("episode", {})
            # the task's return: VecMonitor's sum minus any hybrid shaping bonus
            ret = float(ep.get("r", np.nan)) - float(info.get("shaping_bonus", 0.0))
            length = int(ep.get("l", 0))
            success = bool(info.get("is_success", False))
            self.episodes += 1
            self.returns.append(ret)
            self.successes.append(float(success))
            st = info.get("switch_time", math.nan)
            self._writer.writerow([
                self.episodes, self.num_timesteps, f"{wall:.3f}", f"{ret:.6g}", length,
                int(success), f"{max_v:.6g}", int(bool(info.get("switched", False))),
                "" if st is None or not math.isfinite(st) else f"{st:.6g}",
                info.get("end_reason", ""),
            ])  # fmt: skip
            self._max_v[i] = -np.inf
        if dones.any():
            self._file.flush()
        if self._bar is not None:
            self._bar.update(self.num_timesteps - self._bar.n)
            if dones.any():
                self._bar.set_postfix(self.summary(), refresh=False)
        return self.max_episodes is None or self.episodes < self.max_episodes

    def summary(self) -> dict[str, Any]:
        """Episodes, and mean return / success rate over the last ``window`` episodes."""
        return {
            "episodes": self.episodes,
            "return": round(float(np.mean(self.returns)), 2) if self.returns else None,
            "success": round(float(np.mean(self.successes)), 2) if self.successes else None,
        }

    def _on_rollout_end(self) -> None:
        self.logger.record("train/episodes", self.episodes)
        if self.returns:
            self.logger.record("train/ep_return_mean", float(np.mean(self.returns)))
            self.logger.record("train/success_rate", float(np.mean(self.successes)))
        dt = time.perf_counter() - self._t0
        if dt > 0:
            self.logger.record("train/steps_per_second", (self.num_timesteps - self._steps0) / dt)

    def _on_training_end(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None
        if self._bar is not None:
            self._bar.close()
            self._bar = None

    @property
    def steps_per_second(self) -> float:
        dt = time.perf_counter() - self._t0
        return (self.num_timesteps - self._steps0) / dt if dt > 0 else math.nan


class PolicyEvaluation:
    """Deterministic episodes of a policy under training, through the toolkit's episode loop.

    Each call runs ``episodes`` episodes batched with
    :func:`hppo.envs.rollout.run_episodes`, row ``i`` drawing from
    ``gymnasium.utils.seeding.np_random(seed + i)`` (so every evaluation sees
    the same starts, and a row reproduces a single env reset with
    ``seed=seed + i``).  The policy is the model as a
    :class:`~hppo.rl.policy.PPOController` (the model's current VecNormalize
    observation statistics, its action held for ``action_repeat`` control
    periods), inside :class:`~hppo.controllers.switching.SwitchedController`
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
    callback_on_new_best : BaseCallback, optional
        Called (``on_step``) when an evaluation beats the best so far, by
        success rate, then mean return (e.g. :class:`SaveBestModel`).
    callback_after_eval : BaseCallback, optional
        Called after every evaluation during training (e.g.
        :class:`StopOnEvalMetric`); returning False stops training.

    Attributes
    ----------
    last_eval : dict
        The latest evaluation.
    history : list of dict
        Every evaluation with its ``env_steps``.
    best_eval : dict
        The best of them (by success rate, then mean return), with its ``env_steps``.
    """

    def __init__(
        self,
        evaluate: Callable[[Any], dict[str, float]],
        eval_every: int,
        callback_on_new_best: BaseCallback | None = None,
        callback_after_eval: BaseCallback | None = None,
    ) -> None:
        super().__init__(callback_after_eval)
        self.evaluation = evaluate
        self.eval_every = int(eval_every)
        self.callback_on_new_best = callback_on_new_best
        if callback_on_new_best is not None:
            callback_on_new_best.parent = self
        self.best: tuple[float, float] | None = None
        self.best_eval: dict[str, float] = {}
        self.last_eval: dict[str, float] = {}
        self.history: list[dict[str, float]] = []
        self._next = 0

    def _init_callback(self) -> None:
        if self.callback_on_new_best is not None:
            self.callback_on_new_best.init_callback(self.model)

    def _on_training_start(self) -> None:
        super()._on_training_start()
        if self.eval_every > 0:
            self._next = (self.num_timesteps // self.eval_every + 1) * self.eval_every

    def _on_step(self) -> bool:
        if self.eval_every <= 0 or self.num_timesteps < self._next:
            return True
        self._next += self.eval_every
        return self.evaluate() and self._on_event()

    def evaluate(self) -> bool:
        """Evaluate now, log and record it; False if the new-best callback says stop."""
        out = self.evaluation(self.model)
        for k, v in out.items():
            self.logger.record(k, v)
        self.logger.dump(self.num_timesteps)
        self.last_eval = out
        self.history.append({"env_steps": float(self.num_timesteps), **out})
        score = (out["eval/success_rate"], out["eval/mean_return"])
        if self.best is not None and score <= self.best:
            return True
        self.best = score
        self.best_eval = self.history[-1]
        return self.callback_on_new_best is None or self.callback_on_new_best.on_step()


class SaveBestModel(BaseCallback):
    """On a new best evaluation, keep that model in ``folder`` (with ``best_eval`` in its meta).

    PPO can get worse with more training, and the best evaluated policy is
    the one to use (SB3's ``EvalCallback`` keeps ``best_model`` for this).
    Child of an :class:`EvalCallback` (``callback_on_new_best``).
    """

    def __init__(self, folder: str | Path, meta: dict[str, Any]) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.meta = dict(meta)

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback), "SaveBestModel is an EvalCallback's child"
        save_model(self.folder, self.model, {**self.meta, "best_eval": self.parent.last_eval})
        return True


class _Stopper(BaseCallback):
    """A callback that stops training and records why in ``stopped`` (None until then)."""

    def __init__(self) -> None:
        super().__init__()
        self.stopped: dict[str, Any] | None = None
        self._t0 = math.nan

    def _on_training_start(self) -> None:
        self._t0 = time.perf_counter()

    def _wall(self) -> float:
        """Wall time since training began [s]."""
        return time.perf_counter() - self._t0

    def _stop(self, reason: str, wall: float, **extra: Any) -> bool:
        self.stopped = {"reason": reason, "env_steps": self.num_timesteps, "wall_time": wall,
                        **extra}  # fmt: skip
        return False


class StopOnEvalMetric(_Stopper):
    """Stop training once an evaluation's ``metric`` is ``>= bar`` (and, with ``confirm``,
    once a confirmation on other episodes agrees).

    Child of an :class:`EvalCallback` (``callback_after_eval``), as SB3's
    ``StopTrainingOnRewardThreshold``.  ``stopped`` then holds ``reason:
    "stop_when"``, the step count, the wall time since training began and
    that evaluation.

    ``confirm``: an evaluation on fresh episodes (e.g. a :class:`MixedEvaluation` with
    other seeds) run when the bar is passed: training stops only if it passes too (the
    first of many noisy checks to pass favours a lucky checkpoint); its figures are kept
    in ``stopped["confirmed"]``, and every confirmation that failed in ``refuted``.
    """

    def __init__(self, metric: str, bar: float,
                 confirm: Callable[[Any], dict[str, float]] | None = None) -> None:  # fmt: skip
        super().__init__()
        self.metric = check_metric(metric, "stop_metric")
        self.bar = float(bar)
        self.confirm = confirm
        self.refuted: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback), "StopOnEvalMetric is an EvalCallback's child"
        out = self.parent.last_eval
        if not out[self.metric] >= self.bar:
            return True
        if self.confirm is None:
            return self._stop("stop_when", self._wall(), **out)
        check = self.confirm(self.model)
        if not check[self.metric] >= self.bar:
            self.refuted.append({"env_steps": float(self.num_timesteps), **check})
            return True
        return self._stop("stop_when", self._wall(), **out, confirmed=check)


class StopOnPlateau(_Stopper):
    """Stop training once ``patience`` evaluations in a row have not raised the best
    ``metric`` by ``min_delta`` (the evaluation curve has plateaued).

    Child of an :class:`EvalCallback`, as SB3's ``StopTrainingOnNoModelImprovement``;
    ``stopped`` then holds ``reason: "plateau"``, the best value and when it was reached.
    """

    def __init__(self, metric: str, patience: int, min_delta: float = 0.01) -> None:
        super().__init__()
        self.metric = check_metric(metric, "plateau")
        self.patience, self.min_delta = check_plateau(patience, min_delta)
        self.best = -math.inf
        self.best_steps = 0
        self.since = 0

    def _on_step(self) -> bool:
        assert isinstance(self.parent, EvalCallback), "StopOnPlateau is an EvalCallback's child"
        value = float(self.parent.last_eval[self.metric])
        if value >= self.best + self.min_delta or self.best == -math.inf:
            self.best, self.best_steps, self.since = value, self.num_timesteps, 0
            return True
        self.since += 1
        if self.since < self.patience:
            return True
        return self._stop("plateau", self._wall(), best=self.best, best_steps=self.best_steps,
                          evaluations_without_gain=self.since)  # fmt: skip


class AnyStop(BaseCallback):
    """Several stop rules after each evaluation: training stops at the first that fires;
    ``stopped`` is that rule's record."""

    def __init__(self, rules: list[_Stopper]) -> None:
        super().__init__()
        self.rules = rules

    def _init_callback(self) -> None:
        for r in self.rules:
            r.parent = self.parent
            r.init_callback(self.model)

    def _on_training_start(self) -> None:
        for r in self.rules:
            r.on_training_start(self.locals, self.globals)

    def _on_step(self) -> bool:
        for r in self.rules:
            r.parent = self.parent
            if not r.on_step():
                return False
        return True

    @property
    def stopped(self) -> dict[str, Any] | None:
        return next((r.stopped for r in self.rules if r.stopped is not None), None)


class StopAfterSeconds(_Stopper):
    """Stop training after ``max_seconds`` of wall time; ``stopped`` then records it."""

    def __init__(self, max_seconds: float) -> None:
        super().__init__()
        self.max_seconds = float(max_seconds)

    def _on_step(self) -> bool:
        wall = self._wall()
        return wall <= self.max_seconds or self._stop("max_seconds", wall)


@dataclasses.dataclass
class TrainCallbacks:
    """The callbacks of one training run (those not in use are None)."""

    episodes: EpisodeLogger
    checkpoints: Checkpointer
    time_limit: StopAfterSeconds | None = None
    evaluation: EvalCallback | None = None

    def all(self) -> list[BaseCallback]:
        """In the order SB3 is to call them."""
        cbs = [self.episodes, self.checkpoints, self.time_limit, self.evaluation]
        return [c for c in cbs if c is not None]

    @property
    def stopped(self) -> dict[str, Any] | None:
        """Why training stopped early (the time limit first), or None."""
        rule = None if self.evaluation is None else self.evaluation.callback
        for c in (self.time_limit, rule):
            stopped = getattr(c, "stopped", None)
            if stopped is not None:
                return stopped  # type: ignore[no-any-return]
        return None

    def final_evaluation(self, trained: bool) -> dict[str, float]:
        """The evaluation that stopped training, else (if ``trained``) one of the final model."""
        stopped = self.stopped
        if stopped is not None and stopped["reason"] == "stop_when":
            return {k: v for k, v in stopped.items() if k.startswith("eval/")}
        if self.evaluation is None or not trained:
            return {}
        self.evaluation.evaluate()
        return self.evaluation.last_eval


class Checkpointer(BaseCallback):
    """Save a loadable model folder every ``every`` steps under ``folder/step_<N>``."""

    def __init__(self, folder: str | Path, every: int, meta: dict[str, Any]) -> None:
        super().__init__()
        self.folder = Path(folder)
        self.every = int(every)
        self.meta = meta
        self._next = 0

    def _on_training_start(self) -> None:
        self._next = (self.num_timesteps // self.every + 1) * self.every if self.every > 0 else 0

    def _on_step(self) -> bool:
        if self.every > 0 and self.num_timesteps >= self._next:
            self._next += self.every
            self.save()
        return True

    def _on_rollout_start(self) -> None:
        self._rollout_start, self._collecting = self.model.num_timesteps, True

    def _on_rollout_end(self) -> None:
        self._collecting = False  # the rollout is complete: PPO's update follows

    def save(self) -> Path:
        """A checkpoint folder, whole or not at all: written aside, then renamed into place."""
        steps = self.model.num_timesteps  # also right when called outside on_step (Ctrl-C)
        final = checkpoint_dir(self.folder, steps)
        tmp = final.with_name(f".{final.name}.tmp")  # not step_*: never taken for a checkpoint
        if tmp.exists():
            shutil.rmtree(tmp)
        save_model(tmp, self.model, self.meta)
        if final.exists():  # the same step count saved again (a periodic save, then Ctrl-C)
            shutil.rmtree(final)
        tmp.rename(final)
        return final

    def save_interrupted(self) -> Path:
        """A checkpoint after an interruption, counted at the last whole rollout.

        Steps of a rollout still being collected never reached the weights, so
        the model's step count goes back to that rollout's start: a resumed run
        then ends on the same rollout boundary as an uninterrupted one.
        """
        if getattr(self, "_collecting", False):
            self.model.num_timesteps = self._rollout_start
        return self.save()


def checkpoint_dir(folder: str | Path, steps: int) -> Path:
    return Path(folder) / f"step_{int(steps):010d}"


def copy_curve(src: Path, dst: Path, max_steps: int) -> int:
    """Copy the learning-curve rows with env_steps <= ``max_steps``; returns their count."""
    if not src.is_file():
        return 0
    with src.open() as f:
        rows = [r for r in csv.DictReader(f) if int(r["env_steps"]) <= max_steps]
    with dst.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(CURVE_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    return len(rows)


def latest_checkpoint(run_dir: str | Path) -> Path | None:
    """The ``checkpoints/step_<N>`` folder with the most steps in a run folder, if any."""
    ck = sorted(p for p in (Path(run_dir) / "checkpoints").glob("step_*") if is_model_folder(p))
    return ck[-1] if ck else None
