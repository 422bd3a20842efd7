"""PPO's update for SB3's ``MlpPolicy`` compiled (``ppo.update=compiled``).

One numba loop over an epoch's minibatches.

Stable-Baselines3's :meth:`~stable_baselines3.PPO.train` runs each
minibatch as a chain of small torch operations (forward, autograd's backward,
Adam), whose per-operation overhead dominates on hppo's 2 x 64 MLPs.  Here
the same update — forward pass, PPO's clipped loss with the value and
entropy terms, the backward pass written out by hand, gradient norm clipping
and Adam — is a numba loop over the epoch's minibatches, on the policy's own
parameters and Adam's own state (the flat float32 buffers of
:func:`hppo.rl.compiled_policy.flat_policy`, which also compiles the policy's forward
pass for the rollouts).  Its speed against SB3's update:
``benchmarks/ppo_throughput.py --update compiled`` (figures in
``benchmarks/README.md``).

The compiled code takes named records (:class:`~hppo.rl.compiled_policy.Net`,
:class:`Rollout`, :class:`~hppo.rl.compiled_policy.Buffers`, :class:`Loss`,
:class:`Optimizer`).  It is called once per epoch, so the records are passed as they
are (the plain-tuple form of :mod:`hppo.plants.kernels` saves microseconds per call,
nothing here).

Same algorithm and hyper-parameters as SB3's ``train()``: minibatches from
the same permutation of the rollout (``np.random.permutation``, as SB3's
buffer draws it), advantages normalised per minibatch, approximate-KL early
stopping checked before each step, ``clip_grad_norm_`` and torch's Adam
(betas 0.9 / 0.999, SB3's eps 1e-5).  Not bit-identical: float32 sums run in
another order, so trajectories drift apart after some updates; the tests
check the gradient against torch's autograd and one whole update against
SB3's.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit
from stable_baselines3.common.utils import explained_variance

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.rl.compiled_policy import (
    LOG_SQRT_2PI,
    Buffers,
    Net,
    flat_policy,
    layer_offsets,
    mlp_forward,
)
from hppo.types import FloatArray


class Rollout(NamedTuple):
    """The rollout buffer, flat (n, ...) float32: what PPO's loss reads."""

    obs: np.ndarray
    actions: np.ndarray
    old_log_prob: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray


class Loss(NamedTuple):
    """PPO's loss settings (SB3's names)."""

    clip_range: float
    ent_coef: float
    vf_coef: float
    normalize_advantage: bool


class Optimizer(NamedTuple):
    """Adam, gradient clipping and KL early stopping (``target_kl < 0``: none)."""

    lr: float
    beta1: float
    beta2: float
    eps: float
    max_grad_norm: float
    target_kl: float


class Losses(NamedTuple):
    """One minibatch's (or their sum's) statistics, as SB3 logs them."""

    policy_gradient_loss: float
    clip_fraction: float
    value_loss: float
    entropy_loss: float
    #: SB3's ``mean((ratio - 1) - log ratio)``
    approx_kl: float


