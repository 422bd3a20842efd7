"""hppo's PPO against Stable-Baselines3's: the same numbers, computed faster."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecNormalize

from hppo.envs.vector import BatchedVecEnv
from hppo.rl.ppo import ACTIVATIONS, HppoPPO, PPOSettings, build_ppo


def _params(model: PPO) -> np.ndarray:
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy()


@pytest.mark.parametrize("action", ["discrete", "continuous"])
def test_hppo_ppo_trains_bit_identically_to_sb3(action: str) -> None:
    # build_ppo's model with SB3's own code (ppo.update=torch: foreach Adam, no per-minibatch
    # distribution validation) against SB3's PPO with SB3's own defaults, same settings, seed
    settings = PPOSettings.from_preset("paper", rollout_batch=256, n_epochs=3, target_kl=0.05,
                                       update="torch")  # fmt: skip

    def venv() -> VecNormalize:
        env = BatchedVecEnv(4, plant="cartpole", task="balance", action=action)
        return VecNormalize(env, gamma=settings.gamma_for(0.02))

    # each model right before its training: building one seeds torch's global generator
    ours = build_ppo(venv(), settings, seed=3)
    assert isinstance(ours, HppoPPO)
    assert ours.policy.optimizer.defaults["foreach"] is True
    start = _params(ours)
    ours.learn(1024)
    theirs = PPO(
        "MlpPolicy", venv(), learning_rate=settings.learning_rate, n_steps=64,
        batch_size=settings.batch_size, n_epochs=3, gamma=settings.gamma_for(0.02),
        gae_lambda=settings.gae_lambda, clip_range=settings.clip_range,
        ent_coef=settings.ent_coef, vf_coef=settings.vf_coef,
        max_grad_norm=settings.max_grad_norm, target_kl=0.05,
        policy_kwargs={"net_arch": {"pi": [64, 64], "vf": [64, 64]},
                       "activation_fn": ACTIVATIONS[settings.activation]},
        seed=3, device="cpu",
    )  # fmt: skip
    np.testing.assert_array_equal(start, _params(theirs))
    theirs.learn(1024)
    assert ours._n_updates == theirs._n_updates > 0
    np.testing.assert_array_equal(_params(ours), _params(theirs))
    # validation is back on after the update (rollouts still catch a NaN policy)
    assert torch.distributions.Distribution._validate_args


def test_one_torch_thread_limits_every_thread_pool_the_update_uses() -> None:
    # in a fresh process: thread limits are per process and the libraries load lazily;
    # SciPy's OpenBLAS (numba's matrix products) loads after torch's and NumPy's
    code = (
        "import json; from hppo.rl.ppo import one_torch_thread; one_torch_thread()\n"
        "import scipy.linalg, hppo.rl.compiled_update\n"
        "from threadpoolctl import threadpool_info\n"
        "print(json.dumps([[i['filepath'], i['num_threads']] for i in threadpool_info()]))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    pools = json.loads(out.stdout.strip().splitlines()[-1])
    # SciPy's own OpenBLAS (libscipy_openblas-*.so; NumPy's is libscipy_openblas64_-*.so)
    assert any(Path(path).name.startswith("libscipy_openblas-") for path, _ in pools)
    assert {path: n for path, n in pools if n != 1} == {}
