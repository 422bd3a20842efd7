"""SB3's ``MlpPolicy`` for the compiled arithmetic (``ppo.update=compiled``).

Its parameters as one flat buffer and its forward pass compiled.

:func:`flat_policy` makes the policy's parameters views into one flat float32 buffer,
and Adam's moments too (:class:`FlatPolicy`: numpy views of the torch tensors, so
saving, loading, resuming and prediction are SB3's).  The compiled code finds the
layers in it from :class:`Layers`' offsets (:func:`layer_offsets`) and the nets'
widths in :class:`Net` (an int64 array each, so one compiled specialisation serves
every depth).  :mod:`hppo.rl.compiled_update` runs PPO's update on these buffers,
and :mod:`hppo.rl.compiled_rollouts` collects rollouts with them, both through the same
forward pass (:func:`mlp_forward`).

Supported (:func:`unsupported` says why not): SB3's ``MlpPolicy`` with separate
policy and value MLPs of any number (at least one) of hidden layers each, each net
its own depth and widths (``ppo.pi_layers``, ``ppo.vf_layers``), ReLU or tanh;
``Discrete`` actions or a 1-d ``Box`` with a state-independent log std; Adam without
weight decay; no value clipping.  Anything else (a net without hidden layers,
state-dependent exploration, other activations, optimizers or feature extractors)
is refused with a message naming what to change.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
import torch
from gymnasium import spaces
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)

#: the Gaussian log-density's constant, log(sqrt(2 pi))
LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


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


class Buffers(NamedTuple):
    """Flat float32 buffers, all in the order of :func:`param_names`; updated in place."""

    theta: np.ndarray
    grad: np.ndarray
    #: Adam's first and second moments
    exp_avg: np.ndarray
    exp_avg_sq: np.ndarray


def param_names(discrete: bool, pi_depth: int = 2, vf_depth: int = 2) -> list[str]:
    """The policy's parameter names in the order of the flat buffer.

    For ``pi_depth`` and ``vf_depth`` hidden layers (SB3's ``MlpExtractor``: a Linear layer
    every other module).
    """
    layers = [*(f"mlp_extractor.policy_net.{2 * i}" for i in range(pi_depth)),
              *(f"mlp_extractor.value_net.{2 * i}" for i in range(vf_depth)),
              "action_net", "value_net"]  # fmt: skip
    names = [f"{layer}.{k}" for layer in layers for k in ("weight", "bias")]
    return names if discrete else ["log_std", *names]


def _hidden(seq: Any) -> list[torch.nn.Linear] | None:
    """The Linear layers of an ``MlpExtractor`` net (Linear, activation, Linear, ...).

    None if it is not of that form.
    """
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
        assert total == layer_offsets(self.net).value + self.net.vf_widths[-1] + 1, "the layout"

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
        """Set Adam's torch ``step`` counters to the compiled update's count (:attr:`step`)."""
        for p in self.params:
            self.opt.state[p]["step"].fill_(self.step)


def flat_policy(model: Any) -> FlatPolicy:
    """The model's :class:`FlatPolicy`, made once (again if a load replaced the parameters).

    Raises ValueError naming what the compiled arithmetic does not support.
    """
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


@njit(cache=True)
def _size(n_in: int, widths: np.ndarray) -> int:  # pragma: no cover - compiled
    """The number of parameters of hidden layers ``widths`` on ``n_in`` inputs."""
    total = 0
    for w in widths:
        total += w * (n_in + 1)
        n_in = w
    return total


@njit(cache=True)
def layer_offsets(net: Net) -> Layers:  # pragma: no cover - compiled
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
def mlp_forward(
    X: np.ndarray, theta: np.ndarray, o: int, widths: np.ndarray, o_out: int, n_out: int,
    tanh: bool,
) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip  # pragma: no cover - compiled
    """An MLP on ``X`` (B, d): its hidden layers' outputs and its output (B, n_out).

    The hidden layers (``widths``) start at offset ``o`` of ``theta``, the
    output layer at ``o_out`` (:class:`Layers`).  The hidden outputs come
    flat, layer after layer, each (B, width) row-major (the update's backward pass in
    :mod:`hppo.rl.compiled_update` reads them).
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
