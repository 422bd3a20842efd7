"""How a trained model is stored, and loaded without unpickling anything.

A model folder (a ``hppo train`` run folder, its ``best/``, a
``checkpoints/step_<N>/``) holds three files:

``policy.pt`` (:data:`MODEL_FILE`)
    ``torch.save({"policy": <policy state_dict>, "optimizer": <Adam state_dict>})``:
    tensors, numbers and strings only.  Read with ``torch.load(weights_only=True)``,
    which refuses anything else (an object to rebuild, a function to call).
``normalization.npz`` (:data:`NORM_FILE`)
    VecNormalize's running statistics, numeric arrays (:data:`NORM_ARRAYS`), read
    with ``np.load(allow_pickle=False)``; absent when training used no VecNormalize.
``model_meta.json`` (:data:`META_FILE`)
    What the model was trained on (``hppo.commands.train``: plant, task, action,
    PPO settings ``ppo``, ``seed``, the config ...) and what rebuilds it:
    ``format`` and ``format_version``; ``policy`` (its class, ``net_arch``,
    activation, optimizer and its settings, the observation and action spaces as
    plain JSON); ``normalization`` (VecNormalize's settings, or null);
    ``num_timesteps``, ``n_updates`` (SB3's ``_n_updates``) and ``n_envs``.

The policy is rebuilt from ``policy`` (class, activation and optimizer looked up
by name in fixed tables; an unknown name is refused) and its weights loaded with
``load_state_dict(strict=True)``.  Nothing in these files is executed, so a model
from anyone can be loaded.  One writer (:func:`save_model`), two readers over one
reading of the files (:func:`read_model`): :func:`load_policy` for prediction and
:func:`load_for_training` for ``hppo train resume=``.

Folders written before this format hold Stable-Baselines3's ``model.zip`` and a
pickled ``vecnormalize.pkl`` (:data:`LEGACY_FILES`).  Loading those (``PPO.load``,
``pickle.load``) runs code stored in them, so both readers refuse them unless
``trust_model=True``.  Every problem with a folder's files is a
:class:`ModelFileError` (a ``ValueError``) that names the file and what to do.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import pickle
import re
import struct
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any, cast

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.torch_layers import FlattenExtractor
from stable_baselines3.common.utils import ConstantSchedule
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from hppo.rl.normalize import FastVecNormalize
from hppo.rl.ppo import ACTIVATIONS, HppoPPO, PPOSettings, build_ppo

FORMAT = "hppo-model"
FORMAT_VERSION = 1
MODEL_FILE = "policy.pt"
NORM_FILE = "normalization.npz"
META_FILE = "model_meta.json"
LEGACY_MODEL_FILE = "model.zip"
LEGACY_NORM_FILE = "vecnormalize.pkl"
#: the pickled files of a folder written before this format
LEGACY_FILES: tuple[str, ...] = (LEGACY_MODEL_FILE, LEGACY_NORM_FILE)

#: the policy classes and optimizers a model folder may name (by ``type(...).__name__``)
POLICY_CLASSES: dict[str, type[ActorCriticPolicy]] = {"ActorCriticPolicy": ActorCriticPolicy}
OPTIMIZERS: dict[str, type[torch.optim.Optimizer]] = {"Adam": torch.optim.Adam}
#: VecNormalize's settings, kept in ``model_meta.json`` under ``normalization``
NORM_SETTINGS: tuple[str, ...] = ("norm_obs", "norm_reward", "clip_obs", "clip_reward",
                                  "epsilon", "gamma")  # fmt: skip
#: its running statistics in ``normalization.npz`` (``obs_*`` only with ``norm_obs``)
NORM_ARRAYS: tuple[str, ...] = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var",
                                "ret_count")  # fmt: skip


class ModelFileError(ValueError):
    """A model folder's files are missing, damaged, unsafe to load or inconsistent."""


#: what to do about a damaged file (the end of many messages)
_DAMAGED = "the folder is damaged or not written by hppo: copy it again, or train again"


# ------------------------------------------------------------------------ folders


def model_folder(model_path: str | Path) -> Path:
    """The model folder ``model_path`` names: the folder itself, or any file in it."""
    p = Path(model_path).expanduser()
    folder = p.parent if p.is_file() else p
    if is_model_folder(folder):
        return folder
    raise ModelFileError(
        f"no trained model at {str(model_path)!r}: give a folder written by `hppo train` "
        f"(holding {MODEL_FILE} and {META_FILE}: the run folder, its best/ or a checkpoint) "
        "or a file in it"
    )


