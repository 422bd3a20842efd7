"""VecNormalize's state as a model folder keeps it: settings and running statistics.

:class:`Normalization` holds VecNormalize's settings (:data:`NORM_SETTINGS`, in
``model_meta.json`` under ``normalization``) and its running statistics
(:data:`NORM_ARRAYS`, in ``normalization.npz``, read with ``np.load(allow_pickle=False)``
and checked for their dtype and shape).  It normalises observations as VecNormalize
does, for prediction without an env, and wraps an env in a fresh VecNormalize with
these statistics, for training on.
"""

from __future__ import annotations

import dataclasses
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

from hppo.rl.model_format import DAMAGED, META_FILE, ModelFileError, short_reason
from hppo.rl.normalize import FastVecNormalize

#: VecNormalize's settings, kept in ``model_meta.json`` under ``normalization``
NORM_SETTINGS: tuple[str, ...] = ("norm_obs", "norm_reward", "clip_obs", "clip_reward",
                                  "epsilon", "gamma")  # fmt: skip
#: its running statistics in ``normalization.npz`` (``obs_*`` only with ``norm_obs``)
NORM_ARRAYS: tuple[str, ...] = ("obs_mean", "obs_var", "obs_count", "ret_mean", "ret_var",
                                "ret_count")  # fmt: skip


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
        """Whether the observations are normalised (VecNormalize's ``norm_obs``)."""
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
        """Write the statistics to ``path`` as ``.npz``, without pickles (settings: in the meta)."""
        np.savez(path, allow_pickle=False, **self.stats)

    @classmethod
    def load(cls, path: Path, settings: Any, obs_shape: tuple[int, ...]) -> Normalization:
        """The statistics in ``path`` with the meta's ``settings``, checked for ``obs_shape``."""
        try:
            s = cls._settings(settings)
        except (TypeError, KeyError, ValueError) as e:
            raise ModelFileError(f"{path.parent / META_FILE}: bad normalization settings "
                                 f"({short_reason(e)}); {DAMAGED}") from None  # fmt: skip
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
                f"{path} cannot be read safely ({short_reason(e)}); only numeric arrays are read, "
                f"never pickled objects: {DAMAGED}"
            ) from None
        for k, shape in want.items():
            a = stats[k]
            if a.dtype.kind != "f" or a.shape != shape:
                raise ModelFileError(f"{path}: {k} is {a.dtype} {a.shape}, expected float "
                                     f"{shape}; {DAMAGED}")  # fmt: skip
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
