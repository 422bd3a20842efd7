"""Saving a model folder (:mod:`hppo.rl.model_format`); loading one unpickles nothing.

One writer (:func:`save_model`), two readers over one reading of the files
(:func:`read_model`): :func:`load_policy` for prediction and :func:`load_for_training`
for ``hppo train resume=``.  The policy is rebuilt from the meta's ``policy``
(:func:`hppo.rl.policy_spec.build_policy`) and its weights loaded with
``load_state_dict(strict=True)``; ``policy.pt`` is read with
``torch.load(weights_only=True)`` and ``normalization.npz`` without pickles
(:class:`hppo.rl.vecnormalize_state.Normalization`).  Nothing in these files is
executed, so a model from anyone can be loaded.

Folders written before this format hold Stable-Baselines3's ``model.zip`` and a
pickled ``vecnormalize.pkl``.  Loading those (``PPO.load``, ``pickle.load``) runs
code stored in them, so both readers refuse them unless ``trust_model=True``.  Every
problem with a folder's files is a :class:`~hppo.rl.model_format.ModelFileError`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import logging
import os
import pickle
import shutil
import struct
import zipfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import torch
from stable_baselines3 import PPO
from stable_baselines3.common.policies import ActorCriticPolicy
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from hppo.rl.model_format import (
    DAMAGED,
    FORMAT,
    FORMAT_VERSION,
    LEGACY_MODEL_FILE,
    LEGACY_NORM_FILE,
    META_FILE,
    MODEL_FILE,
    NORM_FILE,
    ModelFileError,
    checked_meta,
    model_folder,
    read_meta,
    refuse_legacy,
    short_reason,
)
from hppo.rl.policy_spec import build_policy, describe_policy
from hppo.rl.ppo import HppoPPO, PPOSettings, build_ppo
from hppo.rl.training_state import (
    TRAINING_STATE_FILE,
    TrainingState,
    read_state,
    restore,
    write_state,
)
from hppo.rl.vecnormalize_state import Normalization

log = logging.getLogger(__name__)

# ------------------------------------------------------------------------- writing


def save_model(
    folder: str | Path, model: Any, meta: dict[str, Any], num_timesteps: int | None = None,
    training_state: TrainingState | None = None,
) -> Path:  # fmt: skip
    """Write ``policy.pt``, ``normalization.npz`` (if any) and ``model_meta.json`` into ``folder``.

    Each file is written aside, flushed to disk and renamed over the old one; the meta last.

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
    training_state : TrainingState, optional
        Written as ``training_state.npz`` (:mod:`hppo.rl.training_state`): what resumes the
        run exactly.  Taken at a rollout boundary, with the model as it is then.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    if training_state is not None:
        with _replacing(folder / TRAINING_STATE_FILE) as tmp:
            write_state(tmp, training_state)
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
    """A temporary file beside ``path`` that replaces it once written (never half a file).

    Flushed to disk (``fsync``) before the rename, so the rename never outlives the data.
    """
    tmp = path.with_name(f".{path.name}.tmp{path.suffix}")
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _fsync(path: Path) -> None:
    """Flush ``path`` (a file, or a folder's entries) to disk."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def save_model_aside(folder: str | Path, model: Any, meta: dict[str, Any],
                     training_state: TrainingState | None = None) -> Path:  # fmt: skip
    """:func:`save_model` into ``folder`` whole or not at all (checkpoints, ``best/``).

    Written into a temporary sibling (``.<name>.tmp``, never taken for a model), flushed to
    disk and renamed into place.  An earlier ``folder`` is first renamed aside
    (``.<name>.old``) and removed after: a kill leaves the old folder or the new one whole
    (between the two renames, for an instant, the two siblings whole and ``folder`` absent),
    never a folder of two models' files.
    """
    final = Path(folder)
    final.parent.mkdir(parents=True, exist_ok=True)
    tmp, old = final.with_name(f".{final.name}.tmp"), final.with_name(f".{final.name}.old")
    for left in (tmp, old):  # an earlier save's, killed
        if left.exists():
            shutil.rmtree(left)
    save_model(tmp, model, meta, training_state=training_state)
    _fsync(tmp)
    if final.exists():
        final.rename(old)
    tmp.rename(final)
    _fsync(final.parent)
    if old.exists():
        shutil.rmtree(old)
    return final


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
                f"({short_reason(e)}); {DAMAGED}"
            ) from None


#: what torch's weights-only unpickler raises for bytes that are no pickle it accepts
_UNPICKLER_ERRORS = (AttributeError, EOFError, IndexError, KeyError, TypeError, ValueError,
                     struct.error)  # fmt: skip


def _state_dicts(f: Path) -> tuple[dict[str, Any], dict[str, Any]]:
    """``policy.pt``'s two state dicts, through ``torch.load(weights_only=True)``."""
    if not zipfile.is_zipfile(f):  # torch.save writes a zip archive (torch >= 1.6)
        raise ModelFileError(f"{f} is not a torch.save archive; {DAMAGED}")
    try:
        with f.open("rb") as fh:  # ours to close, also when torch.load fails
            payload = torch.load(fh, weights_only=True, map_location="cpu")
    except pickle.UnpicklingError as e:
        raise ModelFileError(
            f"{f} holds more than tensors and numbers ({short_reason(e)}), which hppo never "
            "unpickles: it was not written by hppo or is damaged; do not load it, train again"
        ) from None
    except (RuntimeError, OSError, *_UNPICKLER_ERRORS) as e:
        raise ModelFileError(f"{f} cannot be read ({short_reason(e)}); {DAMAGED}") from None
    if not (isinstance(payload, dict) and isinstance(payload.get("policy"), dict)
            and isinstance(payload.get("optimizer"), dict)):  # fmt: skip
        raise ModelFileError(f"{f} lacks the 'policy' and 'optimizer' state dicts; {DAMAGED}")
    return payload["policy"], payload["optimizer"]


