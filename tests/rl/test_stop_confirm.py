"""The stop rule's confirmation (no winner's curse) and the early evaluations, driven by hand."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.logger import configure

from hppo.evaluation.seeds import confirm_seed, train_eval_seed
from hppo.rl.stop_rules import StopOnEvalMetric
from hppo.rl.train_evaluation import EvalCallback


class FakeModel:
    """What the callbacks read of a PPO model: its step count, logger and env."""

    def __init__(self) -> None:
        self.num_timesteps = 0
        self.logger = configure(None, [])

    def get_env(self) -> None:
        return None


def scores(rates: list[float]) -> Iterator[dict[str, float]]:
    for r in rates:
        yield {
            "eval/success_rate": r,
            "eval/mean_return": 10 * r,
            "eval/min_success_rate": r,
            "eval/mean_length": 1.0,
            "eval/max_verticality": 1.0,
            "eval/switch_rate": 1.0,
        }


class Saved(BaseCallback):
    """The new-best callback: records the steps of each model it would save."""

    def __init__(self) -> None:
        super().__init__()
        self.at: list[int] = []

    def _on_step(self) -> bool:
        self.at.append(self.num_timesteps)
        return True


def drive(evals: list[float], confirms: list[float]) -> tuple[EvalCallback, StopOnEvalMetric,
                                                               Saved, list[int]]:  # fmt: skip
    """Evaluate at 1000, 2000, ... (the rates ``evals``) until the rule stops training."""
    ev, conf = scores(evals), scores(confirms)
    saved = Saved()
    rule = StopOnEvalMetric("eval/success_rate", 0.95, confirm=lambda model: next(conf))
    cb = EvalCallback(lambda model: next(ev), 1000, callback_on_new_best=saved,
                      callback_after_eval=rule)  # fmt: skip
    model = FakeModel()
    cb.init_callback(model)  # type: ignore[arg-type]
    cb.on_training_start({}, {})
    steps = []
    for k in range(1, len(evals) + 1):
        model.num_timesteps = 1000 * k
        steps.append(model.num_timesteps)
        if not cb.on_step():
            break
    return cb, rule, saved, steps


def test_a_lucky_pass_refuted_by_the_confirmation_keeps_training() -> None:
    # 0.97 passes but its confirmation measures 0.85: training goes on; 0.93 (below the
    # bar) is then a new best over the refuted one's 0.85; 0.96 is confirmed (0.955): stop
    cb, rule, saved, steps = drive([0.97, 0.93, 0.96, 0.99], [0.85, 0.955])
    assert steps == [1000, 2000, 3000]  # the fourth evaluation never ran
    assert rule.stopped is not None and rule.stopped["env_steps"] == 3000
    assert rule.stopped["confirmed"]["eval/success_rate"] == 0.955
    assert [r["env_steps"] for r in rule.refuted] == [1000.0]
    assert rule.refuted[0]["eval/success_rate"] == 0.85
    # the model kept is the confirmed one (saved last), not the refuted 0.97
    assert saved.at == [1000, 2000, 3000]
    assert cb.best_eval["env_steps"] == 3000 and "confirmed" in cb.best_eval


def test_a_refuted_best_stays_best_unless_beaten_by_its_confirmed_score() -> None:
    # refuted at 0.85; 0.8 does not beat that; no stop within the budget
    cb, rule, saved, steps = drive([0.97, 0.8], [0.85])
    assert rule.stopped is None and steps == [1000, 2000]
    assert saved.at == [1000]
    assert (
        cb.best_eval["env_steps"] == 1000
        and cb.best_eval["refuted_by"]["eval/success_rate"] == 0.85
    )


def test_without_a_confirmation_the_first_pass_stops() -> None:
    ev = scores([0.5, 0.96, 0.99])
    rule = StopOnEvalMetric("eval/success_rate", 0.95)
    cb = EvalCallback(lambda model: next(ev), 1000, callback_after_eval=rule)
    model = FakeModel()
    cb.init_callback(model)  # type: ignore[arg-type]
    cb.on_training_start({}, {})
    for k in (1, 2):
        model.num_timesteps = 1000 * k
        go = cb.on_step()
    assert not go and rule.stopped is not None and "confirmed" not in rule.stopped


def test_early_evaluations_come_before_the_grid(tmp_path: Path) -> None:
    ev = scores([0.0] * 10)
    cb = EvalCallback(lambda model: next(ev), 1000, early=[100, 300, 5000])
    model = FakeModel()
    cb.init_callback(model)  # type: ignore[arg-type]
    cb.on_training_start({}, {})
    for k in range(0, 2600, 50):  # steps of 50, as a vector env of 50 rows
        model.num_timesteps = k
        cb.on_step()
    # 5000 is past the first grid point: not an early one
    assert [int(e["env_steps"]) for e in cb.history] == [100, 300, 1000, 2000]
    assert all(e["seconds"] >= 0 for e in cb.history)


def test_a_resumed_run_takes_the_next_point_after_its_steps() -> None:
    ev: Any = scores([0.0] * 5)
    cb = EvalCallback(lambda model: next(ev), 1000, early=[100, 300])
    model = FakeModel()
    model.num_timesteps = 200
    cb.init_callback(model)  # type: ignore[arg-type]
    cb.on_training_start({}, {})
    for k in (250, 300, 900, 1000):
        model.num_timesteps = k
        cb.on_step()
    assert [int(e["env_steps"]) for e in cb.history] == [300, 1000]


def test_train_evaluates_and_confirms_on_its_own_seeds(make_cfg: Any, tmp_path: Path) -> None:
    from hppo.commands.train import _callbacks
    from hppo.commands.train_envs import EnvFactory
    from hppo.config.builders import build_plant, build_task

    cfg = make_cfg(seed=3, eval_every=512, stop_metric="eval/success_rate", stop_at=0.9,
                   stop_confirm=7)  # fmt: skip
    factory = EnvFactory(cfg, build_plant(cfg.plant), build_task(cfg.task))
    cbs = _callbacks(cfg, tmp_path, factory, {"seed": 3}, 0)
    assert cbs.evaluation is not None
    evaluation, rule = cbs.evaluation.evaluation, cbs.evaluation.callback
    assert evaluation.seed == train_eval_seed(3) == 10_003  # type: ignore[attr-defined]
    assert rule.confirm.seed == confirm_seed(10_003) == 20_003  # type: ignore[union-attr]
    assert rule.confirm.episodes == 7  # type: ignore[union-attr]