def train_compiled(model: Any) -> None:
    """SB3 ``PPO.train()`` for the current rollout, through :func:`ppo_epoch` (module docs)."""
    flat = flat_policy(model)
    policy = model.policy
    policy.set_training_mode(True)
    model._update_learning_rate(policy.optimizer)
    lr = float(policy.optimizer.param_groups[0]["lr"])
    beta1, beta2 = policy.optimizer.defaults["betas"]
    eps = float(policy.optimizer.defaults["eps"])
    clip_range = float(model.clip_range(model._current_progress_remaining))
    buf = model.rollout_buffer
    n = buf.buffer_size * buf.n_envs

    def flat_of(a: np.ndarray) -> np.ndarray:
        a = a.swapaxes(0, 1) if not buf.generator_ready else a
        return np.ascontiguousarray(a.reshape(n, -1), dtype=np.float32)

    rollout = Rollout(
        obs=flat_of(buf.observations),
        actions=flat_of(buf.actions),
        old_log_prob=flat_of(buf.log_probs)[:, 0],
        advantages=flat_of(buf.advantages)[:, 0],
        returns=flat_of(buf.returns)[:, 0],
    )
    loss = Loss(
        clip_range=clip_range,
        ent_coef=float(model.ent_coef),
        vf_coef=float(model.vf_coef),
        normalize_advantage=bool(model.normalize_advantage),
    )
    optimizer = Optimizer(
        lr=lr,
        beta1=float(beta1),
        beta2=float(beta2),
        eps=eps,
        max_grad_norm=float(model.max_grad_norm),
        target_kl=-1.0 if model.target_kl is None else float(model.target_kl),
    )
    buffers = flat.buffers()
    total = np.zeros(len(Losses._fields))
    latest = np.zeros(len(Losses._fields))
    batches = 0
    for _ in range(model.n_epochs):
        perm = np.random.permutation(n)  # noqa: NPY002 - the global generator, as SB3's buffer
        stats = np.zeros(len(Losses._fields))
        done, stop, flat.step = ppo_epoch(
            rollout,
            perm,
            int(model.batch_size),
            flat.net,
            buffers,
            flat.step,
            loss,
            optimizer,
            stats,
            latest,
        )
        total += stats
        batches += done
        model._n_updates += 1
        if stop:
            break
    flat.sync_step()
    mean = Losses._make(total / max(batches, 1))
    last = Losses._make(stats / max(done, 1))
    # as SB3 logs them: losses over every minibatch, approx KL over the last epoch's
    model.logger.record("train/policy_gradient_loss", mean.policy_gradient_loss)
    model.logger.record("train/clip_fraction", mean.clip_fraction)
    model.logger.record("train/value_loss", mean.value_loss)
    model.logger.record("train/entropy_loss", mean.entropy_loss)
    model.logger.record("train/approx_kl", last.approx_kl)
    final = Losses._make(latest)  # SB3 logs the last minibatch's total loss
    model.logger.record("train/loss", final.policy_gradient_loss + loss.ent_coef
                        * final.entropy_loss + loss.vf_coef * final.value_loss)  # fmt: skip
    model.logger.record(
        "train/explained_variance",
        explained_variance(buf.values.flatten(), buf.returns.flatten()),
    )
    if not flat.discrete:
        model.logger.record("train/std", float(np.exp(model.policy.log_std.detach().numpy()[0])))
    model.logger.record("train/n_updates", model._n_updates, exclude="tensorboard")
    model.logger.record("train/clip_range", clip_range)


@njit(cache=True)
def _times_dact(D: np.ndarray, H: np.ndarray, tanh: bool) -> None:  # pragma: no cover
    """``D *= activation'`` in place, the derivative from the activation's output ``H``."""
    n, m = D.shape
    if tanh:
        for i in range(n):
            for j in range(m):
                D[i, j] *= np.float32(1.0) - H[i, j] * H[i, j]
    else:
        for i in range(n):
            for j in range(m):
                D[i, j] *= np.float32(H[i, j] > 0)


@njit(cache=True)
def _col_sum(D: np.ndarray, out: np.ndarray) -> None:  # pragma: no cover - compiled
    """``out = D.sum(axis=0)`` (float32, row after row)."""
    out[:] = np.float32(0.0)
    for i in range(D.shape[0]):
        for j in range(D.shape[1]):
            out[j] += D[i, j]


