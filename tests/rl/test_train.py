"""hppo train: files, learning curve, resume, Ctrl-C, reload, mismatch, convergence."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from stable_baselines3.common.vec_env import VecMonitor

from hppo.commands.train import run_train
from hppo.config.base import ConfigError
from hppo.config.builders import load_controller
from hppo.config.commands import ExperimentConfig
from hppo.disturbances import make_disturbance
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.evaluation.convergence import (
    convergence_summary,
    episodes_to_converge,
    paper_episodes_to_converge,
    run_convergence,
)
from hppo.plants import make_plant
from hppo.rl.learning_curve import CURVE_COLUMNS, EpisodeLogger
from hppo.rl.model_io import load_for_training
from hppo.rl.policy import PPOController
from hppo.rl.stopping import EVAL_METRICS
from hppo.rl.train_evaluation import MixedEvaluation, PolicyEvaluation


def test_train_writes_its_files(trained_run: tuple[Path, dict[str, Any]]) -> None:
    run, result = trained_run
    for f in ("policy.pt", "normalization.npz", "model_meta.json", "learning_curve.csv",
              "learning_curve.png", "train_summary.json"):  # fmt: skip
        assert (run / f).is_file(), f
    assert not (run / "model.zip").exists() and not (run / "vecnormalize.pkl").exists()
    assert any((run / "tensorboard").rglob("events.out.tfevents.*"))
    assert sorted(p.name for p in (run / "checkpoints").iterdir()) == [
        "step_0000000512",
        "step_0000001024",
    ]
    meta = json.loads((run / "model_meta.json").read_text())
    assert (meta["plant"], meta["preset"], meta["task"], meta["action"], meta["obs_dim"]) == (
        "cartpole", "gymnasium", "balance", "discrete", 5,
    )  # fmt: skip
    assert meta["num_timesteps"] == 1024 and meta["hppo_version"]
    assert (meta["format"], meta["format_version"]) == ("hppo-model", 1)
    assert meta["n_updates"] == 2 * 2 and meta["n_envs"] == 4  # rollouts x epochs
    assert meta["policy"]["action_space"] == {"type": "Discrete", "n": 2, "start": 0}
    assert meta["policy"]["net_arch"] == {"pi": [64, 64], "vf": [64, 64]}
    assert result["num_timesteps"] == 1024 and not result["interrupted"]
    assert set(result["last_eval"]) >= {"eval/success_rate", "eval/mean_return"}


def test_learning_curve_one_row_per_finished_episode(
    trained_run: tuple[Path, dict[str, Any]],
) -> None:
    run, result = trained_run
    df = pd.read_csv(run / "learning_curve.csv")
    assert tuple(df.columns) == CURVE_COLUMNS
    assert len(df) == result["episodes"] > 0
    assert df["episode"].tolist() == list(range(1, len(df) + 1))
    assert df["env_steps"].is_monotonic_increasing
    # balance: +1 per step, so return == length, and every step belongs to one episode
    assert np.allclose(df["return"], df["length"])
    unfinished = 1024 - df["length"].sum()
    assert 0 <= unfinished <= 4 * 500
    assert set(df["end_reason"]) <= {"angle_limit", "track_limit", "time_limit"}
    assert (df["success"] == (df["end_reason"] == "time_limit")).all()
    assert (df["switched"] == 0).all() and df["switch_time"].isna().all()


def test_saved_model_reloads_with_same_deterministic_actions(
    trained_run: tuple[Path, dict[str, Any]],
) -> None:
    run, result = trained_run
    plant = make_plant("cartpole", "gymnasium")
    spec = TaskSpec(name="balance", action="discrete")
    ctrl = load_controller(plant, spec, {"name": "ppo"}, run / "policy.pt")
    assert isinstance(ctrl, PPOController)
    env = BatchedVecEnv(16, plant=plant, task=spec)
    env.seed(3)
    obs = env.reset()
    native = ctrl.predict_native(obs)
    a, _ = ctrl.predict(obs)
    assert a.shape == (16, 1) and a.dtype == np.float32
    assert np.array_equal(a[:, 0], np.where(native == 1, 1.0, -1.0))
    # the final evaluation of the run (4 episodes, seed 0 + 10000) by the trained SB3 PPO,
    # repeated with the reloaded controller: the same numbers (tests/rl/test_model_io.py
    # compares the actions with the PPO's directly)
    evaluation = PolicyEvaluation(plant, spec, make_disturbance("none"), 4, seed=10_000)
    assert evaluation.run(ctrl) == result["last_eval"]
    # a run folder works as well as a file in it
    again = load_controller(plant, spec, {"name": "ppo"}, run)
    assert np.array_equal(again.predict(obs)[0], a)  # type: ignore[union-attr]


def test_mismatched_model_is_refused(trained_run: tuple[Path, dict[str, Any]]) -> None:
    run, _ = trained_run
    gym = make_plant("cartpole", "gymnasium")
    balance = TaskSpec(name="balance", action="discrete")
    # what it cannot run on: refused even when mismatches are allowed
    loose = {"name": "ppo", "allow_mismatch": True}
    with pytest.raises(ConfigError, match=r"cannot drive this \(plant cartpole -> acrobot;"):
        load_controller(make_plant("acrobot"), balance, loose, run)
    with pytest.raises(ConfigError, match=r"cannot drive this \(action space discrete -> cont"):
        load_controller(gym, TaskSpec(name="balance"), loose, run)
    with pytest.raises(ConfigError, match="no trained model"):
        load_controller(make_plant("cartpole"), TaskSpec(), {"name": "ppo"}, run / "nothing")
    # what it runs on, wrongly: each difference named, with the flag that allows it
    with pytest.raises(
        ConfigError,
        match=r"another preset gymnasium -> paper; dt 0.02 -> 0.01; "
        r"input_limit 10.0 -> 20.0; .*allow_mismatch=true",
    ):
        load_controller(make_plant("cartpole"), balance, {"name": "ppo"}, run)
    with pytest.raises(ConfigError, match=r"another task balance -> swingup_balance;"):
        load_controller(gym, TaskSpec(name="swingup_balance", action="discrete"),
                        {"name": "ppo"}, run)  # fmt: skip
    ctrl = load_controller(make_plant("cartpole"), balance, loose, run)
    assert ctrl.describe()["mismatch"] == [
        "preset gymnasium -> paper", "dt 0.02 -> 0.01", "input_limit 10.0 -> 20.0"]  # fmt: skip
    assert "mismatch" not in load_controller(gym, balance, {"name": "ppo"}, run).describe()
    # trained alone, driven inside the hybrid (its swing-up, handing over to a balancer)
    with pytest.raises(ConfigError, match=r"another controller ppo -> hybrid;"):
        load_controller(gym, balance, {"name": "hybrid"}, run)
    hybrid = load_controller(gym, balance, {"name": "hybrid", "allow_mismatch": True}, run)
    assert hybrid.describe()["swingup"]["mismatch"] == ["controller ppo -> hybrid"]


def test_fit_check_compares_the_estimator_and_refuses_an_unrecorded_model(
    trained_run: tuple[Path, dict[str, Any]],
) -> None:
    from hppo.rl.model_format import read_meta
    from hppo.rl.policy import ModelMismatch, check_fits

    meta = read_meta(trained_run[0])
    gym, balance = make_plant("cartpole", "gymnasium"), TaskSpec(name="balance", action="discrete")
    assert check_fits(meta, gym, balance, "m", estimator="kalman") == []  # it records none
    kalman = {**meta, "config": {**meta["config"], "estimator": {"name": "kalman"}}}
    assert check_fits(kalman, gym, balance, "m", estimator="kalman") == []
    with pytest.raises(ModelMismatch, match="another estimator kalman -> none"):
        check_fits(kalman, gym, balance, "m", estimator="none")
    for key, name in (("plant", "plant"), ("action", "action space"),
                      ("obs_dim", "observation size")):  # fmt: skip
        with pytest.raises(ModelMismatch, match=f"does not record its {name}, so"):
            check_fits({**meta, key: None}, gym, balance, "m", allow_mismatch=True)


def test_resume_continues_the_step_count(
    trained_run: tuple[Path, dict[str, Any]], make_cfg: Any, tmp_path: Path
) -> None:
    run, _ = trained_run
    new = tmp_path / "resumed"
    result = run_train(make_cfg(resume=str(run), total_steps=1536, eval_episodes=0), new)
    assert result["num_timesteps"] == 1536
    assert json.loads((new / "model_meta.json").read_text())["num_timesteps"] == 1536
    assert [p.name for p in (new / "checkpoints").iterdir()] == ["step_0000001536"]
    old = pd.read_csv(run / "learning_curve.csv")
    df = pd.read_csv(new / "learning_curve.csv")
    assert len(df) > len(old)
    pd.testing.assert_frame_equal(df.iloc[: len(old)], old)  # the old rows come first
    assert df["episode"].tolist() == list(range(1, len(df) + 1))
    assert (df["env_steps"].iloc[len(old) :] > 1024).all()


def test_ctrl_c_saves_a_checkpoint_that_resumes(
    make_cfg: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    original = EpisodeLogger._on_step

    def interrupt(self: Any) -> bool:
        if self.num_timesteps >= 600:
            raise KeyboardInterrupt
        return original(self)  # type: ignore[no-any-return]

    monkeypatch.setattr(EpisodeLogger, "_on_step", interrupt)
    run = tmp_path / "interrupted"
    result = run_train(make_cfg(checkpoint_every=0, eval_episodes=0), run)
    # the 88 steps of the rollout being collected never reached the weights: not counted
    assert result["interrupted"] and result["num_timesteps"] == 512
    assert (Path(result["checkpoint"]) / "policy.pt").is_file()
    monkeypatch.setattr(EpisodeLogger, "_on_step", original)
    again = run_train(make_cfg(resume=str(run), eval_episodes=0), tmp_path / "again")
    # SB3 trains whole rollouts (512 steps here): it ends where an uninterrupted run does
    assert again["num_timesteps"] == 1024 and not again["interrupted"]


def test_continuous_training_and_mismatch(
    make_cfg: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = make_cfg(plant={"name": "acrobot", "preset": "paper"},
                   task={"name": "swingup", "action": "continuous", "duration": 1.0},
                   ppo={"preset": "tuned"}, total_steps=512, checkpoint_every=0,
                   eval_episodes=2)  # fmt: skip
    result = run_train(cfg, tmp_path / "acro")
    meta = json.loads((tmp_path / "acro" / "model_meta.json").read_text())
    # tuned: gamma from a 2 s horizon at PPO's period, action_repeat 10 x 0.01 s by default
    assert meta["action"] == "continuous" and meta["action_repeat"] == 10
    assert meta["gamma"] == pytest.approx(max(0.99, 1 - 0.1 / 2))
    assert result["converge_metric"] == {"column": "success", "bar": 0.9, "window": 20, "op": ">="}
    assert result["paper_converge_metric"]["column"] == "max_verticality"
    assert "the paper's definition" in capsys.readouterr().out
    # the curve's success is the task's is_success: swingup succeeds by swinging up
    curve = pd.read_csv(tmp_path / "acro" / "learning_curve.csv")
    assert (curve["success"] == (curve["end_reason"] == "swung_up")).all()
    acrobot = make_plant("acrobot")
    ctrl = load_controller(acrobot, TaskSpec(name="swingup"), {"name": "ppo"}, tmp_path / "acro")
    a, _ = ctrl.predict(acrobot.observe(np.tile(acrobot.hanging, (3, 1))))
    assert a.shape == (3, 1) and np.all(np.abs(a) <= 1)
    with pytest.raises(ConfigError, match="plant acrobot -> cartpole"):
        load_controller(make_plant("cartpole"), TaskSpec(), {"name": "ppo"}, tmp_path / "acro")
    with pytest.raises(ConfigError, match="action space continuous -> discrete"):
        load_controller(acrobot, TaskSpec(name="swingup", action="discrete"), {"name": "ppo"},
                        tmp_path / "acro")  # fmt: skip


def test_hybrid_meta_records_the_disturbance_balancer_and_switch_that_trained(
    make_cfg: Any, tmp_path: Path
) -> None:
    robust = {"name": "combined", "preset_parts": True, "random_init": {}, "param_mismatch": {},
              "sensor_noise": {}}  # fmt: skip
    cfg = make_cfg(plant={"name": "acrobot", "preset": "realaigym"},
                   task={"name": "swingup_balance", "action": "continuous", "duration": 0.4,
                         "hold_window": 0.2},
                   controller={"name": "hybrid"}, disturbance=robust, ppo={"preset": "tuned"},
                   total_steps=256, checkpoint_every=0, eval_episodes=0)  # fmt: skip
    cfg.ppo.rollout_batch, cfg.ppo.batch_size = 128, 64
    run_train(cfg, tmp_path / "rg")
    meta = json.loads((tmp_path / "rg" / "model_meta.json").read_text())
    parts = [p["disturbance"] for p in meta["disturbance"]["parts"]]
    assert "measurement_delay" in parts and "pulses" in parts  # the preset's, resolved
    from hppo.controllers.switching import DEFAULT_LEVELSET_C, DEFAULT_LEVELSET_RELEASE_C

    key = ("acrobot", "realaigym")  # the preset's levels, as trained
    assert meta["switch"] == {"kind": "levelset", "c": DEFAULT_LEVELSET_C[key],
                              "release_c": DEFAULT_LEVELSET_RELEASE_C[key],
                              "handover": 0.0}  # fmt: skip
    assert meta["balancer"]["controller"] == "smc" and meta["balancer"]["variant"] == "designed"
    # the reward's effort weight as it ran (none was set: the plant's default), not null
    from hppo.task_spec import PLANT_EFFORT_WEIGHT

    assert meta["task_spec"]["acrobot_effort_weight"] == PLANT_EFFORT_WEIGHT.get("acrobot", 0.0)


# ------------------------------------------------------------------- episodes to converge


def test_episodes_to_converge_balance() -> None:
    ret = [100.0] * 30 + [500.0] * 45
    df = pd.DataFrame({"return": ret})
    # window k-19..k (1-based) with j episodes of 500: (100 (20 - j) + 500 j) / 20 >= 475
    # first for j = 19 (480), i.e. k = 30 + 19 = 49; a 475 needs j = 18.75
    assert episodes_to_converge(df, "cartpole", "balance", 500) == 49
    assert episodes_to_converge(df, "cartpole", "balance", 1000) is None  # bar 950
    dip = pd.DataFrame({"return": [500.0] * 10 + [0.0, 0.0] + [500.0] * 30})
    assert episodes_to_converge(dip, "acrobot", "balance", 500) == 31  # 12..31: one 0 left, 475
    assert episodes_to_converge(df.iloc[:10], "cartpole", "balance", 500) is None
    exact = pd.DataFrame({"return": [475.0] * 20})
    assert episodes_to_converge(exact, "cartpole", "balance", 500) == 20


def test_episodes_to_converge_swingup_is_the_success_rate() -> None:
    # successes from episode 31 on: the window k-19..k holds k - 30 of them, 18 (0.9) at k = 48
    df = pd.DataFrame({"success": [0] * 30 + [1] * 40, "max_verticality": 0.5})
    for plant in ("acrobot", "cartpole"):
        for task in ("swingup", "swingup_balance"):
            assert episodes_to_converge(df, plant, task, 2000) == 48
    # without the dip at 26..28 it would be 28 (window 9..28: two failures); with it the
    # window must first drop episode 26 (27..46 holds the failures 27 and 28 only): 46
    dip = pd.DataFrame({"success": [0] * 10 + [1] * 15 + [0] * 3 + [1] * 30})
    assert episodes_to_converge(dip, "acrobot", "swingup_balance", 2000) == 46
    no_dip = pd.DataFrame({"success": [0] * 10 + [1] * 48})
    assert episodes_to_converge(no_dip, "acrobot", "swingup_balance", 2000) == 28
    exact = pd.DataFrame({"success": [0, 0] + [1] * 18})  # 18 of 20 = 0.9 meets >= 0.9
    assert episodes_to_converge(exact, "cartpole", "swingup_balance", 2000) == 20
    short = pd.DataFrame({"success": [0, 0, 0] + [1] * 17})  # 0.85
    assert episodes_to_converge(short, "cartpole", "swingup_balance", 2000) is None
    assert episodes_to_converge(df.iloc[:19], "cartpole", "swingup", 1000) is None


def test_paper_rule_is_met_by_verticality_alone() -> None:
    # every episode gets near upright and none succeeds: the paper's rule is met from the
    # first full window, ours never
    v = np.linspace(0.97, 1.0, 60)
    df = pd.DataFrame({"max_verticality": v, "success": np.zeros(60, int), "return": 0.0})
    for plant in ("acrobot", "cartpole"):
        for task in ("swingup", "swingup_balance"):
            assert paper_episodes_to_converge(df, task) == 20
            assert episodes_to_converge(df, plant, task, 2000) is None
    assert paper_episodes_to_converge(df, "balance") is None  # the paper's rule is swing-up's
    # rolling mean (0.5 (20 - j) + 0.95 j) / 20 > 0.9 first when j = 18 -> episode 58
    ramp = pd.DataFrame({"max_verticality": np.r_[np.full(40, 0.5), np.full(40, 0.95)]})
    assert paper_episodes_to_converge(ramp, "swingup_balance") == 58
    flat = pd.DataFrame({"max_verticality": np.full(30, 0.9)})  # strictly above 0.9
    assert paper_episodes_to_converge(flat, "swingup") is None


def test_convergence_summary_records_both_rules() -> None:
    df = pd.DataFrame({"success": [1] * 20, "max_verticality": 1.0, "return": 500.0})
    swing = convergence_summary(df, "acrobot", "swingup_balance", 2000)
    assert swing["episodes_to_converge"] == swing["paper_episodes_to_converge"] == 20
    assert swing["converge_metric"]["column"] == "success"
    assert swing["paper_converge_metric"] == {"column": "max_verticality", "bar": 0.9,
                                              "window": 20, "op": ">"}  # fmt: skip
    bal = convergence_summary(df, "cartpole", "balance", 500)
    assert bal["episodes_to_converge"] == 20 and bal["converge_metric"]["bar"] == 475
    assert bal["paper_episodes_to_converge"] is None and bal["paper_converge_metric"] is None
    none = convergence_summary(None, "cartpole", "swingup", 1000)
    assert none["episodes_to_converge"] is None and none["paper_episodes_to_converge"] is None


def test_run_convergence_recomputes_a_summary_without_the_papers_rule(tmp_path: Path) -> None:
    # a summary written before both rules were recorded: its count is the verticality's
    pd.DataFrame({"success": [0] * 5 + [1] * 30, "max_verticality": 0.99}).to_csv(
        tmp_path / "learning_curve.csv", index=False)  # fmt: skip
    old = {
        "episodes_to_converge": 20,
        "converge_metric": {"column": "max_verticality", "bar": 0.9, "window": 20},
    }
    (tmp_path / "train_summary.json").write_text(json.dumps(old))
    meta = {"plant": "acrobot", "task": "swingup_balance", "task_spec": {"duration": None},
            "plant_describe": {"dt": 0.01}}  # fmt: skip
    (tmp_path / "model_meta.json").write_text(json.dumps(meta))
    conv = run_convergence(tmp_path)
    # 18 successes in the window k-19..k from k = 5 + 18 = 23
    assert conv["episodes_to_converge"] == 23 and conv["converge_metric"]["column"] == "success"
    assert conv["paper_episodes_to_converge"] == 20
    new = {**conv, "episodes_to_converge": 7}  # a current summary is read as written
    (tmp_path / "train_summary.json").write_text(json.dumps(new))
    assert run_convergence(tmp_path)["episodes_to_converge"] == 7


def test_best_evaluated_model_is_kept(make_cfg: Any, tmp_path: Path) -> None:
    run = tmp_path / "run"
    res = run_train(make_cfg(total_steps=1536, eval_every=512, eval_episodes=3), run)
    best = run / "best"
    assert (best / "policy.pt").is_file() and (best / "normalization.npz").is_file()
    meta = json.loads((best / "model_meta.json").read_text())
    # the kept model is the one with the best (success rate, mean return) seen
    assert meta["best_eval"]["eval/success_rate"] >= res["last_eval"]["eval/success_rate"]
    spec = TaskSpec(name="balance", action="discrete")
    ctrl = load_controller(make_plant("cartpole", "gymnasium"), spec, {"name": "ppo"}, best)
    assert ctrl.predict(np.zeros((2, 5), np.float32))[0].shape == (2, 1)


def test_stop_metric_ends_training_at_the_passing_evaluation(make_cfg: Any, tmp_path: Path) -> None:
    # an always-true bar stops at the first evaluation, long before the budget
    res = run_train(make_cfg(total_steps=50_000, eval_every=512, eval_episodes=2,
                             stop_metric="eval/mean_length", stop_at=0.0, eval_seed=7),
                    tmp_path / "r")  # fmt: skip
    stopped = res["stopped_early"]
    assert stopped["reason"] == "stop_when" and stopped["env_steps"] < 2048
    assert res["num_timesteps"] < 2048 and len(res["evaluations"]) == 1
    assert res["last_eval"]["eval/mean_length"] == stopped["eval/mean_length"]


def test_a_pruned_run_stops_at_that_evaluation(make_cfg: Any, tmp_path: Path) -> None:
    """``hppo tune``'s pruner is told every evaluation; its "stop" ends training there."""
    told: list[tuple[int, float]] = []

    def prune(steps: int, evaluation: dict[str, float]) -> bool:
        told.append((steps, evaluation["eval/mean_return"]))
        return len(told) == 2

    # beside a stop rule that never fires (the two are told each evaluation in turn)
    res = run_train(make_cfg(total_steps=50_000, eval_every=512, eval_episodes=2,
                             stop_metric="eval/mean_return", stop_at=1e9, eval_seed=7),
                    tmp_path / "r", prune=prune)  # fmt: skip
    stopped = res["stopped_early"]
    assert stopped["reason"] == "pruned" and [s for s, _ in told] == [512, 1024]
    assert res["num_timesteps"] < 1536 and len(res["evaluations"]) == 2  # no final evaluation
    assert res["last_eval"]["eval/mean_return"] == told[-1][1] == stopped["eval/mean_return"]


