"""SB3's ``VecNormalize`` with its per-step statistics compiled, number for number.

Stable-Baselines3's :class:`~stable_baselines3.common.vec_env.VecNormalize`
updates its running mean and variance (``RunningMeanStd.update``: ``np.mean``
and ``np.var`` of the batch, then the parallel-variance combination) and
normalises the observations and rewards with a dozen numpy calls per step:
some 60 us of a vector env step, more than the step of 16 rows itself takes.
:class:`FastVecNormalize` does the same arithmetic in compiled functions that
reproduce NumPy's order of summation (sequential down a column for the
observations' ``axis=0`` statistics, NumPy's pairwise sum for the 1-d
returns), so its statistics, observations and rewards equal SB3's bit for bit
(tested).  Everything else, saving and loading included, is SB3's.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numba import njit
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.vec_env import VecNormalize
from stable_baselines3.common.vec_env.base_vec_env import VecEnvStepReturn

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.types import FloatArray


@njit(cache=True, inline="always")
def _block(a: FloatArray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """NumPy's pairwise sum of a block of at most 128 values (``DOUBLE_pairwise_sum``)."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    while i < n - (n % 8):
        r0, r1, r2, r3 = r0 + a[lo + i], r1 + a[lo + i + 1], r2 + a[lo + i + 2], r3 + a[lo + i + 3]
        r4, r5, r6, r7 = (r4 + a[lo + i + 4], r5 + a[lo + i + 5], r6 + a[lo + i + 6],
                          r7 + a[lo + i + 7])  # fmt: skip
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _pairwise(a: FloatArray, lo: int, n: int) -> float:  # pragma: no cover - compiled
    """NumPy's pairwise sum of ``a[lo:lo + n]``, without recursion.

    Halves (rounded to a multiple of 8) down to blocks of at most 128, summed as NumPy's
    recursion does, without recursion (numba's cache cannot hold a recursive function).
    """
    # the recursion's leaves, left to right, and how they pair up: a post-order walk
    stack_lo = np.empty(64, dtype=np.int64)
    stack_n = np.empty(64, dtype=np.int64)
    stack_state = np.zeros(64, dtype=np.int64)
    partial = np.empty(64)
    top = 0
    stack_lo[0], stack_n[0], stack_state[0] = lo, n, 0
    result = 0.0
    while top >= 0:
        m = stack_n[top]
        if m <= 128:
            value = _block(a, stack_lo[top], m)
            top -= 1
            while top >= 0:  # hand the value up: a left half waits, a right half adds
                if stack_state[top] == 1:
                    partial[top] = value
                    stack_state[top] = 2
                    half = stack_n[top] // 2
                    half -= half % 8
                    top += 1
                    stack_lo[top], stack_n[top], stack_state[top] = (
                        stack_lo[top - 1] + half,
                        stack_n[top - 1] - half,
                        0,
                    )
                    break
                value = partial[top] + value
                top -= 1
            else:
                result = value
            continue
        half = m // 2
        half -= half % 8
        stack_state[top] = 1
        top += 1
        stack_lo[top], stack_n[top], stack_state[top] = stack_lo[top - 1], half, 0
    return result


@njit(cache=True)
def vector_moments(a: FloatArray) -> tuple[float, float]:  # pragma: no cover - compiled
    """``np.mean(a)``, ``np.var(a)`` of a 1-d float64 array."""
    n = a.shape[0]
    mean = (0.0 + _pairwise(a, 0, n)) / n
    d = np.empty(n)
    for i in range(n):
        d[i] = (a[i] - mean) * (a[i] - mean)
    return mean, (0.0 + _pairwise(d, 0, n)) / n


