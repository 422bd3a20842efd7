"""What continues a training run exactly: ``training_state.npz`` beside a checkpoint's model.

A model folder's weights, Adam's state and the normalizer's statistics are not all the next
update depends on.  PPO's next rollout also reads every env copy's episode so far (states,
times, step counts, random generators, the disturbance's and estimator's state),
VecNormalize's running returns, VecMonitor's episode sums, PPO's last observation, and the
random generators: torch's draws the actions, NumPy's global one the minibatches.
:func:`capture` takes all of it at a rollout boundary (after an update, before the next
rollout) and :func:`restore` puts it into a freshly built PPO (the same config), so a
resumed run draws, steps and updates as the uninterrupted one would have.

The env is walked generically: every attribute of the env wrappers and of hppo's objects
(numbers, strings, numeric arrays, generators, lists, tuples, dicts of them) is taken, and
restored in place (arrays copied into the live ones, generators given their state), so what
compiled code holds of them stays valid.  Functions, compiled code, Gymnasium spaces and the
memory addresses of the generators (:class:`hppo.rng.Draws`, rebuilt from them) are left
out.  Stored as numeric arrays and one JSON document, read with ``allow_pickle=False``:
nothing is unpickled.
"""

from __future__ import annotations

import collections
import dataclasses
import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import torch

from hppo.rl.model_format import DAMAGED, ModelFileError, short_reason
from hppo.rng import Draws

#: the file beside a checkpoint's model; its presence marks a consistent checkpoint
TRAINING_STATE_FILE = "training_state.npz"
#: the classes whose attributes :func:`capture` walks: hppo's, SB3's env wrappers and stats
_WALKED = ("hppo.", "stable_baselines3.common.vec_env", "stable_baselines3.common.running_mean_std")
#: attributes never walked (VecEnvWrapper's copy of its class's members)
_SKIPPED = frozenset({"class_attributes"})
#: PPO's own attributes that the next rollout reads
_MODEL_KEYS = ("num_timesteps", "_n_updates", "_episode_num", "_last_obs", "_last_episode_starts",
               "_last_original_obs")  # fmt: skip
_SKIP = object()


@dataclasses.dataclass
class TrainingState:
    """A captured training state: a JSON-able tree whose arrays are in ``arrays``."""

    tree: dict[str, Any]
    arrays: dict[str, np.ndarray]

    @property
    def num_timesteps(self) -> int:
        """The steps trained on when it was captured."""
        return int(self.tree["model"]["num_timesteps"]["v"])

    @property
    def n_updates(self) -> int:
        """SB3's ``_n_updates`` when it was captured."""
        return int(self.tree["model"]["_n_updates"]["v"])

    @property
    def callbacks(self) -> dict[str, Any]:
        """The training callbacks' own states (e.g. a stop rule's counters), by name."""
        return dict(self.tree.get("callbacks") or {})


class _Capture:
    def __init__(self) -> None:
        self.arrays: dict[str, np.ndarray] = {}
        self.seen: set[int] = set()

    def array(self, a: np.ndarray) -> dict[str, Any]:
        key = f"a{len(self.arrays)}"
        self.arrays[key] = np.array(a, copy=True)
        return {"a": key}

    def node(self, v: Any) -> Any:
        if v is None or isinstance(v, (bool, int, float, str)):
            return {"v": v}
        if isinstance(v, np.ndarray | np.generic):
            return self.array(np.asarray(v)) if np.asarray(v).dtype.kind in "biufcU" else _SKIP
        if isinstance(v, np.random.Generator):
            return {"rng": v.bit_generator.state}
        if isinstance(v, Draws):  # memory addresses: rebuilt from the generators
            return _SKIP
        if isinstance(v, (list, tuple, collections.deque)):
            seq = [self.node(x) for x in v]
            if any(x is _SKIP for x in seq):
                return _SKIP
            return {"seq": seq, "kind": "tuple" if isinstance(v, tuple) else "list"}
        if isinstance(v, dict):
            if not all(isinstance(k, str) for k in v):
                return _SKIP
            entries = {k: self.node(x) for k, x in v.items()}
            return {"map": {k: x for k, x in entries.items() if x is not _SKIP}}
        if type(v).__module__.startswith(_WALKED) and hasattr(v, "__dict__"):
            if id(v) in self.seen:  # restored where first met
                return _SKIP
            self.seen.add(id(v))
            attrs = {k: self.node(x) for k, x in vars(v).items()
                     if k not in _SKIPPED and not k.startswith("__")}  # fmt: skip
            return {"obj": type(v).__qualname__, "module": type(v).__module__,
                    "attrs": {k: x for k, x in attrs.items() if x is not _SKIP}}  # fmt: skip
        return _SKIP


def capture(model: Any, callbacks: dict[str, Any] | None = None) -> TrainingState:
    """The state of ``model`` (an SB3 PPO) and its env that the next rollout reads.

    ``callbacks``: the states of training callbacks that decide what follows (a stop
    rule's counters), by name, JSON-able; kept as they are (:attr:`TrainingState.callbacks`).
    """
    c = _Capture()
    np_state: Any = np.random.get_state()  # noqa: NPY002 - the global generator SB3 draws from
    version, words, gauss = random.getstate()  # 625 ints: one array, not 625 nodes
    tree = {
        "model": {k: c.node(getattr(model, k, None)) for k in _MODEL_KEYS},
        "ep_info_buffer": c.node(list(model.ep_info_buffer or [])),
        "env": c.node(model.get_env()),
        "torch_rng": c.array(torch.get_rng_state().numpy()),
        "numpy_rng": {"name": np_state[0], "keys": c.array(np_state[1]),
                      "rest": [int(np_state[2]), int(np_state[3]), float(np_state[4])]},
        "python_rng": {"version": version, "words": c.array(np.array(words, dtype=np.int64)),
                       "gauss": gauss},
        "callbacks": json.loads(json.dumps(callbacks or {})),  # a copy, as it is now
    }  # fmt: skip
    return TrainingState(tree, c.arrays)


