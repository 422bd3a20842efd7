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

from hppo.envs.env import HppoEnv
from hppo.experiments import evaluate as ev
from hppo.experiments.builders import ConfigError
from hppo.experiments.config import register_configs

register_configs()


def compose_eval(*overrides: str) -> DictConfig:
    with initialize_config_module("hppo.conf", version_base="1.3"):
        return compose("evaluate", overrides=list(overrides), return_hydra_config=False)


def record(
    err_deg: Any,
    *,
    dt: float = 0.1,
    v: Any = None,
    u: Any = None,
    mode: Any = None,
    cart_x: Any = None,
    switched: bool = False,
    impulse: tuple[float, float] | None = None,
) -> ev.EvalResult:
    """One episode of L = len(err_deg) - 1 steps, one angle, from hand-made samples."""
    e = np.deg2rad(np.asarray(err_deg, dtype=float))
    K = e.size
    L = K - 1
    uu = np.full(K, np.nan)
    if u is not None:
        uu[:L] = u
    return ev.EvalResult(
        dt=dt,
        angle_errors=e.reshape(1, K, 1),
        verticality=np.asarray(np.cos(e) if v is None else v, dtype=float).reshape(1, K),
        u=uu.reshape(1, K),
        cart_x=None if cart_x is None else np.asarray(cart_x, dtype=float).reshape(1, K),
        mode=np.full((1, K), np.nan) if mode is None else np.asarray(mode, float).reshape(1, K),
        steps=np.array([L]),
        end_reason=np.array(["time_limit"]),
        success=np.array([True]),
        switched=switched,
        impulse=impulse,
    )


# -- metrics on hand-made records ------------------------------------------------------------


def test_rms_angle_error_whole_episode_and_after_swingup() -> None:
    errs = [1.0, 2.0, 3.0, 4.0]
    m = ev.episode_metrics(record(errs), balanced_from="start").iloc[0]
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt(np.mean(np.square(errs))))
    # swing-up: first sample with |e| < 20 deg is k = 2 -> balanced part is (10, 4, 2)
    m = ev.episode_metrics(record([170.0, 30.0, 10.0, 4.0, -2.0])).iloc[0]
    assert m["swingup_time_s"] == pytest.approx(0.2)
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt((100 + 16 + 4) / 3))
    assert np.isnan(m["switch_time_s"]) and m["n_switches"] == 0
    # never swung up: no balanced part
    m = ev.episode_metrics(record([170.0, 150.0, 90.0])).iloc[0]
    assert np.isnan(m["swingup_time_s"]) and np.isnan(m["rms_angle_error_deg"])
    assert np.isnan(m["verticality_score"])


def test_late_max_error_is_over_the_second_half() -> None:
    # L = 6 steps: samples k >= 3 are the second half -> max(|-2|, 1, 0.5, 0.2) = 2
    m = ev.episode_metrics(record([20.0, 9.0, 5.0, -2.0, 1.0, 0.5, 0.2])).iloc[0]
    assert m["late_max_error_deg"] == pytest.approx(2.0)


def test_switch_time_count_and_balanced_part_after_switch() -> None:
    r = record([50.0, 30.0, 6.0, 3.0, 1.0, 2.0], mode=[0, 0, 1, 0, 1, 1], switched=True)
    m = ev.episode_metrics(r).iloc[0]
    assert m["switch_time_s"] == pytest.approx(0.2)
    assert m["n_switches"] == 3  # 0->1, 1->0, 0->1 among the inputs u_0..u_4
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt((36 + 9 + 1 + 4) / 4))
    v = np.cos(np.deg2rad([6.0, 3.0, 1.0, 2.0]))
    assert m["verticality_score"] == pytest.approx(v.mean())


def test_recovery_time_of_a_synthetic_step() -> None:
    # pulse over [0.2, 0.3) s, dt 0.1: first sample after it is k = 3
    errs = [0.1, 0.1, 0.1, 2.0, 1.0, 0.6, 0.4, 0.2, 0.1, 0.0]
    m = ev.episode_metrics(record(errs, impulse=(0.2, 0.3))).iloc[0]
    assert m["recovery_steps"] == 3 and m["recovery_time_s"] == pytest.approx(0.3)
    # leaving the tolerance again later postpones recovery
    errs2 = [0.1, 0.1, 0.1, 2.0, 0.4, 0.4, 0.7, 0.2, 0.1, 0.0]
    assert ev.episode_metrics(record(errs2, impulse=(0.2, 0.3)))["recovery_steps"][0] == 4
    # within tolerance right after the pulse: 0
    assert ev.episode_metrics(record([0.1] * 6, impulse=(0.2, 0.3)))["recovery_steps"][0] == 0
    # never back within 0.5 deg, or no push at all: NaN
    never = [0.1, 0.1, 0.1, 2.0, 1.0, 1.0]
    assert np.isnan(ev.episode_metrics(record(never, impulse=(0.2, 0.3)))["recovery_time_s"][0])
    assert np.isnan(ev.episode_metrics(record(errs))["recovery_time_s"][0])
    # episode over before the pulse ended: NaN
    assert np.isnan(ev.episode_metrics(record([0.1] * 3, impulse=(0.2, 0.5)))["recovery_steps"][0])