@njit(cache=True)
def row_moments(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover - compiled
    """``np.mean(x, axis=0)``, ``np.var(x, axis=0)`` of an (n, d) float32 array.

    In float32, each column summed from the top, as NumPy reduces a non-contiguous axis.
    """
    n, k = x.shape
    f32 = np.float32
    mean = np.zeros(k, dtype=f32)
    for i in range(n):
        for j in range(k):
            mean[j] += x[i, j]
    for j in range(k):
        mean[j] = mean[j] / f32(n)
    var = np.zeros(k, dtype=f32)
    for i in range(n):
        for j in range(k):
            d = x[i, j] - mean[j]
            var[j] += d * d
    for j in range(k):
        var[j] = var[j] / f32(n)
    return mean, var


@njit(cache=True)
def combine(
    mean: FloatArray, var: FloatArray, count: float, batch_mean: np.ndarray,
    batch_var: np.ndarray, batch_count: float, batch_count_as_var: Any,
) -> tuple[FloatArray, FloatArray, float]:  # fmt: skip  # pragma: no cover - compiled
    """``RunningMeanStd.update_from_moments``: the parallel combination of two moments.

    ``batch_count_as_var``: the count in the batch variance's dtype (NumPy multiplies a
    float32 variance by the integer count in float32).
    """
    delta = batch_mean - mean
    tot = count + batch_count
    new_mean = mean + delta * batch_count / tot
    m_b = batch_var * batch_count_as_var
    m_2 = var * count + m_b + np.square(delta) * count * batch_count / (count + batch_count)
    return new_mean, m_2 / (count + batch_count), batch_count + count


@njit(cache=True)
def normalized(
    x: np.ndarray, mean: FloatArray, var: FloatArray, eps: float, clip: float
) -> np.ndarray:  # pragma: no cover - compiled
    """``np.clip((x - mean) / np.sqrt(var + eps), -clip, clip).astype(np.float32)``."""
    n, k = x.shape
    out = np.empty((n, k), dtype=np.float32)
    for j in range(k):
        s = np.sqrt(var[j] + eps)
        for i in range(n):
            z = (np.float64(x[i, j]) - mean[j]) / s
            out[i, j] = min(max(z, -clip), clip) if z == z else z
    return out


def _update(rms: RunningMeanStd, batch_mean: Any, batch_var: Any, n: int) -> None:
    mean = np.asarray(rms.mean, dtype=np.float64)
    var = np.asarray(rms.var, dtype=np.float64)
    bvar = np.atleast_1d(batch_var)
    m, v, c = combine(np.atleast_1d(mean), np.atleast_1d(var), float(rms.count),
                      np.atleast_1d(batch_mean), bvar, float(n), bvar.dtype.type(n))  # fmt: skip
    rms.mean, rms.var, rms.count = m.reshape(mean.shape), v.reshape(var.shape), c


class FastVecNormalize(VecNormalize):
    """:class:`~stable_baselines3.common.vec_env.VecNormalize` with its statistics compiled.

    For flat ``Box`` observations, each step's statistics compiled (module docstring); the
    same arguments, attributes, saving and loading.
    """

    def step_wait(self) -> VecEnvStepReturn:
        """SB3's ``step_wait`` with a flat ``Box``'s statistics compiled (other spaces: SB3's)."""
        obs: Any
        obs, rewards, dones, infos = self.venv.step_wait()
        if isinstance(obs, dict) or np.ndim(obs) != 2:  # not a flat Box: SB3's own
            return self._sb3_step(obs, rewards, dones, infos)
        self.old_obs = obs
        self.old_reward = rewards
        x = np.ascontiguousarray(obs, dtype=np.float32)
        rms: Any = self.obs_rms
        if self.training and self.norm_obs:
            mean, var = row_moments(x)
            _update(rms, mean, var, x.shape[0])
        obs = self.normalize_obs(x)
        if self.training:
            self.returns = self.returns * self.gamma + rewards
            m, v = vector_moments(np.ascontiguousarray(self.returns, dtype=np.float64))
            _update(self.ret_rms, m, v, self.returns.shape[0])
        return self._finish(obs, rewards, dones, infos)

    def _sb3_step(self, obs: Any, rewards: Any, dones: Any, infos: Any) -> VecEnvStepReturn:
        """SB3's ``step_wait`` after ``venv.step_wait()`` (dict observations)."""
        self.old_obs, self.old_reward = obs, rewards
        if self.training and self.norm_obs:
            for key in self.obs_rms:
                self.obs_rms[key].update(obs[key])
        obs = self.normalize_obs(obs)
        if self.training:
            self._update_reward(rewards)
        return self._finish(obs, rewards, dones, infos)

    def _finish(self, obs: Any, rewards: Any, dones: Any, infos: Any) -> VecEnvStepReturn:
        """The end of SB3's ``step_wait``.

        Rewards scaled, terminal observations normalised, the ended rows' returns reset.
        """
        rewards = self.normalize_reward(rewards)
        for idx in np.flatnonzero(dones):
            if "terminal_observation" in infos[idx]:
                infos[idx]["terminal_observation"] = self.normalize_obs(
                    infos[idx]["terminal_observation"]
                )
        self.returns[dones] = 0
        return obs, rewards, dones, infos

    def normalize_obs(self, obs: Any) -> Any:
        """VecNormalize's observation normalisation, compiled for 1-d and 2-d arrays (or SB3's)."""
        if not self.norm_obs or isinstance(obs, dict) or np.ndim(obs) not in (1, 2):
            return super().normalize_obs(obs)
        x = np.asarray(obs)
        rms: Any = self.obs_rms
        out = normalized(np.ascontiguousarray(np.atleast_2d(x)),
                         np.atleast_1d(np.asarray(rms.mean, dtype=np.float64)),
                         np.atleast_1d(np.asarray(rms.var, dtype=np.float64)),
                         float(self.epsilon), float(self.clip_obs))  # fmt: skip
        return out.reshape(x.shape)