def is_model_folder(folder: str | Path) -> bool:
    """Whether ``folder`` holds a model, in this format or the legacy one."""
    return any((Path(folder) / f).is_file() for f in (MODEL_FILE, LEGACY_MODEL_FILE))


def read_meta(folder: str | Path) -> dict[str, Any]:
    """``model_meta.json`` of ``folder`` ({} if there is none)."""
    f = Path(folder) / META_FILE
    if not f.is_file():
        return {}
    try:
        meta = json.loads(f.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ModelFileError(f"{f} is not JSON ({_reason(e)}); {_DAMAGED}") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{f} holds no JSON object; {_DAMAGED}")
    return meta


def _reason(e: BaseException) -> str:
    """A short one-line account of a reader's exception."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    if isinstance(e, pickle.UnpicklingError) and lines[:1] and "Weights only" in lines[0]:
        # torch's refusal: drop its advice (to load with weights_only=False) and links
        skip = ("Check the documentation", "Please file an issue")
        lines = [ln for ln in lines[1:] if not ln.startswith(skip)]
    if lines[:1] and lines[0].startswith("Error(s) in loading state_dict"):
        lines = lines[1:2]  # torch's first mismatch names the tensor and both shapes
    text = " ".join(lines) or type(e).__name__
    text = re.sub(r"^\[enforce fail at [^\]]*\]\s*\.?\s*", "", text)  # torch's C++ prefix
    text = text.split(". ")[0].rstrip(".")
    return text if len(text) <= 200 else text[:197] + "..."


# ------------------------------------------------------------------------- spaces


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


# ------------------------------------------------------------------------- policy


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
    """The optimizer of a policy rebuilt to predict (:func:`build_policy`): it holds the
    settings and steps nothing.

    A torch optimizer's first construction in a process imports ``torch._dynamo``
    (2.3 s of a 2.4 s model load here), and a loaded policy's optimizer is never used:
    training builds its own PPO and gives it the saved optimizer state
    (:meth:`SavedModel.load_into`).
    """

    def __init__(self, params: Any, lr: float, **kwargs: Any) -> None:
        self.defaults = {"lr": lr, **kwargs}


def build_policy(desc: dict[str, Any]) -> ActorCriticPolicy:
    """A policy as :func:`describe_policy` described it, to load saved weights into and
    predict with (its ``optimizer`` is a :class:`NoOptimizer`; ``desc``'s optimizer and
    its settings are checked).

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


# -------------------------------------------------------------------- normalization


@dataclasses.dataclass(frozen=True)
class Normalization:
    """VecNormalize's settings (:data:`NORM_SETTINGS`) and statistics (:data:`NORM_ARRAYS`).

    :meth:`normalize_obs` is VecNormalize's arithmetic, number for number, for
    prediction without an env; :meth:`wrap` is a fresh VecNormalize on an env
    with these statistics, for training on.
    """

    settings: dict[str, Any]
    stats: dict[str, np.ndarray]

    @property
    def norm_obs(self) -> bool:
        return bool(self.settings["norm_obs"])

    @staticmethod
    def _settings(d: Any) -> dict[str, Any]:
        return {k: bool(d[k]) if k.startswith("norm_") else float(d[k]) for k in NORM_SETTINGS}

    @staticmethod
    def _running(norm: VecNormalize) -> dict[str, Any]:
        """VecNormalize's RunningMeanStd by prefix (it has ``obs_rms`` only with ``norm_obs``)."""
        return {"ret": norm.ret_rms, **({"obs": norm.obs_rms} if norm.norm_obs else {})}

    @classmethod
    def of(cls, norm: VecNormalize) -> Normalization:
        """The settings and statistics of ``norm``."""
        stats = {f"{k}_{s}": np.asarray(getattr(r, s), dtype=np.float64)
                 for k, r in cls._running(norm).items()
                 for s in ("mean", "var", "count")}  # fmt: skip
        return cls(cls._settings(vars(norm)), stats)

    def save(self, path: Path) -> None:
        np.savez(path, allow_pickle=False, **self.stats)

    @classmethod
    def load(cls, path: Path, settings: Any, obs_shape: tuple[int, ...]) -> Normalization:
        """The statistics in ``path`` with the meta's ``settings``, checked for ``obs_shape``."""
        try:
            s = cls._settings(settings)
        except (TypeError, KeyError, ValueError) as e:
            raise ModelFileError(f"{path.parent / META_FILE}: bad normalization settings "
                                 f"({_reason(e)}); {_DAMAGED}") from None  # fmt: skip
        want = {k: obs_shape if k in ("obs_mean", "obs_var") else () for k in NORM_ARRAYS
                if s["norm_obs"] or k.startswith("ret_")}  # fmt: skip
        if not path.is_file():
            raise ModelFileError(f"{path} is missing (its {META_FILE} says the model normalises "
                                 "its inputs); copy the whole model folder")  # fmt: skip
        try:
            with path.open("rb") as fh:  # ours to close, also when np.load fails
                data = np.load(fh, allow_pickle=False)
                if not isinstance(data, np.lib.npyio.NpzFile):  # a plain .npy: one array
                    raise ValueError("not an .npz archive")
                stats = {k: np.asarray(data[k]) for k in want}
        except (ValueError, KeyError, OSError, EOFError, zipfile.BadZipFile) as e:
            raise ModelFileError(
                f"{path} cannot be read safely ({_reason(e)}); only numeric arrays are read, "
                f"never pickled objects: {_DAMAGED}"
            ) from None
        for k, shape in want.items():
            a = stats[k]
            if a.dtype.kind != "f" or a.shape != shape:
                raise ModelFileError(f"{path}: {k} is {a.dtype} {a.shape}, expected float "
                                     f"{shape}; {_DAMAGED}")  # fmt: skip
            stats[k] = a.astype(np.float64)
        return cls(s, stats)

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """Observations as VecNormalize's ``normalize_obs`` returns them (float32)."""
        if not self.norm_obs:
            return np.asarray(obs)
        s, eps, clip = self.stats, self.settings["epsilon"], self.settings["clip_obs"]
        z = (obs - s["obs_mean"]) / np.sqrt(s["obs_var"] + eps)
        return np.clip(z, -clip, clip).astype(np.float32)

    def wrap(self, venv: VecEnv) -> VecNormalize:
        """A fresh VecNormalize (training on) around ``venv``, with these statistics."""
        norm = FastVecNormalize(venv, **self.settings)
        for k, r in self._running(norm).items():
            r.mean = self.stats[f"{k}_mean"].copy()
            r.var = self.stats[f"{k}_var"].copy()
            r.count = float(self.stats[f"{k}_count"])
        return norm


# ------------------------------------------------------------------------- writing


def save_model(
    folder: str | Path, model: Any, meta: dict[str, Any], num_timesteps: int | None = None
) -> Path:
    """Write ``policy.pt``, ``normalization.npz`` (if any) and ``model_meta.json`` into ``folder``.

    Parameters
    ----------
    folder : path
        Created if needed.
    model : PPO
        An SB3 PPO as :func:`hppo.rl.ppo.build_ppo` builds it.
    meta : dict
        What it was trained on; resuming needs its ``ppo`` (``PPOSettings.as_dict``),
        ``gamma`` and ``seed`` (``hppo train`` writes them).
    num_timesteps : int, optional
        Default: the model's.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    policy = model.policy
    with _replacing(folder / MODEL_FILE) as tmp:
        torch.save({"policy": policy.state_dict(), "optimizer": policy.optimizer.state_dict()},
                   tmp)  # fmt: skip
    vn = model.get_vec_normalize_env()
    norm = None if vn is None else Normalization.of(vn)
    if norm is not None:
        with _replacing(folder / NORM_FILE) as tmp:
            norm.save(tmp)
    steps = int(model.num_timesteps if num_timesteps is None else num_timesteps)
    meta = {
        **meta, "format": FORMAT, "format_version": FORMAT_VERSION,
        "policy": describe_policy(policy),
        "normalization": None if norm is None else norm.settings,
        "num_timesteps": steps, "n_updates": int(model._n_updates), "n_envs": int(model.n_envs),
    }  # fmt: skip
    with _replacing(folder / META_FILE) as tmp:  # last: a folder with it is complete
        tmp.write_text(json.dumps(meta, indent=2, default=str))
    return folder


@contextlib.contextmanager
def _replacing(path: Path) -> Iterator[Path]:
    """A temporary file beside ``path`` that replaces it once written (never half a file)."""
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    try:
        yield tmp
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


# ------------------------------------------------------------------------- reading


@dataclasses.dataclass
class SavedModel:
    """A model folder's contents, read without unpickling anything (:func:`read_model`)."""

    folder: Path
    meta: dict[str, Any]
    #: rebuilt from the meta's ``policy``, with the weights of ``policy.pt``
    policy: ActorCriticPolicy
    #: the optimizer's state dict from ``policy.pt``
    optimizer_state: dict[str, Any]
    normalization: Normalization | None

    def load_into(self, policy: ActorCriticPolicy) -> None:
        """Give ``policy`` (of the same architecture) these weights and the optimizer's state."""
        try:
            policy.load_state_dict(self.policy.state_dict(), strict=True)
            policy.optimizer.load_state_dict(self.optimizer_state)
        except (RuntimeError, ValueError, KeyError) as e:
            raise ModelFileError(
                f"{self.folder / MODEL_FILE} does not fit the PPO its {META_FILE} settings build "
                f"({_reason(e)}); {_DAMAGED}"
            ) from None


def refuse_legacy(folder: Path) -> None:
    """Raise the ModelFileError that says ``folder`` holds pickles and how to load it anyway."""
    raise ModelFileError(
        f"{folder} holds a pickled model (Stable-Baselines3 {LEGACY_MODEL_FILE} / "
        f"{LEGACY_NORM_FILE}), which runs code stored in it when loaded; load it only if you "
        "trust its source, with trust_model=true"
    )


def _checked_meta(folder: Path) -> dict[str, Any]:
    meta, m = read_meta(folder), folder / META_FILE
    if not meta:
        raise ModelFileError(f"{m} is missing (it describes the policy in {MODEL_FILE}); copy "
                             "the whole model folder")  # fmt: skip
    if meta.get("format") != FORMAT or meta.get("format_version") != FORMAT_VERSION:
        raise ModelFileError(
            f"{m} is format {meta.get('format')!r} version {meta.get('format_version')!r}; this "
            f"hppo reads {FORMAT!r} version {FORMAT_VERSION}: load it with the hppo that wrote it"
        )
    return meta


#: what torch's weights-only unpickler raises for bytes that are no pickle it accepts
_UNPICKLER_ERRORS = (AttributeError, EOFError, IndexError, KeyError, TypeError, ValueError,
                     struct.error)  # fmt: skip


def _state_dicts(f: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``policy.pt``'s two state dicts, through ``torch.load(weights_only=True)``."""
    if not zipfile.is_zipfile(f):  # torch.save writes a zip archive (torch >= 1.6)
        raise ModelFileError(f"{f} is not a torch.save archive; {_DAMAGED}")
    try:
        with f.open("rb") as fh:  # ours to close, also when torch.load fails
            payload = torch.load(fh, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as e:
        raise ModelFileError(
            f"{f} holds more than tensors and numbers ({_reason(e)}), which hppo never "
            "unpickles: it was not written by hppo or is damaged; do not load it, train again"
        ) from None
    except (RuntimeError, OSError, *_UNPICKLER_ERRORS) as e:
        raise ModelFileError(f"{f} cannot be read ({_reason(e)}); {_DAMAGED}") from None
    if not (isinstance(payload, dict) and isinstance(payload.get("policy"), dict)
            and isinstance(payload.get("optimizer"), dict)):  # fmt: skip
        raise ModelFileError(f"{f} lacks the 'policy' and 'optimizer' state dicts; {_DAMAGED}")
    return payload["policy"], payload["optimizer"]


def read_model(folder: str | Path) -> SavedModel:
    """Read a model folder in this format, safely; ModelFileError on any problem.

    A folder without ``policy.pt`` is refused (:func:`refuse_legacy` if it holds
    the legacy files).
    """
    folder = model_folder(folder)
    f, m = folder / MODEL_FILE, folder / META_FILE
    if not f.is_file():
        refuse_legacy(folder)
    meta = _checked_meta(folder)
    weights, optimizer = _state_dicts(f)
    try:
        policy = build_policy(meta["policy"])
        norm_settings = meta["normalization"]
    except (KeyError, TypeError, ValueError) as e:
        raise ModelFileError(f"{m}: cannot rebuild the policy ({_reason(e)}); {_DAMAGED}") from None
    try:
        policy.load_state_dict(weights, strict=True)
    except (RuntimeError, TypeError) as e:
        raise ModelFileError(
            f"{f} does not fit the policy {META_FILE} describes ({_reason(e)}); the two files "
            "come from different models: copy the whole model folder"
        ) from None
    policy.set_training_mode(False)
    norm = None
    if norm_settings is not None:
        shape = tuple(policy.observation_space.shape or ())
        norm = Normalization.load(folder / NORM_FILE, norm_settings, shape)
    return SavedModel(folder, meta, policy, optimizer, norm)


def _legacy(folder: Path, trust_model: bool) -> bool:
    """Whether ``folder`` is a legacy (pickled) model to load; refuses it without trust."""
    if (folder / MODEL_FILE).is_file():
        return False
    if not trust_model:
        refuse_legacy(folder)
    return True


#: what PPO.load and pickle.load raise for a damaged legacy file
_LEGACY_ERRORS = (pickle.UnpicklingError, EOFError, ValueError, KeyError, AttributeError,
                  ImportError, zipfile.BadZipFile, RuntimeError)  # fmt: skip


def _legacy_error(folder: Path, e: BaseException) -> ModelFileError:
    return ModelFileError(f"{folder}: its legacy model cannot be loaded ({_reason(e)}); {_DAMAGED}")


def load_policy(
    folder: str | Path, *, trust_model: bool = False
) -> tuple[Any, Any, dict[str, Any]]:
    """The policy of a model folder for prediction: ``(policy, obs_norm, meta)``.

    ``policy`` has SB3's ``predict(obs, deterministic=...)`` and ``action_space``;
    ``obs_norm`` has ``normalize_obs`` (None: no VecNormalize).  A legacy folder
    (``trust_model=True`` only) gives the ``PPO.load``-ed PPO and the unpickled
    VecNormalize.
    """
    folder = model_folder(folder)
    if not _legacy(folder, trust_model):
        saved = read_model(folder)
        return saved.policy, saved.normalization, saved.meta
    try:
        model = PPO.load(folder / LEGACY_MODEL_FILE, device="cpu")
        norm = None
        if (folder / LEGACY_NORM_FILE).is_file():
            with (folder / LEGACY_NORM_FILE).open("rb") as fh:
                norm = pickle.load(fh)  # VecNormalize without its venv
    except _LEGACY_ERRORS as e:
        raise _legacy_error(folder, e) from None
    return model, norm, read_meta(folder)


def load_for_training(
    folder: str | Path,
    venv: VecEnv,
    *,
    device: str = "cpu",
    tensorboard_log: str | Path | None = None,
    trust_model: bool = False,
) -> PPO:
    """A PPO on ``venv`` that continues the model of ``folder``.

    Built the normal way (:func:`hppo.rl.ppo.build_ppo` with the saved PPO
    settings, gamma and seed, on ``venv`` inside a fresh VecNormalize with the
    saved statistics), then given the saved policy weights, optimizer state,
    ``num_timesteps`` and ``_n_updates``.  A legacy folder (``trust_model=True``
    only) is read by ``VecNormalize.load`` and ``HppoPPO.load``, as before.

    Parameters
    ----------
    folder : path
        A model folder or a file in it.
    venv : VecEnv
        The un-normalised training env (VecMonitor'ed).
    device, tensorboard_log
        For the new PPO.
    trust_model : bool
        Load a legacy (pickled) folder.
    """
    folder = model_folder(folder)
    if _legacy(folder, trust_model):
        norm = folder / LEGACY_NORM_FILE
        try:
            env = VecNormalize.load(str(norm), venv) if norm.is_file() else venv
            return HppoPPO.load(folder / LEGACY_MODEL_FILE, env=env, device=device,
                                tensorboard_log=tensorboard_log)  # fmt: skip
        except _LEGACY_ERRORS as e:
            raise _legacy_error(folder, e) from None
    saved = read_model(folder)
    meta, m = saved.meta, folder / META_FILE
    try:
        ppo = dict(meta["ppo"])
        settings = PPOSettings.from_preset(ppo.pop("preset"), **{**ppo, "device": device})
        gamma = meta.get("gamma", settings.gamma)  # the resolved discount it trained with
        if gamma is None:
            raise KeyError("gamma")
        settings = dataclasses.replace(settings, gamma=float(gamma))
        seed = None if meta.get("seed") is None else int(meta["seed"])
        steps, updates = int(meta["num_timesteps"]), int(meta["n_updates"])
    except (KeyError, TypeError, ValueError) as e:
        raise ModelFileError(f"{m}: no PPO settings to resume with ({_reason(e)}); resume "
                             "needs a folder written by `hppo train`") from None  # fmt: skip
    for what in ("observation", "action"):
        mine, env_space = getattr(saved.policy, f"{what}_space"), getattr(venv, f"{what}_space")
        if mine != env_space:
            raise ModelFileError(f"{m}: the model's {what} space {mine} is not the env's "
                                 f"{env_space}; resume on the plant and task it was trained "
                                 "on")  # fmt: skip
    env = venv if saved.normalization is None else saved.normalization.wrap(venv)
    try:
        model = build_ppo(env, settings, seed=seed, tensorboard_log=tensorboard_log)
    except ValueError as e:
        raise ModelFileError(f"{m}: its PPO settings do not fit this env ({e})") from None
    saved.load_into(model.policy)
    model.num_timesteps, model._n_updates = steps, updates
    return model
