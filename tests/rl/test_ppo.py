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


@pytest.mark.parametrize("action", ["discrete", "continuous"])
def test_deterministic_actions_are_sb3_predicts_bit_for_bit(action: str) -> None:
    # the evaluation's fast path against SB3's predict, on a policy trained a little (so
    # its weights are not the initial ones); the Gaussian's output layer is made large, so
    # that its means reach past the action bounds and are clipped the same way
    from hppo.rl.policy import deterministic_actions

    env = BatchedVecEnv(4, plant="cartpole", task="balance", action=action)
    model = build_ppo(VecNormalize(env), PPOSettings.from_preset("paper", rollout_batch=256,
                                                                 n_epochs=2), seed=1)  # fmt: skip
    model.learn(512)
    model.policy.set_training_mode(True)  # left in training mode, as a training run leaves it
    if action == "continuous":
        with torch.no_grad():  # means well beyond the action bounds, so the clip matters
            w = model.policy.action_net.weight
            w.copy_(torch.linspace(-20.0, 20.0, w.numel()).reshape(w.shape))
    dim = model.observation_space.shape[0]
    obs = np.random.default_rng(0).normal(0.0, 1.0, (257, dim)).astype(np.float32)
    fast = deterministic_actions(model, obs)
    assert fast is not None and not model.policy.training
    slow, _ = model.predict(obs, deterministic=True)
    assert fast.dtype == slow.dtype and fast.shape == slow.shape
    assert np.array_equal(fast, slow)
    if action == "continuous":  # the clip was exercised, at both bounds
        assert (slow == 1.0).any() and (slow == -1.0).any()
    else:
        assert len(set(slow.tolist())) == 2
