"""A policy's description in ``model_meta.json``, and the policy rebuilt from it.

The description is the meta's ``policy`` entry.

:func:`describe_policy` gives the plain JSON of an SB3 ``ActorCriticPolicy``: its class,
``net_arch``, activation, optimizer and its settings, and the observation and action
spaces (:func:`space_to_json`).  :func:`build_policy` rebuilds the policy from it, the
class, activation and optimizer looked up by name in fixed tables
(:data:`POLICY_CLASSES`, :data:`OPTIMIZERS`, :data:`hppo.rl.ppo.ACTIVATIONS`); an
unknown name is refused, so nothing named in a file is imported or called.
"""

from __future__ import annotations

from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import ConstantSchedule

from hppo.rl.ppo import ACTIVATIONS

#: the policy classes and optimizers a model folder may name (by ``type(...).__name__``)
POLICY_CLASSES: dict[str, type[ActorCriticPolicy]] = {"ActorCriticPolicy": ActorCriticPolicy}
OPTIMIZERS: dict[str, type[torch.optim.Optimizer]] = {"Adam": torch.optim.Adam}


def space_to_json(space: spaces.Space[Any]) -> dict[str, Any]:
    """A Box or Discrete space as plain JSON."""
    if isinstance(space, spaces.Box):
        return {"type": "Box", "shape": list(space.shape), "dtype": str(space.dtype),
                "low": space.low.ravel().tolist(), "high": space.high.ravel().tolist()}  # fmt: skip
    if isinstance(space, spaces.Discrete):
        return {"type": "Discrete", "n": int(space.n), "start": int(space.start)}
    raise ValueError(f"hppo stores Box and Discrete spaces only, not {space}")


def space_from_json(d: dict[str, Any]) -> spaces.Space[Any]:
    """The space :func:`space_to_json` described; ValueError/KeyError/TypeError if malformed."""
    if d["type"] == "Discrete":
        return spaces.Discrete(int(d["n"]), start=int(d.get("start", 0)))
    if d["type"] != "Box":
        raise ValueError(f"unknown space type {d['type']!r} (Box or Discrete)")
    if d["dtype"] not in ("float32", "float64"):
        raise ValueError(f"unsupported Box dtype {d['dtype']!r} (float32 or float64)")
    shape = tuple(int(n) for n in d["shape"])
    low, high = (np.array([float(v) for v in d[k]], dtype=d["dtype"]).reshape(shape)
                 for k in ("low", "high"))  # fmt: skip
    return spaces.Box(low, high, shape, dtype=d["dtype"])


def describe_policy(policy: ActorCriticPolicy) -> dict[str, Any]:
    """What :func:`build_policy` needs to rebuild ``policy`` (the ``policy`` entry of the meta)."""
    activation = {c: n for n, c in ACTIVATIONS.items()}.get(policy.activation_fn)
    kind, optimizer = type(policy).__name__, type(policy.optimizer).__name__
    if POLICY_CLASSES.get(kind) is not type(policy) or OPTIMIZERS.get(optimizer) is None:
        raise ValueError(f"hppo stores {sorted(POLICY_CLASSES)} with {sorted(OPTIMIZERS)}, "
                         f"not {kind} with {optimizer}")  # fmt: skip
    if activation is None:
        raise ValueError(f"hppo stores the activations {sorted(ACTIVATIONS)}, not "
                         f"{policy.activation_fn.__name__}")  # fmt: skip
    if (policy.use_sde or policy.squash_output or not policy.share_features_extractor
            or policy.features_extractor_class is not FlattenExtractor):  # fmt: skip
        raise ValueError("hppo stores MLP policies with SB3's defaults (a shared flatten "
                         "extractor, no gSDE, no squashing) only")  # fmt: skip
    return {
        "class": kind, "net_arch": policy.net_arch, "activation": activation,
        "optimizer": optimizer, "optimizer_kwargs": dict(policy.optimizer_kwargs),
        "observation_space": space_to_json(policy.observation_space),
        "action_space": space_to_json(policy.action_space),
    }  # fmt: skip


def _net_arch(v: Any) -> list[int] | dict[str, list[int]]:
    def layers(x: Any) -> list[int]:
        if not isinstance(x, list) or not all(isinstance(n, int) and n > 0 for n in x):
            raise ValueError(f"net_arch layers must be lists of positive integers, got {x!r}")
        return list(x)

    if isinstance(v, dict) and set(v) <= {"pi", "vf"}:
        return {str(k): layers(x) for k, x in v.items()}
    return layers(v)


def _scalars(v: Any) -> dict[str, Any]:
    """An optimizer's keyword arguments: numbers, booleans, null, lists of numbers."""
    ok = (bool, int, float, type(None))
    if not isinstance(v, dict) or not all(
        isinstance(x, ok) or (isinstance(x, list) and all(isinstance(y, ok) for y in x))
        for x in v.values()
    ):
        raise ValueError(f"optimizer_kwargs must map names to numbers, got {v!r}")
    return {str(k): tuple(x) if isinstance(x, list) else x for k, x in v.items()}


def _lookup(table: dict[str, Any], name: Any, what: str) -> Any:
    if name not in table:
        raise ValueError(f"unknown {what} {name!r} (known: {', '.join(sorted(table))})")
    return table[name]


class NoOptimizer:
    """The optimizer of a policy rebuilt to predict: it holds the settings, steps nothing.

    The policy is :func:`build_policy`'s.

    A torch optimizer's first construction in a process imports ``torch._dynamo``
    (2.3 s of a 2.4 s model load here), and a loaded policy's optimizer is never used:
    training builds its own PPO and gives it the saved optimizer state
    (:meth:`hppo.rl.model_io.SavedModel.load_into`).
    """

    def __init__(self, params: Any, lr: float, **kwargs: Any) -> None:
        self.defaults = {"lr": lr, **kwargs}


def build_policy(desc: dict[str, Any]) -> ActorCriticPolicy:
    """A policy as :func:`describe_policy` described it, to load weights into and predict.

    Saved weights are loaded into it; its ``optimizer`` is a :class:`NoOptimizer`;
    ``desc``'s optimizer and its settings are checked.

    Its initial weights are torch's defaults, not SB3's orthogonal ones (half
    the time of a load goes into those QR decompositions otherwise).
    """
    cls = _lookup(POLICY_CLASSES, desc["class"], "policy class")
    _lookup(OPTIMIZERS, desc["optimizer"], "optimizer")
    return cls(  # type: ignore[no-any-return]
        space_from_json(desc["observation_space"]),
        space_from_json(desc["action_space"]),
        ConstantSchedule(0.0),  # the learning rate: training sets it from PPO's schedule
        net_arch=_net_arch(desc["net_arch"]),
        activation_fn=_lookup(ACTIVATIONS, desc["activation"], "activation"),
        optimizer_class=cast(Any, NoOptimizer),
        optimizer_kwargs=_scalars(desc["optimizer_kwargs"]),
        ortho_init=False,
    )
