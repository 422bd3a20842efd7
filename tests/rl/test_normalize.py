"""FastVecNormalize equals SB3's VecNormalize bit for bit: statistics, observations, rewards."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from hppo.rl.normalize import FastVecNormalize, row_moments, vector_moments


class Stream(VecEnv):
    """Random observations and rewards of very different scales, episodes ending at random."""

    def __init__(self, n: int, seed: int) -> None:
        super().__init__(n, spaces.Box(-1e6, 1e6, (6,), np.float32),
                         spaces.Box(-1, 1, (1,), np.float32))  # fmt: skip
        self.rng = np.random.default_rng(seed)

    def _obs(self) -> np.ndarray:
        scale = 10.0 ** self.rng.uniform(-3, 3, 6)
        return (self.rng.standard_normal((self.num_envs, 6)) * scale).astype(np.float32)

    def reset(self) -> np.ndarray:
        return self._obs()

    def step_async(self, actions: np.ndarray) -> None:
        pass

    def step_wait(self) -> Any:
        done = self.rng.random(self.num_envs) < 0.1
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = self._obs()[0]
        reward = (self.rng.standard_normal(self.num_envs) * 50).astype(np.float32)
        return self._obs(), reward, done, infos

    def close(self) -> None:
        pass

    def get_attr(self, *a: Any, **k: Any) -> list[Any]:
        return [None] * self.num_envs

    def set_attr(self, *a: Any, **k: Any) -> None:
        pass

    def env_method(self, *a: Any, **k: Any) -> list[Any]:
        return [None] * self.num_envs

    def env_is_wrapped(self, *a: Any, **k: Any) -> list[bool]:
        return [False] * self.num_envs


@pytest.mark.parametrize("n", [1, 3, 16, 64, 200])
def test_fast_vecnormalize_equals_sb3(n: int) -> None:
    kw: dict[str, Any] = {"norm_obs": True, "norm_reward": True, "gamma": 0.995, "clip_obs": 5.0}
    ours, theirs = FastVecNormalize(Stream(n, 1), **kw), VecNormalize(Stream(n, 1), **kw)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    for _ in range(300):
        a = ours.step_wait()
        b = theirs.step_wait()
        for x, y in zip(a[:3], b[:3]):
            np.testing.assert_array_equal(x, y)
            assert np.asarray(x).dtype == np.asarray(y).dtype
        for ia, ib in zip(a[3], b[3]):
            if "terminal_observation" in ib:
                np.testing.assert_array_equal(ia["terminal_observation"],
                                              ib["terminal_observation"])  # fmt: skip
    for name in ("mean", "var", "count"):
        np.testing.assert_array_equal(getattr(ours.obs_rms, name), getattr(theirs.obs_rms, name))
        np.testing.assert_array_equal(getattr(ours.ret_rms, name), getattr(theirs.ret_rms, name))
    np.testing.assert_array_equal(ours.returns, theirs.returns)
    assert np.abs(ours.obs_rms.mean).max() > 1.0  # the statistics moved


def test_the_moments_are_numpys() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 8, 9, 16, 33, 130, 300):
        x = (rng.standard_normal((n, 5)) * 10.0 ** rng.uniform(-4, 4, 5)).astype(np.float32)
        m, v = row_moments(x)
        np.testing.assert_array_equal(m, np.mean(x, axis=0))
        np.testing.assert_array_equal(v, np.var(x, axis=0))
        a = rng.standard_normal(n) * 10.0 ** rng.uniform(-4, 4, n)
        assert vector_moments(a) == (np.mean(a), np.var(a))