def test_longest_hold() -> None:
    # hold needs v > 0.9 and |e| < 2 deg: samples 1-3 (3) and 5-9 (5, broken at 4 by v)
    errs = [5.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 3.0]
    v = [1.0, 1.0, 1.0, 1.0, 0.8, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    m = ev.episode_metrics(record(errs, v=v)).iloc[0]
    assert m["longest_hold_s"] == pytest.approx(0.4)  # 5 samples span 4 dt
    assert ev.episode_metrics(record([5.0, 5.0]))["longest_hold_s"][0] == 0.0


def test_effort_total_variation_and_cart_excursion() -> None:
    r = record([0.0] * 5, dt=0.5, u=[0.0, 1.0, -1.0, 1.0], cart_x=[0.0, 0.5, -1.5, 1.0, 0.2])
    m = ev.episode_metrics(r).iloc[0]
    assert m["mean_abs_u"] == pytest.approx(0.75)
    assert m["rms_u"] == pytest.approx(np.sqrt(0.75))
    assert m["tv_u_per_s"] == pytest.approx((1 + 2 + 2) / (4 * 0.5))
    assert m["max_abs_x"] == pytest.approx(1.5)
    assert np.isnan(ev.episode_metrics(record([0.0] * 3, u=[1.0, 1.0]))["max_abs_x"][0])


def test_samples_after_the_end_are_ignored() -> None:
    r = record([1.0, 1.0, 1.0, 9.0, 9.0], u=[1.0, 1.0, 5.0, 5.0])
    r.steps = np.array([2])  # ended after 2 steps: samples 0..2, inputs 0..1
    m = ev.episode_metrics(r, balanced_from="start").iloc[0]
    assert m["rms_angle_error_deg"] == pytest.approx(1.0)
    assert m["mean_abs_u"] == pytest.approx(1.0) and m["tv_u_per_s"] == 0.0
    assert m["duration_s"] == pytest.approx(0.2)


# -- batched simulation ----------------------------------------------------------------------


def test_batch_rows_equal_single_env_runs() -> None:
    cfg = compose_eval("plant=cartpole", "task=balance", "task.duration=0.5",
                       "controller=lqr", "disturbance=sensor_noise")  # fmt: skip
    plant, spec, dist, ctrl = ev.build_evaluation(cfg)
    res = ev.simulate(plant, spec, dist, ctrl, episodes=3, seed=7, record=3)
    for i in range(3):
        _, _, _, single = ev.build_evaluation(cfg)
        env = HppoEnv(plant, spec, disturbance=ev.builders.build_disturbance(cfg.disturbance))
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
    plant, spec, dist, ctrl = ev.build_evaluation(cfg)
    res = ev.simulate(plant, spec, dist, ctrl, episodes=3, seed=0)
    m = ev.episode_metrics(res)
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
        cfg = compose_eval(f"plant={plant}", f"controller={controller}",
                           f"disturbance={scenario}", "task.duration=0.5",
                           "task.hold_window=0.25", *extra)  # fmt: skip
        p, spec, dist, ctrl = ev.build_evaluation(cfg)
        res = ev.simulate(p, spec, dist, ctrl, episodes=2, seed=1, record=1)
        m = ev.episode_metrics(res)
        assert len(m) == 2 and m["mean_abs_u"].notna().all(), (plant, controller, scenario)
        assert (res.impulse is not None) == (scenario in ("impulse", "combined"))
        assert m["recovery_time_s"].isna().all() or res.impulse is not None


# -- the Hydra task --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("overrides", "plots"),
    [
        (["plant=cartpole", "controller=energy", "task.duration=2.0", "task.hold_window=1.0"],
         ["angles.png", "cart.png", "input.png", "verticality.png"]),
        (["plant=acrobot", "controller=lqr", "task.duration=2.0", "task.hold_window=1.0"],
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
    cfg = compose_eval("controller=lqr", "task.action=discrete")
    with pytest.raises(ConfigError, match="continuous") as e:
        ev.run_evaluate(cfg, tmp_path / "run")
    assert "ppo/hybrid" in str(e.value)
    assert not (tmp_path / "run").exists() or not any((tmp_path / "run").iterdir())


def test_ppo_without_rl_or_model_is_a_config_error(tmp_path: Path) -> None:
    cfg = compose_eval("controller=ppo", "episodes=1")
    has_rl = importlib.util.find_spec("hppo.rl.policy") is not None
    with pytest.raises(ConfigError, match="model=" if has_rl else "hppo.rl"):
        ev.run_evaluate(cfg, tmp_path / "run")
