"""PPO's arithmetic for SB3's ``MlpPolicy`` compiled (``ppo.update=compiled``): the update
as one loop, and the policy's forward pass while collecting rollouts.

Stable-Baselines3's :meth:`~stable_baselines3.PPO.train` runs each
minibatch as a chain of small torch operations (forward, autograd's backward,
Adam), whose per-operation overhead dominates on hppo's 2 x 64 MLPs.  Here
the same update — forward pass, PPO's clipped loss with the value and
entropy terms, the backward pass written out by hand, gradient norm clipping
and Adam — is a numba loop over the epoch's minibatches, on the policy's own
parameters and Adam's own state (float32 numpy views of the torch tensors, so
saving, loading, resuming and prediction are SB3's).  Its speed against SB3's
update: ``benchmarks/ppo_throughput.py --update compiled`` (figures in
``benchmarks/README.md``).

The compiled code takes named records (:class:`Net`, :class:`Rollout`,
:class:`Buffers`, :class:`Loss`, :class:`Optimizer`) and finds the layers in
the flat parameter buffer from :class:`Layers`' offsets and the nets' widths
(an int64 array each, so one compiled specialisation serves every depth).
It is called once per epoch, so the records are passed as they are (the
plain-tuple form of :mod:`hppo.plants.kernels` saves microseconds per call,
nothing here).

Same algorithm and hyper-parameters as SB3's ``train()``: minibatches from
the same permutation of the rollout (``np.random.permutation``, as SB3's
buffer draws it), advantages normalised per minibatch, approximate-KL early
stopping checked before each step, ``clip_grad_norm_`` and torch's Adam
(betas 0.9 / 0.999, SB3's eps 1e-5).  Not bit-identical: float32 sums run in
another order, so trajectories drift apart after some updates; the tests
check the gradient against torch's autograd and one whole update against
SB3's.

Rollouts (:func:`collect_rollouts`, SB3's ``collect_rollouts`` line for
line) evaluate the policy and value nets with the same compiled forward pass
instead of torch's, for the few rows of a vector env per step, where torch's
per-call overhead is most of the time.  Actions are sampled from torch's
generator, as SB3 samples them (Gaussian: ``mean + std * randn``; discrete:
the inverse of the categorical CDF at ``rand``), so ``set_random_seed`` seeds
them; the callbacks see the same locals.

Supported: SB3's ``MlpPolicy`` with separate policy and value MLPs of any
number (at least one) of hidden layers each, each net its own depth and
widths (``ppo.pi_layers``, ``ppo.vf_layers``), ReLU or tanh; ``Discrete``
actions or a 1-d ``Box`` with a state-independent log std; Adam without
weight decay; no value clipping.  Anything else (a net without hidden
layers, state-dependent exploration, other activations, optimizers or
feature extractors) is refused with a message naming what to change.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from numba import njit
from stable_baselines3.common.utils import explained_variance

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.types import FloatArray

_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


class Net(NamedTuple):
    """The policy's layout: action kind, activation and every layer's width."""

    #: ``Discrete`` actions (softmax), else a ``Box`` (Gaussian, state-independent log std)
    discrete: bool
    #: tanh activations, else ReLU
    tanh: bool
    n_obs: int
    #: the policy net's hidden layers' widths, first to last (int64, at least one)
    pi_widths: np.ndarray
    #: the value net's hidden layers' widths (int64, at least one)
    vf_widths: np.ndarray
    #: number of actions (Discrete) or action dimensions (Box)
    n_act: int


class Layers(NamedTuple):
    """Where the policy's parts start in one flat buffer (parameters or gradients).

    The Gaussian's log std (``n_act``) comes first (Box actions only), then
    the policy net's hidden layers (each a weight (width, inputs) row-major,
    then its bias), the value net's, the action layer (weight, bias) and the
    value layer: the order of :func:`param_names`.
    """

    pi: int
    vf: int
    action: int
    value: int


class Rollout(NamedTuple):
    """The rollout buffer, flat (n, ...) float32: what PPO's loss reads."""

    obs: np.ndarray
    actions: np.ndarray
    old_log_prob: np.ndarray
    advantages: np.ndarray
    returns: np.ndarray


