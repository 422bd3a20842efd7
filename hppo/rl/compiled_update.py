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
:class:`Buffers`, :class:`Loss`, :class:`Optimizer`) and reads the parameter
buffer through :class:`Layers`.  It is called once per epoch, so the records
are passed as they are (the plain-tuple form of :mod:`hppo.plants.kernels`
saves microseconds per call, nothing here).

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

Supported: two hidden layers each for the policy and the value net (as all
hppo presets), ReLU or tanh, separate networks, ``Discrete`` actions or a
``Box`` with a state-independent log std; no value clipping.  Anything else
is refused with a message naming what to change.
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
#: names of the policy's parameters, in the order of the flat buffer (log_std first if any)
LAYERS = (
    "mlp_extractor.policy_net.0", "mlp_extractor.policy_net.2",
    "mlp_extractor.value_net.0", "mlp_extractor.value_net.2", "action_net", "value_net",
)  # fmt: skip


class Net(NamedTuple):
    """The policy's layout: action kind, activation and every layer's width."""

    #: ``Discrete`` actions (softmax), else a ``Box`` (Gaussian, state-independent log std)
    discrete: bool
    #: tanh activations, else ReLU
    tanh: bool
    n_obs: int
    pi_hidden_1: int
    pi_hidden_2: int
    vf_hidden_1: int
    vf_hidden_2: int
    #: number of actions (Discrete) or action dimensions (Box)
    n_act: int


class Layers(NamedTuple):
    """Views of one flat buffer (parameters or gradients) as the policy's layers."""

    #: the Gaussian's log std (k,); empty for Discrete actions
    log_std: np.ndarray
    pi_w1: np.ndarray
    pi_b1: np.ndarray
    pi_w2: np.ndarray
    pi_b2: np.ndarray
    vf_w1: np.ndarray
    vf_b1: np.ndarray
    vf_w2: np.ndarray
    vf_b2: np.ndarray
    action_w: np.ndarray
    action_b: np.ndarray
    value_w: np.ndarray
    value_b: np.ndarray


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


def param_names(discrete: bool) -> list[str]:
    """The policy's parameter names in the order of the flat buffer."""
    names = [f"{layer}.{k}" for layer in LAYERS for k in ("weight", "bias")]
    return names if discrete else ["log_std", *names]


def unsupported(model: Any) -> str | None:
    """Why ``model``'s policy cannot use the compiled update, or None if it can."""
    p = model.policy
    names = [n for n, _ in p.named_parameters()]
    want = param_names(isinstance(model.action_space, spaces.Discrete))
    if isinstance(model.action_space, spaces.Box):
        if getattr(p, "use_sde", False) or len(model.action_space.shape) != 1:
            return "state-dependent exploration or multi-dimensional Box actions"
    elif not isinstance(model.action_space, spaces.Discrete):
        return f"action space {type(model.action_space).__name__}"
    if sorted(names) != sorted(want):
        return "a policy other than 2 hidden layers each for the policy and value nets"
    acts = {type(m).__name__ for m in p.mlp_extractor.modules()} & {"ReLU", "Tanh", "ELU", "GELU"}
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
        self.params = [named[n] for n in param_names(self.discrete)]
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
        w1 = named["mlp_extractor.policy_net.0.weight"]
        self.net = Net(
            discrete=self.discrete,
            tanh=any(isinstance(m, torch.nn.Tanh) for m in policy.mlp_extractor.modules()),
            n_obs=w1.shape[1],
            pi_hidden_1=w1.shape[0],
            pi_hidden_2=named["mlp_extractor.policy_net.2.weight"].shape[0],
            vf_hidden_1=named["mlp_extractor.value_net.0.weight"].shape[0],
            vf_hidden_2=named["mlp_extractor.value_net.2.weight"].shape[0],
            n_act=named["action_net.weight"].shape[0],
        )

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
    wts = _views(theta, net)
    _, _, Z = _forward(obs, wts.pi_w1, wts.pi_b1, wts.pi_w2, wts.pi_b2, wts.action_w,
                       wts.action_b, net.tanh)  # fmt: skip
    _, _, V = _forward(obs, wts.vf_w1, wts.vf_b1, wts.vf_w2, wts.vf_b2, wts.value_w,
                       wts.value_b, net.tanh)  # fmt: skip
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
    log_std = wts.log_std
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
    wts = _views(theta, net)
    _, _, V = _forward(obs, wts.vf_w1, wts.vf_b1, wts.vf_w2, wts.vf_b2, wts.value_w,
                       wts.value_b, net.tanh)  # fmt: skip
    return V[:, 0].copy()


@njit(cache=True, inline="always")
def _act(z: np.ndarray, tanh: bool) -> np.ndarray:  # pragma: no cover - compiled
    return np.tanh(z) if tanh else np.maximum(z, np.float32(0.0))


@njit(cache=True, inline="always")
def _dact(h: np.ndarray, tanh: bool) -> np.ndarray:  # pragma: no cover - compiled
    """The activation's derivative, from its output ``h``."""
    if tanh:
        return np.float32(1.0) - h * h
    return (h > 0).astype(np.float32)


