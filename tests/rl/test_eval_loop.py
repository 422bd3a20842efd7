"""The training-time evaluation (the toolkit's episode loop) against the VecEnv loop it replaced.

:class:`hppo.rl.train_evaluation.PolicyEvaluation` runs the model as a
``PPOController`` (inside ``SwitchedController`` for the hybrid) through
:func:`hppo.envs.rollout.run_episodes`.  Before, the evaluation stepped the
training env itself (``BatchedVecEnv`` / ``HybridVecEnv`` without shaping)
with the model's actions; :func:`vecenv_episodes` is a copy of that loop.
Both must give the same evaluation of the same trained model: counts exactly,
returns and verticalities to float rounding (the VecEnv rewards are float32).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from hppo.commands.train import run_train
from hppo.commands.train_envs import EnvFactory
from hppo.config.builders import build_plant, build_task
from hppo.rl.model_io import load_for_training


def vecenv_episodes(venv: VecEnv, norm: VecNormalize, model: PPO, max_steps: int,
                    seed: int) -> dict[str, np.ndarray]:  # fmt: skip
    """The old evaluation loop: one episode per row of ``venv``, the model's actions."""
    n = venv.num_envs
    venv.seed(seed)
    obs = venv.reset()
    ret = np.zeros(n)
    length = np.zeros(n, dtype=np.int64)
    success = np.zeros(n, dtype=bool)
    switched = np.zeros(n, dtype=bool)
    max_v = np.full(n, -np.inf)
    running = np.ones(n, dtype=bool)
    for _ in range(max_steps):
        actions, _ = model.predict(norm.normalize_obs(np.asarray(obs)), deterministic=True)
        obs, reward, dones, infos = venv.step(actions)
        ret += np.where(running, reward, 0.0)
        length += running
        for i in np.flatnonzero(np.asarray(dones) & running):
            success[i] = bool(infos[i].get("is_success", False))
            switched[i] = bool(infos[i].get("switched", False))
            max_v[i] = infos[i].get("max_verticality", max_v[i])
        running &= ~np.asarray(dones, dtype=bool)
        if not running.any():
            break
    return {"eval/mean_return": ret, "eval/success_rate": success, "eval/mean_length": length,
            "eval/max_verticality": max_v, "eval/switch_rate": switched}  # fmt: skip


CASES: dict[str, dict[str, Any]] = {
    # discrete actions held for 2 periods; episodes end at the angle limit at any period
    "ppo-cartpole": {
        "plant": {"name": "cartpole", "preset": "gymnasium"},
        "task": {"name": "balance", "action": "discrete", "start_spread": 0.15},
        "action_repeat": 2,
    },
    # the hybrid: a rule that fires just off hanging (and releases), so the balancer takes over
    # in most rows, some fall back; sensor noise (drawn from the rows' generators)
    "hybrid-acrobot": {
        "plant": {"name": "acrobot", "preset": "paper"},
        "task": {"name": "swingup_balance", "action": "continuous", "duration": 3.0,
                 "hold_window": 1.0},
        "controller": {"name": "hybrid", "balancer": {"name": "smc", "variant": "designed"},
                       "switch": {"kind": "verticality", "threshold": -0.999, "release": -0.9995}},
        "disturbance": {"name": "sensor_noise", "angle_std": 0.01, "rate_std": 0.05,
                        "position_std": 0.0, "velocity_std": 0.0},
    },
}  # fmt: skip


@pytest.mark.parametrize("case", sorted(CASES))
def test_evaluation_matches_the_vecenv_loop(case: str, make_cfg: Any, tmp_path: Path) -> None:
    cfg = make_cfg(**CASES[case], total_steps=2048, checkpoint_every=0, eval_episodes=0)
    run_train(cfg, tmp_path / "run")
    factory = EnvFactory(cfg, build_plant(cfg.plant), build_task(cfg.task))
    factory.shaping = False  # the old evaluation env had no shaping bonus
    # one row per episode; the saved model is rebuilt on this env, so 16 divides its rollout (512)
    episodes, seed = 16, 10_000
    venv = factory(episodes)
    model = load_for_training(tmp_path / "run", VecMonitor(venv))
    norm = model.get_vec_normalize_env()
    assert norm is not None
    old = vecenv_episodes(venv, norm, model, factory.spec.max_steps(factory.plant.dt), seed)
    new = factory.evaluation(episodes, seed)(model)
    for k in ("eval/success_rate", "eval/mean_length", "eval/switch_rate"):
        assert new[k] == float(np.mean(old[k])), k
    for k in ("eval/mean_return", "eval/max_verticality"):
        assert new[k] == pytest.approx(float(np.mean(old[k])), rel=1e-6, abs=1e-9), k
    # the episodes differ among themselves, so equal means carry information
    assert np.unique(old["eval/mean_return"]).size > 1
    if case.startswith("hybrid"):
        assert 0 < new["eval/switch_rate"]
