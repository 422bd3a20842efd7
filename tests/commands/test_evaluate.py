"""The evaluation path: metrics on hand-made records, CI helpers, batched simulation, files."""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module
from omegaconf import DictConfig

from hppo.commands import evaluate as ev
from hppo.config import builders
from hppo.config.base import ConfigError
from hppo.config.commands import register_configs
from hppo.envs.env import HppoEnv
from hppo.evaluation import simulate as simulation
from hppo.evaluation.metrics import episode_metrics

register_configs()


def compose_eval(*overrides: str) -> DictConfig:
    with initialize_config_module("hppo.conf", version_base="1.3"):
        return compose("evaluate", overrides=list(overrides), return_hydra_config=False)


# -- batched simulation ----------------------------------------------------------------------


def test_batch_rows_equal_single_env_runs() -> None:
    cfg = compose_eval("plant=cartpole", "task=balance", "task.duration=0.5",
                       "controller=lqr", "disturbance=sensor_noise")  # fmt: skip
    plant, spec, dist, ctrl, est = builders.build_evaluation(cfg)
    assert est.name == "kalman"  # the default chain: sensor -> Kalman filter -> controller
    res = simulation.simulate(plant, spec, dist, ctrl, episodes=3, seed=7, record=3,
                              estimator=est)  # fmt: skip
    for i in range(3):
        _, _, _, single, _ = builders.build_evaluation(cfg)
        env = HppoEnv(plant, spec, disturbance=builders.build_disturbance(cfg.disturbance),
                      estimator=builders.build_estimator(cfg.estimator))  # fmt: skip
        obs, info = env.reset(seed=7 + i)
        xs = [info["state"]]
        done, start = False, True
        while not done:
            a, _ = single.predict(obs[None], None, np.array([start]), deterministic=True)
            start = False
            obs, _, term, trunc, info = env.step(a[0])
            xs.append(info["state"])
            done = term or trunc
        assert res.steps[i] == len(xs) - 1
        np.testing.assert_allclose(res.states[i, : len(xs)], np.array(xs), rtol=0, atol=1e-12)


def test_switch_record_matches_controller() -> None:
    cfg = compose_eval("plant=cartpole", "task.duration=3.0", "task.hold_window=1.0",
                       "controller=energy", "controller.switch.kind=verticality")  # fmt: skip
    plant, spec, dist, ctrl, est = builders.build_evaluation(cfg)
    res = simulation.simulate(plant, spec, dist, ctrl, episodes=3, seed=0, estimator=est)
    m = episode_metrics(res)
    assert res.switched and np.all(res.steps == 300)
    np.testing.assert_allclose(m["switch_time_s"], ctrl.first_switch_step * plant.dt)
    np.testing.assert_array_equal(m["n_switches"], ctrl.n_switches)
    assert m["switch_time_s"].notna().all()


SCENARIOS = ["none", "impulse", "sensor_noise", "random_init", "param_mismatch", "actuator",
             "combined"]  # fmt: skip


@pytest.mark.parametrize("plant", ["cartpole", "acrobot"])
@pytest.mark.parametrize("controller", ["lqr", "smc", "smc_paper", "energy"])
def test_every_scenario_runs(plant: str, controller: str) -> None:
    for scenario in SCENARIOS:
        extra = []
        if scenario == "impulse":
            extra = ["disturbance.start=0.1"]
        elif scenario == "combined":
            extra = ["disturbance.impulse.start=0.1"]
        task = "swingup_balance" if controller == "energy" else "balance"  # the balancers'
        cfg = compose_eval(f"plant={plant}", f"controller={controller}", f"task={task}",
                           f"disturbance={scenario}", "task.duration=0.5",
                           "task.hold_window=0.25", *extra)  # fmt: skip
        p, spec, dist, ctrl, est = builders.build_evaluation(cfg)
        res = simulation.simulate(p, spec, dist, ctrl, episodes=2, seed=1, record=1,
                                  estimator=est)  # fmt: skip
        m = episode_metrics(res)
        assert len(m) == 2 and m["mean_abs_u"].notna().all(), (plant, controller, scenario)
        assert (res.impulse is not None) == (scenario in ("impulse", "combined"))
        assert m["recovery_time_s"].isna().all() or res.impulse is not None