def read_model(folder: str | Path) -> SavedModel:
    """Read a model folder in this format, safely; ModelFileError on any problem.

    A folder without ``policy.pt`` is refused
    (:func:`~hppo.rl.model_format.refuse_legacy` if it holds the legacy files).
    """
    folder = model_folder(folder)
    f, m = folder / MODEL_FILE, folder / META_FILE
    if not f.is_file():
        refuse_legacy(folder)
    meta = checked_meta(folder)
    weights, optimizer = _state_dicts(f)
    try:
        policy = build_policy(meta["policy"])
        norm_settings = meta["normalization"]
    except (KeyError, TypeError, ValueError) as e:
        raise ModelFileError(
            f"{m}: cannot rebuild the policy ({short_reason(e)}); {DAMAGED}"
        ) from None
    try:
        policy.load_state_dict(weights, strict=True)
    except (RuntimeError, TypeError) as e:
        raise ModelFileError(
            f"{f} does not fit the policy {META_FILE} describes ({short_reason(e)}); the two files "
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
    return ModelFileError(
        f"{folder}: its legacy model cannot be loaded ({short_reason(e)}); {DAMAGED}"
    )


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
    ``num_timesteps`` and ``_n_updates``, and, from a checkpoint that has one, the training
    state (``training_state.npz``: the envs' episodes, the random generators, ...,
    :mod:`hppo.rl.training_state`), so training continues as it would have without the
    interruption.  A legacy folder (``trust_model=True`` only) is read by
    ``VecNormalize.load`` and ``HppoPPO.load``, as before.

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
        raise ModelFileError(f"{m}: no PPO settings to resume with ({short_reason(e)}); resume "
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
    state_file = folder / TRAINING_STATE_FILE
    saved_envs = meta.get("n_envs")
    if state_file.is_file() and saved_envs is not None and int(saved_envs) != venv.num_envs:
        # the envs' episodes are of another batch: the weights and statistics only
        log.warning("%s holds the state of %s envs, this env has %d: continuing from the "
                    "weights and statistics, not exactly", state_file, saved_envs,
                    venv.num_envs)  # fmt: skip
    elif state_file.is_file():  # a checkpoint at a rollout boundary: continue exactly
        state = read_state(state_file)
        if (state.num_timesteps, state.n_updates) != (steps, updates):
            raise ModelFileError(f"{state_file} is of {state.num_timesteps} steps, {m} of "
                                 f"{steps}: the folder mixes two saves; {DAMAGED}")  # fmt: skip
        restore(model, state, str(state_file))
    return model
