"""The tracker interface: where a run is tracked besides its folder, and what it records.

:func:`hppo.runs.tracking.tracked` hands each command a :class:`Tracker`.  This class
itself is ``logger=tensorboard``'s, which does nothing (the run folder is the record); a
backend (:class:`hppo.runs.mlflow_tracker.MLflowTracker`) overrides the methods that
record.  Shared by every backend: :meth:`Tracker.finish` (the numbers of a command's
result, :func:`result_metrics`, and the run's files) and :func:`sb3_output` (the
``train/*`` and ``eval/*`` scalars SB3's logger writes during training).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from pathlib import Path
from typing import Any, TypeVar

from omegaconf import DictConfig

R = TypeVar("R")

#: run-folder entries not copied as artifacts (TensorBoard's event files: the metrics)
NOT_ARTIFACTS = ("tensorboard",)
#: the SB3 logger keys forwarded as metrics during training
TRACKED_PREFIXES = ("train/", "eval/")


def _number(v: Any) -> float | None:
    """``v`` as a finite float if it is a real number (not a bool), else None."""
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        return None
    x = float(v)
    return x if math.isfinite(x) else None


def result_metrics(result: Mapping[str, Any], prefix: str = "") -> dict[str, float]:
    """The finite numbers of a command's result, nested keys joined by ``/``.

    A pair under a key ending in ``_ci`` becomes ``<key>_low`` and ``<key>_high``;
    other lists, text and booleans are left out.

    >>> result_metrics({"success_rate": 0.5, "success_ci": (0.2, 0.8), "run": "x",
    ...                 "last_eval": {"eval/mean_return": 3}, "ok": True})
    {'success_rate': 0.5, 'success_ci_low': 0.2, 'success_ci_high': 0.8,
     'last_eval/eval/mean_return': 3.0}
    """
    out: dict[str, float] = {}
    for k, v in result.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping):
            out.update(result_metrics(v, f"{key}/"))
        elif isinstance(v, list | tuple):
            if str(k).endswith("_ci") and len(v) == 2:
                for side, x in zip(("low", "high"), v):
                    num = _number(x)
                    if num is not None:
                        out[f"{key}_{side}"] = num
        else:
            num = _number(v)
            if num is not None:
                out[key] = num
    return out


class Tracker:
    """Where a run is tracked besides its folder; this one (``logger=tensorboard``): nowhere.

    Every method is safe to call whatever happens: a tracker never stops a run.

    Parameters
    ----------
    run_dir : path
        The hppo run folder (:meth:`finish` logs its files).
    """

    #: how the run ended, as :meth:`finish` found it
    status = "FINISHED"

    def __init__(self, run_dir: Path) -> None:
        self.run_dir = Path(run_dir)

    def start(self, cfg: DictConfig | Mapping[str, Any]) -> None:
        """Record the run's config."""

    def log_params(self, params: Mapping[str, str]) -> None:
        """Record the run's settings."""

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        """Record scalar values at a step (training steps; 0 for evaluate and compare)."""

    def log_artifacts(self, folder: Path, artifact_path: str | None = None) -> None:
        """Copy a folder's files (but :data:`NOT_ARTIFACTS`) into the run's artifacts."""

    def attach(self, logger: Any) -> None:
        """Forward the ``train/*`` and ``eval/*`` scalars an SB3 logger writes, at their step."""

    def close(self, status: str) -> None:
        """End the run: ``FINISHED``, ``KILLED`` (interrupted) or ``FAILED``."""

    # ---------------------------------------------------------------- shared logic

    def finish(self, result: R, artifacts: Mapping[str, Path] | None = None) -> R:
        """Log the result's numbers and the run's files; returns ``result`` unchanged.

        The numbers are logged at the run's last training step (``num_timesteps``), else 0.
        """
        self.status = "FINISHED"
        if isinstance(result, Mapping):
            step = int(_number(result.get("num_timesteps")) or 0)
            self.log_metrics(result_metrics(result), step)
            if result.get("interrupted"):
                self.status = "KILLED"
        self.log_artifacts(self.run_dir)
        for path, folder in (artifacts or {}).items():
            self.log_artifacts(Path(folder), path)
        return result


def sb3_output(tracker: Tracker) -> Any:
    """An SB3 logger output format that logs the tracked scalars to ``tracker``.

    The ``train/*`` and ``eval/*`` scalars (:data:`TRACKED_PREFIXES`) it is given, at their
    step.
    """
    from stable_baselines3.common.logger import KVWriter

    class TrackerOutput(KVWriter):
        def __init__(self, tracker: Tracker) -> None:
            self.tracker = tracker

        def write(self, key_values: dict[str, Any], key_excluded: dict[str, Any],
                  step: int = 0) -> None:  # fmt: skip
            metrics = {}
            for k, v in key_values.items():
                excluded = key_excluded.get(k) or ()
                num = _number(v)
                if k.startswith(TRACKED_PREFIXES) and num is not None and "mlflow" not in excluded:
                    metrics[k] = num
            self.tracker.log_metrics(metrics, step)

        def close(self) -> None:
            pass

    return TrackerOutput(tracker)