class Buffers(NamedTuple):
    """Flat float32 buffers, all in the order of :func:`param_names`; updated in place."""

    theta: np.ndarray
    grad: np.ndarray
    #: Adam's first and second moments
    exp_avg: np.ndarray
    exp_avg_sq: np.ndarray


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


def param_names(discrete: bool, pi_depth: int = 2, vf_depth: int = 2) -> list[str]:
    """The policy's parameter names in the order of the flat buffer, for ``pi_depth`` and
    ``vf_depth`` hidden layers (SB3's ``MlpExtractor``: a Linear layer every other module)."""
    layers = [*(f"mlp_extractor.policy_net.{2 * i}" for i in range(pi_depth)),
              *(f"mlp_extractor.value_net.{2 * i}" for i in range(vf_depth)),
              "action_net", "value_net"]  # fmt: skip
    names = [f"{layer}.{k}" for layer in layers for k in ("weight", "bias")]
    return names if discrete else ["log_std", *names]


def _hidden(seq: Any) -> list[torch.nn.Linear] | None:
    """The Linear layers of an ``MlpExtractor`` net (Linear, activation, Linear, ...),
    or None if it is not of that form."""
    mods = list(seq) if isinstance(seq, torch.nn.Sequential) else None
    if mods is None or len(mods) % 2:
        return None
    linear = mods[0::2]
    if not all(type(m) is torch.nn.Linear and m.bias is not None for m in linear):
        return None
    return linear  # type: ignore[return-value]


def unsupported(model: Any) -> str | None:
    """Why ``model``'s policy cannot use the compiled update, or None if it can."""
    p = model.policy
    names = [n for n, _ in p.named_parameters()]
    discrete = isinstance(model.action_space, spaces.Discrete)
    if isinstance(model.action_space, spaces.Box):
        if getattr(p, "use_sde", False) or len(model.action_space.shape) != 1:
            return "state-dependent exploration or multi-dimensional Box actions"
    elif not discrete:
        return f"action space {type(model.action_space).__name__}"
    ext = getattr(p, "mlp_extractor", None)
    pi = _hidden(getattr(ext, "policy_net", None))
    vf = _hidden(getattr(ext, "value_net", None))
    if pi is None or vf is None or sorted(names) != sorted(param_names(discrete, len(pi),
                                                                       len(vf))):  # fmt: skip
        return "a policy other than SB3's MlpPolicy (separate MLPs for the policy and value nets)"
    if not pi or not vf:
        return "a policy or value net without hidden layers (ppo.pi_layers=[] or ppo.vf_layers=[])"
    nets = (p.mlp_extractor.policy_net, p.mlp_extractor.value_net)
    acts = {type(m).__name__ for net in nets for m in list(net)[1::2]}
    if acts not in ({"ReLU"}, {"Tanh"}):
        return f"activation {sorted(acts)} (ReLU or Tanh only)"
    if model.clip_range_vf is not None:
        return "clip_range_vf (value clipping)"
    if not isinstance(p.optimizer, torch.optim.Adam) or p.optimizer.defaults["weight_decay"]:
        return "an optimizer other than Adam without weight decay"
    if getattr(p, "share_features_extractor", True) is False:
        return "separate feature extractors"
    return None