def test_plateau_ends_training_when_evaluations_stop_improving(
    make_cfg: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """A bar that is never met, and a curve that cannot rise (the longest episode is the
    whole episode from the first evaluation): the plateau rule stops after two more."""
    res = run_train(make_cfg(total_steps=50_000, eval_every=512, eval_episodes=2,
                             stop_metric="eval/mean_length", stop_at=10**9, plateau_evals=2,
                             plateau_delta=0.0 + 1e9, eval_seed=7), tmp_path / "p")  # fmt: skip
    stopped = res["stopped_early"]
    assert stopped["reason"] == "plateau" and stopped["evaluations_without_gain"] == 2
    # three evaluations in training (512, 1024, 1536 steps), then the final model's
    assert [e["env_steps"] for e in res["evaluations"]][:3] == [512.0, 1024.0, 1536.0]
    assert len(res["evaluations"]) == 4 and res["num_timesteps"] < 4 * 512
    assert stopped["best"] == res["evaluations"][0]["eval/mean_length"]
    assert res["stop_rule"]["plateau"] == {"metric": "eval/mean_length", "evaluations": 2,
                                           "delta": 1e9}  # fmt: skip
    assert "its curve plateaued, 2 evaluations without a gain" in capsys.readouterr().out
    with pytest.raises(ConfigError, match="plateau_evals must be a whole number >= 1"):
        run_train(make_cfg(plateau_evals=0, eval_every=512), tmp_path / "q")


def test_a_stop_is_confirmed_on_fresh_episodes(make_cfg: Any, tmp_path: Path) -> None:
    """stop_confirm: the passing evaluation is checked again on other episodes before the
    run stops, and the verdict says what the confirmation measured."""
    res = run_train(make_cfg(total_steps=50_000, eval_every=512, eval_episodes=2,
                             stop_metric="eval/mean_length", stop_at=0.0, stop_confirm=3,
                             eval_seed=7), tmp_path / "c")  # fmt: skip
    stopped = res["stopped_early"]
    assert stopped["reason"] == "stop_when" and len(res["evaluations"]) == 1
    confirmed = stopped["confirmed"]
    assert confirmed["eval/mean_length"] >= 0.0 and res["stop_refuted"] == []
    assert res["stop_rule"]["confirm_episodes"] == 3
    with pytest.raises(ConfigError, match="stop_confirm must be a whole number"):
        run_train(make_cfg(stop_confirm=-1, eval_every=512), tmp_path / "d")


def test_max_seconds_and_bad_stop_settings(make_cfg: Any, tmp_path: Path) -> None:
    res = run_train(make_cfg(total_steps=10**6, eval_episodes=0, max_seconds=1e-6),
                    tmp_path / "t")  # fmt: skip
    assert res["stopped_early"]["reason"] == "max_seconds" and res["num_timesteps"] < 10**6
    with pytest.raises(ConfigError, match="max_seconds must be finite and > 0"):
        run_train(make_cfg(max_seconds=0.0), tmp_path / "z")
    with pytest.raises(ConfigError, match="stop_metric and stop_at go together"):
        run_train(make_cfg(stop_at=0.9, eval_every=512), tmp_path / "b")
    with pytest.raises(ConfigError, match="unknown metric 'eval/sucess_rate'"):
        run_train(make_cfg(stop_metric="eval/sucess_rate", stop_at=0.9, eval_every=512),
                  tmp_path / "c")  # fmt: skip


def test_linear_schedule_decays_lr_and_clip_over_the_budget(make_cfg: Any, tmp_path: Path) -> None:
    cfg = make_cfg(ppo={"preset": "paper", "schedule": "linear", "learning_rate": 1e-3,
                        "clip_range": 0.3}, total_steps=1024, checkpoint_every=0,
                   eval_episodes=0)  # fmt: skip
    run_train(cfg, tmp_path / "lin")
    spec = TaskSpec(name="balance", action="discrete")
    env = VecMonitor(BatchedVecEnv(4, plant=make_plant("cartpole", "gymnasium"), task=spec))
    model = load_for_training(tmp_path / "lin", env)  # rebuilt from the saved settings
    assert model.lr_schedule(1.0) == pytest.approx(1e-3)
    assert model.lr_schedule(0.25) == pytest.approx(2.5e-4)
    assert model.clip_range(0.5) == pytest.approx(0.15)
    with pytest.raises(ConfigError, match="schedule must be one of"):
        run_train(make_cfg(ppo={"preset": "paper", "schedule": "cosine"}), tmp_path / "bad")


def test_a_missing_key_takes_the_schema_default(make_cfg: Any, tmp_path: Path) -> None:
    cfg = make_cfg(total_steps=512, checkpoint_every=0, eval_episodes=0)
    del cfg.experiment["n_envs"]
    run_train(cfg, tmp_path / "d")
    meta = json.loads((tmp_path / "d" / "model_meta.json").read_text())
    assert meta["n_envs"] == ExperimentConfig.n_envs


def test_mixed_evaluation_keeps_best_on_every_scenario_and_says_a_verdict(
    make_cfg: Any, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = make_cfg(total_steps=1024, eval_every=512, eval_episodes=3, checkpoint_every=0,
                   eval_scenarios=["none", "sensor_noise"], estimator={"name": "kalman"},
                   stop_metric="eval/success_rate", stop_at=1.0)  # fmt: skip
    res = run_train(cfg, tmp_path / "m")
    for ev in res["evaluations"]:
        per = [ev["eval/none/success_rate"], ev["eval/sensor_noise/success_rate"]]
        assert ev["eval/success_rate"] == pytest.approx(np.mean(per))
        assert ev["eval/min_success_rate"] == min(per)
    assert res["eval_episodes"] == 6 and res["stop_rule"] == {
        "metric": "eval/success_rate", "bar": 1.0, "confirm_episodes": 0}  # fmt: skip
    best = max(ev["eval/success_rate"] for ev in res["evaluations"])
    out = capsys.readouterr().out
    (line,) = [ln for ln in out.splitlines() if ln.startswith("verdict:")]
    assert f"success {best:.2f} (none " in line and "sensor_noise" in line
    assert ("holds" in line) == (best >= 1.0) and str(tmp_path / "m" / "best") in line


def test_mixed_evaluation_averages_its_scenarios() -> None:
    class Fixed:
        def __init__(self, rate: float) -> None:
            self.rate = rate

        def __call__(self, model: Any) -> dict[str, float]:
            return {k: self.rate for k in EVAL_METRICS}

    mixed = MixedEvaluation({"a": Fixed(0.2), "b": Fixed(1.0)})  # type: ignore[dict-item]
    out = mixed(None)
    assert out["eval/success_rate"] == pytest.approx(0.6)
    assert out["eval/min_success_rate"] == 0.2  # the worst scenario, not the mean
    assert out["eval/a/success_rate"] == 0.2 and out["eval/b/success_rate"] == 1.0
    with pytest.raises(ValueError, match="at least one scenario"):
        MixedEvaluation({})