# -- the Hydra task --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "plots"),
    [
        (["plant=cartpole", "controller=energy", "task.duration=2.0", "task.hold_window=1.0"],
         ["angles.png", "cart.png", "input.png", "verticality.png"]),
        (["plant=acrobot", "task=balance", "controller=lqr", "task.duration=2.0",
          "task.hold_window=1.0"],
         ["angles.png", "input.png", "verticality.png"]),
    ],
)  # fmt: skip
def test_run_evaluate_writes_everything(
    tmp_path: Path, overrides: list[str], plots: list[str], capsys: pytest.CaptureFixture[str]
) -> None:
    cfg = compose_eval(*overrides, "episodes=4", "experiment.trajectories=2")
    out = ev.run_evaluate(cfg, tmp_path / "run", command="hppo evaluate " + " ".join(overrides))
    files = {p.name for p in (tmp_path / "run").iterdir()}
    assert set(ev.OUTPUT_FILES) | set(plots) <= files
    df = pd.read_csv(tmp_path / "run" / "episodes.csv")
    assert list(df.columns[:8]) == ["run", "plant", "preset", "task", "controller", "scenario",
                                    "seed", "episode"]  # fmt: skip
    assert len(df) == 4 and list(df["seed"]) == [0, 1, 2, 3]
    traj = pd.read_csv(tmp_path / "run" / "trajectories.csv")
    assert sorted(traj["episode"].unique()) == [0, 1]
    assert len(traj) == int(df["steps"][:2].sum()) + 2  # samples 0..L per episode
    md = (tmp_path / "run" / "summary.md").read_text()
    assert "Command: `hppo evaluate" in md and "dt = 0.01 s" in md and "preset `paper`" in md
    assert out["episodes"] == 4 and 0.0 <= out["success_rate"] <= 1.0
    assert "success_rate" in capsys.readouterr().out
    with pytest.raises(FileExistsError, match="never overwrites"):
        ev.run_evaluate(cfg, tmp_path / "run", command="again")


def test_same_seed_same_bytes(tmp_path: Path) -> None:
    ov = ["plant=cartpole", "controller=smc", "task=balance", "task.duration=1.0",
          "disturbance=combined", "episodes=3", "plots=false"]  # fmt: skip
    for name, seed in (("a", 5), ("b", 5), ("c", 6)):
        ev.run_evaluate(compose_eval(*ov, f"seed={seed}"), tmp_path / name, command="x")
    for f in ("episodes.csv", "trajectories.csv", "summary.csv"):
        assert (tmp_path / "a" / f).read_bytes() == (tmp_path / "b" / f).read_bytes(), f
    a = pd.read_csv(tmp_path / "a" / "trajectories.csv")
    c = pd.read_csv(tmp_path / "c" / "trajectories.csv")
    assert not np.allclose(a["theta"][:50], c["theta"][:50])


def test_classical_controller_on_discrete_actions_fails_before_simulating(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def boom(*a: Any, **k: Any) -> None:
        raise AssertionError("simulated despite a bad config")

    monkeypatch.setattr(ev, "simulate", boom)
    cfg = compose_eval("controller=lqr", "task=balance", "task.action=discrete")
    with pytest.raises(ConfigError, match="continuous") as e:
        ev.run_evaluate(cfg, tmp_path / "run")
    assert "ppo/hybrid" in str(e.value)
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_ppo_without_rl_or_model_is_a_config_error(tmp_path: Path) -> None:
    cfg = compose_eval("controller=ppo", "episodes=1")
    has_rl = importlib.util.find_spec("hppo.rl.policy") is not None
    with pytest.raises(ConfigError, match="model=" if has_rl else "hppo.rl"):
        ev.run_evaluate(cfg, tmp_path / "run")