class _Restore:
    def __init__(self, state: TrainingState, where: str) -> None:
        self.arrays, self.where = state.arrays, where

    def misfit(self, what: str) -> ModelFileError:
        return ModelFileError(
            f"{self.where} does not fit the env this run builds ({what}); resume the run with "
            "the hppo and the config that wrote it"
        )

    def value(self, live: Any, node: dict[str, Any]) -> Any:
        """The restored value: ``live`` itself, changed in place where it can be."""
        if "v" in node:
            same = type(live) is type(node["v"]) and live == node["v"]  # a plain value
            return live if same else node["v"]
        if "a" in node:
            saved = self.arrays[node["a"]]
            if isinstance(live, np.ndarray) and live.shape == saved.shape and \
                    live.dtype == saved.dtype and live.flags.writeable:  # fmt: skip
                live[...] = saved
                return live
            return saved[()] if isinstance(live, np.generic) else saved.copy()
        if "rng" in node:
            if not isinstance(live, np.random.Generator):
                live = np.random.Generator(getattr(np.random, node["rng"]["bit_generator"])())
            live.bit_generator.state = node["rng"]
            return live
        if "seq" in node:
            return self.sequence(live, node)
        if "map" in node:
            out = live if isinstance(live, dict) else {}
            for k, child in node["map"].items():
                out[k] = self.value(out.get(k), child)
            return out
        if live is None:  # made after the env was built (at a reset): made again here
            live = self.made(node)
        if not (hasattr(live, "__dict__") and type(live).__qualname__ == node["obj"]):
            raise self.misfit(f"a {node['obj']} where it has {type(live).__qualname__}")
        attrs = vars(live)
        for k, child in node["attrs"].items():
            new = self.value(attrs.get(k), child)
            if new is not attrs.get(k):
                object.__setattr__(live, k, new)
        return live

    def made(self, node: dict[str, Any]) -> Any:
        """An empty object of the node's class (one :func:`capture` walks; no code of it run)."""
        import importlib

        module = str(node.get("module", ""))
        if not module.startswith(_WALKED):
            raise self.misfit(f"a {node['obj']} of {module!r}")
        cls: Any = importlib.import_module(module)
        for part in str(node["obj"]).split("."):
            cls = getattr(cls, part)
        return object.__new__(cls)

    def sequence(self, live: Any, node: dict[str, Any]) -> Any:
        items = node["seq"]
        fits = isinstance(live, (list, tuple)) and len(live) == len(items)
        old = list(live) if fits else [None] * len(items)
        new = [self.value(o, child) for o, child in zip(old, items, strict=True)]
        if node["kind"] == "list":
            if isinstance(live, list) and fits:
                live[:] = new
                return live
            return new
        if fits and all(a is b for a, b in zip(old, new, strict=True)):
            return live
        return type(live)(*new) if hasattr(live, "_fields") else tuple(new)


def restore(model: Any, state: TrainingState, where: str = "the training state") -> None:
    """Put ``state`` (:func:`capture`) into ``model`` and its env (built from the same config).

    Raises
    ------
    ModelFileError
        If the env does not have what the state holds (another env, another hppo).
    """
    r = _Restore(state, where)
    tree = state.tree
    try:
        r.value(model.get_env(), tree["env"])
        for k, child in tree["model"].items():
            setattr(model, k, r.value(getattr(model, k, None), child))
        infos = r.value(None, tree["ep_info_buffer"])
        model.ep_info_buffer = collections.deque(infos, maxlen=model._stats_window_size)
        if model.ep_success_buffer is None:  # learn() makes both when the first is None
            model.ep_success_buffer = collections.deque(maxlen=model._stats_window_size)
        torch.set_rng_state(torch.from_numpy(r.arrays[tree["torch_rng"]["a"]].copy()))
        nr = tree["numpy_rng"]
        mt: Any = (nr["name"], r.arrays[nr["keys"]["a"]], *nr["rest"])
        np.random.set_state(mt)  # noqa: NPY002
        pr = tree["python_rng"]
        words = tuple(int(w) for w in r.arrays[pr["words"]["a"]])
        random.setstate((pr["version"], words, pr["gauss"]))
    except ModelFileError:
        raise
    except (KeyError, TypeError, ValueError, IndexError, RuntimeError, AttributeError) as e:
        raise r.misfit(short_reason(e)) from None


def write_state(path: Path, state: TrainingState) -> None:
    """``state`` as ``.npz`` at ``path``: its arrays and its tree as one JSON string."""
    with path.open("wb") as fh:
        arrays: dict[str, Any] = {"__tree__": np.array(json.dumps(state.tree)), **state.arrays}
        np.savez(fh, **arrays)


def read_state(path: Path) -> TrainingState:
    """The state :func:`write_state` wrote (no pickles); ModelFileError if it cannot be read."""
    try:
        with np.load(path, allow_pickle=False) as z:
            tree = json.loads(str(z["__tree__"]))
            arrays = {k: z[k] for k in z.files if k != "__tree__"}
    except (OSError, ValueError, KeyError, EOFError) as e:
        raise ModelFileError(f"{path} cannot be read ({short_reason(e)}); {DAMAGED}") from None
    if not isinstance(tree, dict) or not {"model", "env"} <= set(tree):
        raise ModelFileError(f"{path} holds no training state; {DAMAGED}")
    return TrainingState(tree, arrays)