@njit(cache=True, inline="always")
def _forward(
    X: np.ndarray, W1: np.ndarray, b1: np.ndarray, W2: np.ndarray, b2: np.ndarray,
    Wo: np.ndarray, bo: np.ndarray, tanh: bool,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip  # pragma: no cover - compiled
    """Both hidden layers' outputs and the output layer of a 2-hidden-layer MLP."""
    H1 = _act(np.dot(X, W1.T) + b1, tanh)
    H2 = _act(np.dot(H1, W2.T) + b2, tanh)
    return H1, H2, np.dot(H2, Wo.T) + bo


@njit(cache=True, inline="always")
def _backward(
    d_out: np.ndarray, X: np.ndarray, H1: np.ndarray, H2: np.ndarray, W2: np.ndarray,
    Wo: np.ndarray, gW1: np.ndarray, gb1: np.ndarray, gW2: np.ndarray, gb2: np.ndarray,
    gWo: np.ndarray, gbo: np.ndarray, tanh: bool,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """Gradients of :func:`_forward`'s weights from the output gradient ``d_out``, in place."""
    gWo[:, :] = np.dot(d_out.T, H2)
    gbo[:] = d_out.sum(axis=0)
    d2 = np.dot(d_out, Wo) * _dact(H2, tanh)
    gW2[:, :] = np.dot(d2.T, H1)
    gb2[:] = d2.sum(axis=0)
    d1 = np.dot(d2, W2) * _dact(H1, tanh)
    gW1[:, :] = np.dot(d1.T, X)
    gb1[:] = d1.sum(axis=0)


@njit(cache=True, inline="always")
def _layer(
    theta: np.ndarray, o: int, n_out: int, n_in: int
) -> tuple[np.ndarray, np.ndarray, int]:  # pragma: no cover - compiled
    """A linear layer's weight (n_out, n_in) and bias at offset ``o``, and the next offset."""
    W = theta[o : o + n_out * n_in].reshape(n_out, n_in)
    o += n_out * n_in
    return W, theta[o : o + n_out], o + n_out


@njit(cache=True)
def _views(flat: np.ndarray, net: Net) -> Layers:  # pragma: no cover - compiled
    """The flat buffer ``flat`` (parameters or gradients) as the policy's layers."""
    k = net.n_act
    o = 0
    if net.discrete:
        log_std = flat[0:0]
    else:
        log_std = flat[0:k]
        o = k
    pi_w1, pi_b1, o = _layer(flat, o, net.pi_hidden_1, net.n_obs)
    pi_w2, pi_b2, o = _layer(flat, o, net.pi_hidden_2, net.pi_hidden_1)
    vf_w1, vf_b1, o = _layer(flat, o, net.vf_hidden_1, net.n_obs)
    vf_w2, vf_b2, o = _layer(flat, o, net.vf_hidden_2, net.vf_hidden_1)
    action_w, action_b, o = _layer(flat, o, k, net.pi_hidden_2)
    value_w, value_b, o = _layer(flat, o, 1, net.vf_hidden_2)
    return Layers(
        log_std=log_std, pi_w1=pi_w1, pi_b1=pi_b1, pi_w2=pi_w2, pi_b2=pi_b2, vf_w1=vf_w1,
        vf_b1=vf_b1, vf_w2=vf_w2, vf_b2=vf_b2, action_w=action_w, action_b=action_b,
        value_w=value_w, value_b=value_b,
    )  # fmt: skip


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
    wts = _views(theta, net)
    gr = _views(grad, net)  # the gradient buffer, layer by layer
    log_std = wts.log_std
    # forward
    H1, H2, Z = _forward(
        X, wts.pi_w1, wts.pi_b1, wts.pi_w2, wts.pi_b2, wts.action_w, wts.action_b, tanh
    )
    K1, K2, V2 = _forward(
        X, wts.vf_w1, wts.vf_b1, wts.vf_w2, wts.vf_b2, wts.value_w, wts.value_b, tanh
    )
    V = V2[:, 0]
    k = Z.shape[1]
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
        gls = gr.log_std
        for j in range(k):
            gls[j] = f32(-ent_coef)
        for i in range(B):
            for j in range(k):
                dz = A[i, j] - Z[i, j]
                dZ[i, j] = dlp[i] * dz / sig2[j]
                gls[j] += dlp[i] * (dz * dz / sig2[j] - f32(1.0))
    dV = (f32(2.0 * vf_coef / B) * (V - ret)).reshape(B, 1)
    _backward(dZ, X, H1, H2, wts.pi_w2, wts.action_w, gr.pi_w1, gr.pi_b1, gr.pi_w2, gr.pi_b2,
              gr.action_w, gr.action_b, tanh)  # fmt: skip  # policy net
    _backward(dV, X, K1, K2, wts.vf_w2, wts.value_w, gr.vf_w1, gr.vf_b1, gr.vf_w2, gr.vf_b2,
              gr.value_w, gr.value_b, tanh)  # fmt: skip  # value net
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