@njit(cache=True)
def _backward(
    d_out: np.ndarray, X: np.ndarray, H: np.ndarray, theta: np.ndarray, o: int,
    widths: np.ndarray, o_out: int, grad: np.ndarray, tanh: bool,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """The gradients of :func:`~hppo.rl.compiled_policy.mlp_forward`'s parameters.

    From the output gradient ``d_out``, into ``grad`` at the parameters' offsets; ``H``:
    its hidden outputs.
    """
    B, n_obs = X.shape
    L = widths.shape[0]
    n_out = d_out.shape[1]
    # each hidden layer's offset in theta (and grad), and in H
    po = np.empty(L, dtype=np.int64)
    ho = np.empty(L, dtype=np.int64)
    n_in, p, h = n_obs, o, 0
    for i in range(L):
        po[i], ho[i] = p, h
        p += widths[i] * (n_in + 1)
        h += B * widths[i]
        n_in = widths[i]
    # the output layer
    w = widths[L - 1]
    gWo = grad[o_out : o_out + n_out * w].reshape(n_out, w)
    np.dot(d_out.T, H[ho[L - 1] : ho[L - 1] + B * w].reshape(B, w), gWo)
    _col_sum(d_out, grad[o_out + n_out * w : o_out + n_out * (w + 1)])
    W_next = theta[o_out : o_out + n_out * w].reshape(n_out, w)
    d = d_out
    for i in range(L - 1, -1, -1):  # the hidden layers, last to first
        w = widths[i]
        n_in = widths[i - 1] if i > 0 else n_obs
        dh = np.dot(d, W_next)
        _times_dact(dh, H[ho[i] : ho[i] + B * w].reshape(B, w), tanh)
        p = po[i]
        gW = grad[p : p + w * n_in].reshape(w, n_in)
        if i > 0:
            np.dot(dh.T, H[ho[i - 1] : ho[i - 1] + B * n_in].reshape(B, n_in), gW)
        else:
            np.dot(dh.T, X, gW)
        _col_sum(dh, grad[p + w * n_in : p + w * (n_in + 1)])
        W_next = theta[p : p + w * n_in].reshape(w, n_in)
        d = dh


@njit(cache=True)
def minibatch_gradient(
    batch: Rollout, net: Net, theta: np.ndarray, grad: np.ndarray, loss: Loss
) -> Losses:  # pragma: no cover - compiled
    """PPO's loss gradient for one minibatch ``batch`` into ``grad`` (flat, as ``theta``).

    Returns the minibatch's :class:`Losses`.
    """
    f32 = np.float32
    X, A, old_logp, adv, ret = (
        batch.obs, batch.actions, batch.old_log_prob, batch.advantages, batch.returns
    )  # fmt: skip
    discrete, tanh = net.discrete, net.tanh
    clip_range, ent_coef, vf_coef = loss.clip_range, loss.ent_coef, loss.vf_coef
    B = X.shape[0]
    lay = layer_offsets(net)
    k = net.n_act
    log_std = theta[0 : 0 if discrete else k]
    # forward
    H, Z = mlp_forward(X, theta, lay.pi, net.pi_widths, lay.action, k, tanh)
    K, V2 = mlp_forward(X, theta, lay.vf, net.vf_widths, lay.value, 1, tanh)
    V = V2[:, 0]
    logp = np.empty(B, dtype=f32)
    ent = np.empty(B, dtype=f32)
    if discrete:
        P = np.empty_like(Z)
        LP = np.empty_like(Z)
        for i in range(B):
            zmax = Z[i].max()
            s = f32(0.0)
            for j in range(k):
                s += np.exp(Z[i, j] - zmax)
            lse = zmax + np.log(s)
            h = f32(0.0)
            for j in range(k):
                LP[i, j] = Z[i, j] - lse
                P[i, j] = np.exp(LP[i, j])
                h -= P[i, j] * LP[i, j]
            ent[i] = h
            logp[i] = LP[i, int(A[i, 0])]
    else:
        sig = np.exp(log_std)
        for i in range(B):
            lp = f32(0.0)
            for j in range(k):
                dz = A[i, j] - Z[i, j]
                lp += -(dz * dz) / (f32(2.0) * sig[j] * sig[j]) - log_std[j] - f32(LOG_SQRT_2PI)
            logp[i] = lp
            ent[i] = (f32(0.5) + f32(LOG_SQRT_2PI) + log_std).sum()
    a = adv.copy()
    if loss.normalize_advantage and B > 1:
        mu = f32(a.mean())
        sd = f32(np.sqrt(((a - mu) ** 2).sum() / (B - 1)))
        a = (a - mu) / (sd + f32(1e-8))
    log_ratio = logp - old_logp
    ratio = np.exp(log_ratio)
    lo, hi = f32(1.0 - clip_range), f32(1.0 + clip_range)
    pg = 0.0
    clipped = 0.0
    # d loss / d logp_i
    dlp = np.empty(B, dtype=f32)
    for i in range(B):
        r = ratio[i]
        rc = min(max(r, lo), hi)
        u1, u2 = a[i] * r, a[i] * rc
        pg += min(u1, u2)
        clipped += abs(r - 1.0) > clip_range
        dlp[i] = -(a[i] / B) * r if u1 <= u2 else f32(0.0)
    kl = float(((ratio - f32(1.0)) - log_ratio).mean())
    vloss = float(((ret - V) ** 2).mean())
    eloss = -float(ent.mean())
    # output layer gradients
    dZ = np.empty_like(Z)
    if discrete:
        for i in range(B):
            ai = int(A[i, 0])
            for j in range(k):
                g = dlp[i] * ((j == ai) - P[i, j])
                dZ[i, j] = g + f32(ent_coef / B) * P[i, j] * (LP[i, j] + ent[i])
    else:
        sig2 = np.exp(log_std) ** 2
        gls = grad[0:k]
        for j in range(k):
            gls[j] = f32(-ent_coef)
        for i in range(B):
            for j in range(k):
                dz = A[i, j] - Z[i, j]
                dZ[i, j] = dlp[i] * dz / sig2[j]
                gls[j] += dlp[i] * (dz * dz / sig2[j] - f32(1.0))
    dV = (f32(2.0 * vf_coef / B) * (V - ret)).reshape(B, 1)
    _backward(dZ, X, H, theta, lay.pi, net.pi_widths, lay.action, grad, tanh)  # policy net
    _backward(dV, X, K, theta, lay.vf, net.vf_widths, lay.value, grad, tanh)  # value net
    f64 = np.float64  # one type for every field, so that ppo_epoch can sum them by index
    return Losses(
        policy_gradient_loss=f64(-pg / B), clip_fraction=f64(clipped / B), value_loss=f64(vloss),
        entropy_loss=f64(eloss), approx_kl=f64(kl),
    )  # fmt: skip


@njit(cache=True)
def ppo_epoch(
    rollout: Rollout, perm: np.ndarray, batch_size: int, net: Net, buffers: Buffers, step: float,
    loss: Loss, opt: Optimizer, stats: FloatArray, last: FloatArray,
) -> tuple[int, bool, float]:  # fmt: skip  # pragma: no cover - compiled
    """One epoch of PPO minibatch updates in place; returns (minibatches, stopped, Adam step).

    Minibatches of ``batch_size`` rows of ``rollout`` in the order ``perm``;
    ``step``: Adam's step count so far.  ``stats`` accumulates the
    minibatches' :class:`Losses`, one entry per field; ``last`` holds the last one's.
    """
    theta, grad, m, v = buffers.theta, buffers.grad, buffers.exp_avg, buffers.exp_avg_sq
    n = perm.shape[0]
    done = 0
    for start in range(0, n, batch_size):
        idx = perm[start : start + batch_size]
        mb = Rollout(
            obs=rollout.obs[idx], actions=rollout.actions[idx],
            old_log_prob=rollout.old_log_prob[idx], advantages=rollout.advantages[idx],
            returns=rollout.returns[idx],
        )  # fmt: skip
        losses = minibatch_gradient(mb, net, theta, grad, loss)
        for j in range(len(losses)):
            stats[j] += losses[j]
            last[j] = losses[j]
        done += 1
        if opt.target_kl >= 0 and losses.approx_kl > 1.5 * opt.target_kl:
            return done, True, step
        # clip_grad_norm_: total 2-norm over all gradients
        total = np.sqrt((grad.astype(np.float64) ** 2).sum())
        coef = opt.max_grad_norm / (total + 1e-6)
        if coef < 1.0:
            grad *= np.float32(coef)
        # torch's Adam
        step += 1.0
        bc1 = 1.0 - opt.beta1**step
        bc2_sqrt = math.sqrt(1.0 - opt.beta2**step)
        step_size = opt.lr / bc1
        b1, b2 = np.float32(opt.beta1), np.float32(opt.beta2)
        for j in range(theta.shape[0]):
            g = grad[j]
            m[j] = m[j] + (np.float32(1.0) - b1) * (g - m[j])
            v[j] = b2 * v[j] + (np.float32(1.0) - b2) * g * g
            denom = np.sqrt(v[j]) / np.float32(bc2_sqrt) + np.float32(opt.eps)
            theta[j] -= np.float32(step_size) * m[j] / denom
    return done, False, step