class FlatPolicy:
    """The policy's parameters, gradients and Adam state as flat float32 buffers.

    The torch parameters become views into one flat tensor (so the compiled
    update writes them in place), and so do Adam's ``exp_avg`` /
    ``exp_avg_sq``; Adam's ``step`` counters stay torch tensors, kept in step.
    """

    def __init__(self, model: Any) -> None:
        policy = model.policy
        self.discrete = isinstance(model.action_space, spaces.Discrete)
        named = dict(policy.named_parameters())
        ext = policy.mlp_extractor
        pi, vf = _hidden(ext.policy_net), _hidden(ext.value_net)
        assert pi and vf, "a policy unsupported() refuses"
        self.params = [named[n] for n in param_names(self.discrete, len(pi), len(vf))]
        total = sum(p.numel() for p in self.params)
        self.theta = torch.zeros(total)
        opt = policy.optimizer
        self.m, self.v = torch.zeros(total), torch.zeros(total)
        self.step = 0.0
        off = 0
        for p in self.params:
            n = p.numel()
            self.theta[off : off + n] = p.detach().reshape(-1)
            p.data = self.theta[off : off + n].view_as(p)
            st = opt.state.get(p)
            if st:  # a resumed model: carry Adam's moments over
                self.m[off : off + n] = st["exp_avg"].reshape(-1)
                self.v[off : off + n] = st["exp_avg_sq"].reshape(-1)
                self.step = float(st["step"])
            opt.state[p] = {
                "step": torch.tensor(self.step),
                "exp_avg": self.m[off : off + n].view_as(p),
                "exp_avg_sq": self.v[off : off + n].view_as(p),
            }
            off += n
        self.opt = opt
        self.grad = np.zeros(total, dtype=np.float32)
        self.net = Net(
            discrete=self.discrete,
            tanh=any(isinstance(m, torch.nn.Tanh) for m in ext.modules()),
            n_obs=pi[0].in_features,
            pi_widths=np.array([m.out_features for m in pi], dtype=np.int64),
            vf_widths=np.array([m.out_features for m in vf], dtype=np.int64),
            n_act=named["action_net.weight"].shape[0],
        )
        assert total == _layers(self.net).value + self.net.vf_widths[-1] + 1, "the layout"

    def buffers(self) -> Buffers:
        """The flat parameters, gradient and Adam moments as numpy views."""
        return Buffers(self.theta.numpy(), self.grad, self.m.numpy(), self.v.numpy())

    def is_current(self) -> bool:
        """Whether the torch parameters still live in the flat buffer (no load replaced them)."""
        return all(
            p.data.untyped_storage().data_ptr() == self.theta.untyped_storage().data_ptr()
            for p in self.params
        )

    def sync_step(self) -> None:
        for p in self.params:
            self.opt.state[p]["step"].fill_(self.step)


def flat_policy(model: Any) -> FlatPolicy:
    """The model's :class:`FlatPolicy` (made once, again if a load replaced the parameters);
    raises ValueError naming what the compiled arithmetic does not support."""
    flat = getattr(model, "_flat_policy", None)
    if flat is None or not flat.is_current():
        why = unsupported(model)
        if why is not None:
            raise ValueError(
                f"ppo.update=compiled does not support {why}; use ppo.update=torch "
                "(SB3's own update) for this policy"
            )
        flat = model._flat_policy = FlatPolicy(model)
    return flat  # type: ignore[no-any-return]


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


def collect_rollouts(model: Any, env: Any, callback: Any, rollout_buffer: Any,
                     n_rollout_steps: int) -> bool:  # fmt: skip
    """SB3's ``OnPolicyAlgorithm.collect_rollouts`` with the policy's forward pass compiled
    (:func:`act`, :func:`values_of`; module docstring)."""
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
    lay = _layers(net)
    _, Z = _forward(obs, theta, lay.pi, net.pi_widths, lay.action, net.n_act, net.tanh)
    _, V = _forward(obs, theta, lay.vf, net.vf_widths, lay.value, 1, net.tanh)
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
            lp += -(dz * dz) / (f32(2.0) * sig[j] * sig[j]) - log_std[j] - f32(_LOG_SQRT_2PI)
        logp[i] = lp
    return A, V[:, 0].copy(), logp


