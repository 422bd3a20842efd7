"""Rollouts with SB3's ``MlpPolicy`` evaluated compiled (``ppo.update=compiled``).

:func:`collect_rollouts` is SB3's ``collect_rollouts`` line for line, but it evaluates
the policy and value nets with the compiled forward pass
(:func:`hppo.rl.compiled_policy.mlp_forward`, through :func:`act` and :func:`values_of`)
instead of torch's, for the few rows of a vector env per step, where torch's per-call
overhead is most of the time.  Actions are sampled from torch's generator, as SB3
samples them (Gaussian: ``mean + std * randn``; discrete: the inverse of the
categorical CDF at ``rand``), so ``set_random_seed`` seeds them; the callbacks see the
same locals.  The policy's flat buffers and what is supported:
:mod:`hppo.rl.compiled_policy`.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.rl.compiled_policy import LOG_SQRT_2PI, Net, flat_policy, layer_offsets, mlp_forward


def collect_rollouts(model: Any, env: Any, callback: Any, rollout_buffer: Any,
                     n_rollout_steps: int) -> bool:  # fmt: skip
    """SB3's ``OnPolicyAlgorithm.collect_rollouts`` with the policy's forward pass compiled.

    Through :func:`act` and :func:`values_of` (module docstring).
    """
    import torch as th

    flat = flat_policy(model)
    assert model._last_obs is not None, "No previous observation was provided"
    model.policy.set_training_mode(False)
    n_steps = 0
    rollout_buffer.reset()
    callback.on_rollout_start()
    box = not flat.discrete
    low = high = None
    if box:
        low, high = model.action_space.low, model.action_space.high
    theta, net = flat.theta.numpy(), flat.net
    n = env.num_envs
    dones = np.zeros(n, dtype=bool)
    new_obs = model._last_obs
    while n_steps < n_rollout_steps:
        obs = np.ascontiguousarray(model._last_obs, dtype=np.float32).reshape(n, -1)
        if box:
            noise = th.randn((n, net.n_act)).numpy()
        else:
            noise = th.rand((n, 1)).numpy()
        actions, value, log_prob = act(obs, theta, net, noise)
        values, log_probs = th.from_numpy(value).reshape(-1, 1), th.from_numpy(log_prob)
        clipped_actions = np.clip(actions, low, high) if box else actions[:, 0].astype(np.int64)
        new_obs, rewards, dones, infos = env.step(clipped_actions)
        model.num_timesteps += env.num_envs
        callback.update_locals(locals())
        if not callback.on_step():
            return False
        model._update_info_buffer(infos, dones)
        n_steps += 1
        ends = [i for i, done in enumerate(dones) if done
                and infos[i].get("terminal_observation") is not None
                and infos[i].get("TimeLimit.truncated", False)]  # fmt: skip
        if ends:  # a time-out: bootstrap with the value of the last observation
            last = np.stack([infos[i]["terminal_observation"] for i in ends])
            v = values_of(np.ascontiguousarray(last, dtype=np.float32).reshape(len(ends), -1),
                          theta, net)  # fmt: skip
            for k, i in enumerate(ends):
                rewards[i] += model.gamma * v[k]
        rollout_buffer.add(model._last_obs, actions, rewards, model._last_episode_starts, values,
                           log_probs)  # fmt: skip
        model._last_obs = new_obs
        model._last_episode_starts = dones
    last_obs = np.ascontiguousarray(new_obs, dtype=np.float32).reshape(n, -1)
    values = th.from_numpy(values_of(last_obs, theta, net)).reshape(-1, 1)
    rollout_buffer.compute_returns_and_advantage(last_values=values, dones=dones)
    callback.update_locals(locals())
    callback.on_rollout_end()
    return True


@njit(cache=True)
def act(
    obs: np.ndarray, theta: np.ndarray, net: Net, noise: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """Sampled actions, values and log-probabilities for observations ``obs`` (n, d).

    ``noise``: standard normals (n, k) for a Gaussian policy (``mean + std * noise``),
    uniforms in [0, 1) (n, 1) for a categorical one (the first action whose cumulative
    probability exceeds it).  Actions: (n, k) float32; categorical: the indices as floats,
    (n, 1).
    """
    f32 = np.float32
    lay = layer_offsets(net)
    _, Z = mlp_forward(obs, theta, lay.pi, net.pi_widths, lay.action, net.n_act, net.tanh)
    _, V = mlp_forward(obs, theta, lay.vf, net.vf_widths, lay.value, 1, net.tanh)
    n, k = Z.shape
    logp = np.empty(n, dtype=f32)
    if net.discrete:
        idx = np.empty((n, 1), dtype=f32)
        for i in range(n):
            zmax = Z[i].max()
            s = f32(0.0)
            for j in range(k):
                s += np.exp(Z[i, j] - zmax)
            lse = zmax + np.log(s)
            u = noise[i, 0]
            cum = f32(0.0)
            a = k - 1
            for j in range(k):
                cum += np.exp(Z[i, j] - lse)
                if u < cum:
                    a = j
                    break
            idx[i, 0] = a
            logp[i] = Z[i, a] - lse
        return idx, V[:, 0].copy(), logp
    log_std = theta[0:k]
    sig = np.exp(log_std)
    A = np.empty((n, k), dtype=f32)
    for i in range(n):
        lp = f32(0.0)
        for j in range(k):
            a = Z[i, j] + sig[j] * f32(noise[i, j])
            A[i, j] = a
            dz = a - Z[i, j]
            lp += -(dz * dz) / (f32(2.0) * sig[j] * sig[j]) - log_std[j] - f32(LOG_SQRT_2PI)
        logp[i] = lp
    return A, V[:, 0].copy(), logp


@njit(cache=True)
def values_of(obs: np.ndarray, theta: np.ndarray, net: Net) -> np.ndarray:  # pragma: no cover
    """The value net's estimates (n,) float32 for observations ``obs`` (n, d)."""
    lay = layer_offsets(net)
    _, V = mlp_forward(obs, theta, lay.vf, net.vf_widths, lay.value, 1, net.tanh)
    return V[:, 0].copy()
