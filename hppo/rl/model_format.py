"""What a model folder holds, how to find one and read its meta, and the error for its files.

A model folder (a ``hppo train`` run folder, its ``best/``, a
``checkpoints/step_<N>/``) holds three files (a checkpoint a fourth, its training state):

``policy.pt`` (:data:`MODEL_FILE`)
    ``torch.save({"policy": <policy state_dict>, "optimizer": <Adam state_dict>})``:
    tensors, numbers and strings only.  Read with ``torch.load(weights_only=True)``,
    which refuses anything else (an object to rebuild, a function to call).
``normalization.npz`` (:data:`NORM_FILE`)
    VecNormalize's running statistics, numeric arrays
    (:data:`hppo.rl.vecnormalize_state.NORM_ARRAYS`), read with
    ``np.load(allow_pickle=False)``; absent when training used no VecNormalize.
``training_state.npz`` (checkpoints and a run's final model at a rollout boundary)
    What resumes training exactly (the envs' episodes, the random generators, ...):
    :mod:`hppo.rl.training_state`; numeric arrays and one JSON string, no pickles.
``model_meta.json`` (:data:`META_FILE`)
    What the model was trained on (``hppo.commands.train``: plant, task, action,
    PPO settings ``ppo``, ``seed``, the config ...) and what rebuilds it:
    ``format`` and ``format_version``; ``policy`` (its class, ``net_arch``,
    activation, optimizer and its settings, the observation and action spaces as
    plain JSON: :mod:`hppo.rl.policy_spec`); ``normalization`` (VecNormalize's
    settings, or null: :mod:`hppo.rl.vecnormalize_state`); ``num_timesteps``,
    ``n_updates`` (SB3's ``_n_updates``) and ``n_envs``.

:mod:`hppo.rl.model_io` writes and reads these files.  Folders written before this
format hold Stable-Baselines3's ``model.zip`` and a pickled ``vecnormalize.pkl``
(:data:`LEGACY_FILES`), which its readers refuse unless trusted (:func:`refuse_legacy`).
Every problem with a folder's files is a :class:`ModelFileError` (a ``ValueError``)
that names the file and what to do.

No torch, SB3 or NumPy here: a command can find a model folder and read its meta
before it imports them.
"""

from __future__ import annotations

import json
import pickle
import re
from pathlib import Path
from typing import Any

FORMAT = "hppo-model"
FORMAT_VERSION = 1
MODEL_FILE = "policy.pt"
NORM_FILE = "normalization.npz"
META_FILE = "model_meta.json"
LEGACY_MODEL_FILE = "model.zip"
LEGACY_NORM_FILE = "vecnormalize.pkl"
#: the pickled files of a folder written before this format
LEGACY_FILES: tuple[str, ...] = (LEGACY_MODEL_FILE, LEGACY_NORM_FILE)


class ModelFileError(ValueError):
    """A model folder's files are missing, damaged, unsafe to load or inconsistent."""


#: what to do about a damaged file (the end of many messages)
DAMAGED = "the folder is damaged or not written by hppo: copy it again, or train again"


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
        raise ModelFileError(f"{f} is not JSON ({short_reason(e)}); {DAMAGED}") from None
    if not isinstance(meta, dict):
        raise ModelFileError(f"{f} holds no JSON object; {DAMAGED}")
    return meta


def short_reason(e: BaseException) -> str:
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


def refuse_legacy(folder: Path) -> None:
    """Raise the ModelFileError that says ``folder`` holds pickles and how to load it anyway."""
    raise ModelFileError(
        f"{folder} holds a pickled model (Stable-Baselines3 {LEGACY_MODEL_FILE} / "
        f"{LEGACY_NORM_FILE}), which runs code stored in it when loaded; load it only if you "
        "trust its source, with trust_model=true"
    )


def checked_meta(folder: Path) -> dict[str, Any]:
    """``model_meta.json`` of ``folder``.

    ModelFileError if it is missing or of another format or version.
    """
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