@njit(cache=True)
def values_of(obs: np.ndarray, theta: np.ndarray, net: Net) -> np.ndarray:  # pragma: no cover
    """The value net's estimates (n,) float32 for observations ``obs`` (n, d)."""
    lay = _layers(net)
    _, V = _forward(obs, theta, lay.vf, net.vf_widths, lay.value, 1, net.tanh)
    return V[:, 0].copy()


@njit(cache=True)
def _size(n_in: int, widths: np.ndarray) -> int:  # pragma: no cover - compiled
    """The number of parameters of hidden layers ``widths`` on ``n_in`` inputs."""
    total = 0
    for w in widths:
        total += w * (n_in + 1)
        n_in = w
    return total


@njit(cache=True)
def _layers(net: Net) -> Layers:  # pragma: no cover - compiled
    """The offsets of the policy's parts in a flat buffer (:class:`Layers`)."""
    pi = 0 if net.discrete else net.n_act
    vf = pi + _size(net.n_obs, net.pi_widths)
    action = vf + _size(net.n_obs, net.vf_widths)
    value = action + net.n_act * (net.pi_widths[-1] + 1)
    return Layers(pi=pi, vf=vf, action=action, value=value)


@njit(cache=True)
def _bias_act(Z: np.ndarray, b: np.ndarray, tanh: bool) -> None:  # pragma: no cover - compiled
    """``Z = activation(Z + b)`` in place (b broadcast over the rows)."""
    n, m = Z.shape
    if tanh:
        for i in range(n):
            for j in range(m):
                Z[i, j] = np.tanh(Z[i, j] + b[j])
    else:
        for i in range(n):
            for j in range(m):
                Z[i, j] = np.maximum(Z[i, j] + b[j], np.float32(0.0))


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
def _forward(
    X: np.ndarray, theta: np.ndarray, o: int, widths: np.ndarray, o_out: int, n_out: int,
    tanh: bool,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip  # pragma: no cover - compiled
    """An MLP on ``X`` (B, d): its hidden layers' outputs and its output (B, n_out).

    The hidden layers (``widths``) start at offset ``o`` of ``theta``, the
    output layer at ``o_out`` (:class:`Layers`).  The hidden outputs come
    flat, layer after layer, each (B, width) row-major (:func:`_backward` reads them).
    """
    B, n_in = X.shape
    H = np.empty(B * widths.sum(), dtype=np.float32)
    inp = X
    h = 0
    for w in widths:
        W = theta[o : o + w * n_in].reshape(w, n_in)
        o += w * n_in
        out = H[h : h + B * w].reshape(B, w)
        h += B * w
        np.dot(inp, W.T, out)
        _bias_act(out, theta[o : o + w], tanh)
        o += w
        inp = out
        n_in = w
    Wo = theta[o_out : o_out + n_out * n_in].reshape(n_out, n_in)
    bo = theta[o_out + n_out * n_in : o_out + n_out * (n_in + 1)]
    return H, np.dot(inp, Wo.T) + bo


@njit(cache=True)
def _backward(
    d_out: np.ndarray, X: np.ndarray, H: np.ndarray, theta: np.ndarray, o: int,
    widths: np.ndarray, o_out: int, grad: np.ndarray, tanh: bool,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """The gradients of :func:`_forward`'s parameters from the output gradient ``d_out``,
    into ``grad`` at the parameters' offsets; ``H``: :func:`_forward`'s hidden outputs."""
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
    lay = _layers(net)
    k = net.n_act
    log_std = theta[0 : 0 if discrete else k]
    # forward
    H, Z = _forward(X, theta, lay.pi, net.pi_widths, lay.action, k, tanh)
    K, V2 = _forward(X, theta, lay.vf, net.vf_widths, lay.value, 1, tanh)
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
                lp += -(dz * dz) / (f32(2.0) * sig[j] * sig[j]) - log_std[j] - f32(_LOG_SQRT_2PI)
            logp[i] = lp
            ent[i] = (f32(0.5) + f32(_LOG_SQRT_2PI) + log_std).sum()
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
