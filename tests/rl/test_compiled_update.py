"""``ppo.update=compiled``: PPO's update as one numba loop (:mod:`hppo.rl.compiled_update`)
and the policy's compiled forward pass (:mod:`hppo.rl.compiled_policy`) and rollouts
(:mod:`hppo.rl.compiled_rollouts`), checked against torch and SB3."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecNormalize
from torch.nn import functional as F

from hppo.envs.vector import BatchedVecEnv
from hppo.rl import compiled_policy as cp
from hppo.rl import compiled_rollouts as cr
from hppo.rl import compiled_update as cu
from hppo.rl.ppo import HppoPPO, PPOSettings, build_ppo

#: (pi_layers, vf_layers): depths 1, 2 (the presets') and 3, each net its own widths, and
#: policy and value nets of different depths
ARCHS = [
    pytest.param((24,), (40,), id="1x"),
    pytest.param((64, 64), (64, 64), id="2x64"),
    pytest.param((32, 48, 16), (24, 40, 8), id="3x"),
    pytest.param((16,), (32, 24, 8), id="pi1-vf3"),
    pytest.param((40, 24, 16), (12, 20), id="pi3-vf2"),
]


@pytest.mark.parametrize(("pi", "vf"), ARCHS)
@pytest.mark.parametrize("activation", [torch.nn.ReLU, torch.nn.Tanh])
@pytest.mark.parametrize("action", ["discrete", "continuous"])
def test_minibatch_gradient_equals_torch_autograd(
    action: str, activation: type, pi: tuple[int, ...], vf: tuple[int, ...]
) -> None:
    # SB3's loss for one minibatch (clipped surrogate + value + entropy), backward by
    # torch, against the hand-written backward pass
    env = BatchedVecEnv(4, task="balance", action=action)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, seed=1,
                policy_kwargs={"activation_fn": activation,
                               "net_arch": {"pi": list(pi), "vf": list(vf)}})  # fmt: skip
    assert cp.unsupported(model) is None
    if action == "continuous":
        with torch.no_grad():
            model.policy.log_std.fill_(-0.3)
    flat = cp.FlatPolicy(model)
    assert list(flat.net.pi_widths) == list(pi) and list(flat.net.vf_widths) == list(vf)
    assert len(flat.params) == len(list(model.policy.parameters()))  # every parameter
    rng = np.random.default_rng(0)
    B = 64
    X = rng.normal(size=(B, 5)).astype(np.float32)
    if action == "discrete":
        A = rng.integers(0, 2, size=(B, 1)).astype(np.float32)
        acts = torch.as_tensor(A).long().flatten()
    else:
        A = rng.normal(size=(B, 1)).astype(np.float32)
        acts = torch.as_tensor(A)
    with torch.no_grad():
        logp0 = model.policy.evaluate_actions(torch.as_tensor(X), acts)[1].numpy()
    old = (logp0 + rng.normal(scale=0.3, size=B)).astype(
        np.float32
    )  # ratios on both sides of the clip
    adv = rng.normal(size=B).astype(np.float32)
    ret = rng.normal(size=B).astype(np.float32)
    values, logp, entropy = model.policy.evaluate_actions(torch.as_tensor(X), acts)
    a = torch.as_tensor(adv)
    a = (a - a.mean()) / (a.std() + 1e-8)
    ratio = torch.exp(logp - torch.as_tensor(old))
    pg = -torch.min(a * ratio, a * torch.clamp(ratio, 0.8, 1.2)).mean()
    vl = F.mse_loss(torch.as_tensor(ret), values.flatten())
    loss = pg + 0.01 * -entropy.mean() + 0.5 * vl
    model.policy.optimizer.zero_grad()
    loss.backward()
    want = torch.cat([p.grad.reshape(-1) for p in flat.params]).numpy()
    got = np.zeros_like(flat.grad)
    stats = cu.minibatch_gradient(
        cu.Rollout(obs=X, actions=A, old_log_prob=old, advantages=adv, returns=ret), flat.net,
        flat.theta.numpy(), got, cu.Loss(clip_range=0.2, ent_coef=0.01, vf_coef=0.5,
                                         normalize_advantage=True),
    )  # fmt: skip
    clipped = float(((ratio.detach() - 1).abs() > 0.2).float().mean())
    assert 0.05 < clipped < 0.95  # both sides of the clip exercised
    np.testing.assert_allclose(got, want, rtol=1e-4, atol=1e-6)
    np.testing.assert_allclose(stats.policy_gradient_loss, pg.item(), rtol=1e-5)
    np.testing.assert_allclose(stats.clip_fraction, clipped, rtol=1e-6)
    np.testing.assert_allclose(stats.value_loss, vl.item(), rtol=1e-5)
    np.testing.assert_allclose(stats.entropy_loss, -entropy.mean().item(), rtol=1e-5)


def _params(model: PPO) -> np.ndarray:
    return torch.cat([p.detach().flatten() for p in model.policy.parameters()]).numpy().copy()


@pytest.mark.parametrize(("pi", "vf"), ARCHS)
@pytest.mark.parametrize("action", ["discrete", "continuous"])
def test_one_update_matches_sb3(action: str, pi: tuple[int, ...], vf: tuple[int, ...]) -> None:
    # one rollout (SB3's own collection for both), 4 epochs x 16 minibatches with Adam and KL
    # early stopping armed: the compiled update lands where SB3's does, to float32 rounding
    out = {}
    for update in ("torch", "compiled"):
        settings = PPOSettings.from_preset("paper", rollout_batch=1024, n_epochs=4,
                                           target_kl=0.03, update=update, pi_layers=pi,
                                           vf_layers=vf)  # fmt: skip
        env = VecNormalize(BatchedVecEnv(16, task="balance", action=action), gamma=0.99)
        model = build_ppo(env, settings, seed=0)
        start = _params(model)
        model._setup_learn(1024)
        cb = CallbackList([])
        cb.init_callback(model)
        PPO.collect_rollouts(model, model.env, cb, model.rollout_buffer, model.n_steps)
        model.train()
        out[update] = _params(model)
        assert model._n_updates >= 1
    # float32 rounding: sums in another order, the two trajectories a few 1e-7 apart; where
    # a ReLU's input sits at its kink, Adam can carry a parameter with next to no gradient
    # (sqrt(v) ~ eps) further (one of 4075 by 1.1e-4 for 3x, seed 0, discrete; tanh: none)
    diff = np.abs(out["compiled"] - out["torch"])
    assert (diff > 1e-5).mean() < 1e-3 and diff.max() < 1e-3, (diff.max(), (diff > 1e-5).sum())
    assert np.abs(out["compiled"] - start).max() > 1e-3  # the update moved the parameters


@pytest.mark.parametrize(("pi", "vf"), ARCHS)
@pytest.mark.parametrize("activation", ["relu", "tanh"])
@pytest.mark.parametrize("action", ["discrete", "continuous"])
def test_the_compiled_rollout_forward_equals_the_policys(
    action: str, activation: str, pi: tuple[int, ...], vf: tuple[int, ...]
) -> None:
    """Actions, values and log-probabilities of the compiled forward pass are the torch
    policy's for the same noise (Gaussian: mean + std * noise; discrete: the inverse CDF)."""
    env = BatchedVecEnv(4, task="balance", action=action)
    settings = PPOSettings.from_preset("paper", update="compiled", activation=activation,
                                       pi_layers=pi, vf_layers=vf)  # fmt: skip
    model = build_ppo(env, settings, seed=3)
    if action == "continuous":
        with torch.no_grad():
            model.policy.log_std.fill_(-0.4)
    flat = cp.flat_policy(model)
    rng = np.random.default_rng(1)
    obs = rng.normal(size=(300, 5)).astype(np.float32)
    k = 1 if action == "continuous" else 2
    noise = (rng.normal(size=(300, 1)) if action == "continuous"
             else rng.random((300, 1))).astype(np.float32)  # fmt: skip
    a, v, logp = cr.act(obs, flat.theta.numpy(), flat.net, noise)
    with torch.no_grad():
        t_obs = torch.as_tensor(obs)
        dist = model.policy.get_distribution(t_obs)
        values = model.policy.predict_values(t_obs)[:, 0].numpy()
        if action == "continuous":
            mean = dist.distribution.mean.numpy()
            std = dist.distribution.stddev.numpy()
            np.testing.assert_allclose(a, mean + std * noise, rtol=1e-5, atol=1e-6)
            want_logp = dist.log_prob(torch.as_tensor(a)).numpy()
        else:
            probs = dist.distribution.probs.numpy()
            want_a = (noise >= np.cumsum(probs, axis=1)).sum(axis=1, keepdims=True)
            np.testing.assert_array_equal(a, np.minimum(want_a, k - 1))
            want_logp = dist.log_prob(torch.as_tensor(a[:, 0]).long()).numpy()
            assert len(np.unique(a)) == k  # both actions drawn
    np.testing.assert_allclose(v, values, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(logp, want_logp, rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(cr.values_of(obs, flat.theta.numpy(), flat.net), values,
                               rtol=1e-5, atol=1e-6)  # fmt: skip


def test_compiled_rollouts_fill_the_buffer_as_sb3_does() -> None:
    """The compiled collection fills SB3's rollout buffer (returns and advantages from the
    same GAE) and calls the callbacks with SB3's locals; time-outs are bootstrapped."""
    settings = PPOSettings.from_preset("paper", rollout_batch=256, n_epochs=1, update="compiled")
    env = BatchedVecEnv(4, task="balance", action="discrete", task_options={"duration": 0.3})
    model = build_ppo(env, settings, seed=0)
    seen: dict[str, Any] = {}

    class Spy(BaseCallback):
        def _on_step(self) -> bool:
            seen.setdefault("keys", set(self.locals))
            seen["dones"] = seen.get("dones", 0) + int(np.sum(self.locals["dones"]))
            return True

    model.learn(256, callback=Spy())
    assert {"infos", "dones", "rewards", "actions", "new_obs"} <= seen["keys"]
    assert seen["dones"] > 0  # episodes of 15 steps ended (time-outs: bootstrapped)
    buf = model.rollout_buffer
    assert buf.full and np.isfinite(buf.returns).all() and np.isfinite(buf.advantages).all()
    np.testing.assert_allclose(buf.returns, buf.advantages + buf.values, rtol=1e-6)
    assert set(np.unique(buf.actions)) <= {0.0, 1.0}


def test_compiled_training_saves_loads_and_resumes(tmp_path: Path) -> None:
    settings = PPOSettings.from_preset("paper", rollout_batch=256, n_epochs=2, update="compiled")
    model = build_ppo(BatchedVecEnv(4, task="balance", action="discrete"), settings, seed=0)
    model.learn(512)
    adam = model.policy.optimizer.state[next(iter(model.policy.parameters()))]
    assert float(adam["step"]) == 2 * 2 * (256 // 64)  # rollouts x epochs x minibatches
    model.save(tmp_path / "m.zip")
    again = HppoPPO.load(
        tmp_path / "m.zip", env=BatchedVecEnv(4, task="balance", action="discrete")
    )
    assert again.update == "compiled"
    np.testing.assert_array_equal(_params(again), _params(model))
    obs = np.zeros((1, 5), dtype=np.float32)
    assert again.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]
    again.learn(256, reset_num_timesteps=False)  # Adam's step count carries on from the file
    assert (
        float(again.policy.optimizer.state[next(iter(again.policy.parameters()))]["step"])
        == 2 * 2 * 4 + 2 * 4
    )
    assert not np.array_equal(_params(again), _params(model))
    plain = PPO.load(tmp_path / "m.zip")  # an ordinary SB3 zip
    assert plain.predict(obs, deterministic=True)[0] == model.predict(obs, deterministic=True)[0]


def test_unsupported_policy_is_refused_by_name(make_cfg: Any, tmp_path: Path) -> None:
    from hppo.commands.train import run_train

    # a linear policy (no hidden layers): SB3's update trains it, the compiled one refuses
    cfg = make_cfg(ppo={"preset": "paper", "rollout_batch": 256, "batch_size": 64,
                        "n_epochs": 1, "pi_layers": [], "update": "compiled"})  # fmt: skip
    with pytest.raises(
        ValueError,
        match=r"ppo.update=compiled does not support a policy or value net without hidden "
        r"layers \(ppo.pi_layers=\[\] .*ppo.update=torch",
    ):
        run_train(cfg, tmp_path / "run")
    with pytest.raises(ValueError, match="ppo update must be one of"):
        PPOSettings(update="jit")


@pytest.mark.parametrize(
    ("kwargs", "policy_kwargs", "why"),
    [
        ({}, {"net_arch": {"pi": [16], "vf": []}}, "without hidden layers"),
        ({}, {"activation_fn": torch.nn.SiLU}, r"activation \['SiLU'\]"),
        ({}, {"activation_fn": torch.nn.LeakyReLU}, r"activation \['LeakyReLU'\]"),
        ({"clip_range_vf": 0.2}, {}, "value clipping"),
        ({"use_sde": True}, {}, "state-dependent exploration"),
        ({}, {"optimizer_class": torch.optim.SGD}, "an optimizer other than Adam"),
        ({}, {"share_features_extractor": False}, "separate feature extractors"),
        ({}, {"net_arch": {"pi": [16, 8, 4, 4], "vf": [3]}}, None),  # any depths and widths
    ],
)
def test_unsupported_names_what_is_not_supported(
    kwargs: dict[str, Any], policy_kwargs: dict[str, Any], why: str | None
) -> None:
    env = BatchedVecEnv(2, task="balance", action="continuous")
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, policy_kwargs=policy_kwargs,
                **kwargs)  # fmt: skip
    got = cp.unsupported(model)
    if why is None:
        assert got is None
    else:
        assert got is not None and re.search(why, got), got
