"""Tracking a run beyond its folder: ``logger=tensorboard`` (the default) | ``logger=mlflow``.

``hppo train``, ``hppo evaluate`` and ``hppo compare`` each run inside
:func:`tracked`, which hands them a :class:`~hppo.runs.tracker.Tracker`:

- ``logger=tensorboard``: :class:`~hppo.runs.tracker.Tracker` itself, which does
  nothing. The run folder is the record (``hppo train`` writes TensorBoard's files into
  ``tensorboard/`` whatever the logger).
- ``logger=mlflow`` (``pip install 'hppo[mlflow]'``):
  :class:`~hppo.runs.mlflow_tracker.MLflowTracker`, one MLflow run per hppo run, which
  logs the resolved config as params, the training scalars and the result's numbers as
  metrics, and the run folder's files as artifacts (:mod:`hppo.runs.mlflow_tracker`
  says which, and where).

The run's own files are written first; the tracker only reads them. A
tracking backend that fails (a bad URI, a full disk, a server that is down)
costs one warning line on stderr and no more tracking for that run: the run
goes on and its folder is complete.  MLflow is imported only for
``logger=mlflow``; without it installed, :func:`check_logger` names the
install command (the CLI calls it before anything runs).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from hppo.runs.mlflow_tracker import MLflowTracker
from hppo.runs.tracker import Tracker

#: the options of the ``logger`` config group
LOGGERS = ("tensorboard", "mlflow")
INSTALL = "pip install 'hppo[mlflow]'"
#: top-level config keys that say how a run is launched and recorded, not what ran:
#: ids and cache keys hashed from a config leave them out
NOT_RUN_KEYS = ("hydra", "logger")


def logger_name(cfg: DictConfig | Mapping[str, Any]) -> str:
    """The config's ``logger.name`` (``tensorboard`` when it has none)."""
    node = cfg.get("logger")
    name = None if node is None else node.get("name")
    return "tensorboard" if name is None else str(name)


def check_logger(cfg: DictConfig | Mapping[str, Any]) -> str | None:
    """Why the config's logger cannot run here (one line), else None. Imports MLflow if chosen."""
    name = logger_name(cfg)
    if name not in LOGGERS:
        return f"logger.name={name!r} is not a logger; choose logger=tensorboard or logger=mlflow"
    if name == "mlflow":
        try:
            import mlflow  # noqa: F401
        except ImportError as e:
            return (
                f"logger=mlflow needs MLflow, which is not installed here ({e}): "
                f"{INSTALL}, or use logger=tensorboard"
            )
    return None


def make_tracker(command: str, cfg: DictConfig | Mapping[str, Any], run_dir: Path) -> Tracker:
    """The tracker of the config's ``logger`` (ConfigError if it cannot run here)."""
    problem = check_logger(cfg)
    if problem is not None:
        from hppo.config.base import ConfigError

        raise ConfigError(problem)
    if logger_name(cfg) != "mlflow":
        return Tracker(Path(run_dir))
    node = cfg["logger"]
    return MLflowTracker(command, Path(run_dir), tracking_uri=node.get("tracking_uri"),
                         experiment_name=node.get("experiment_name"),
                         run_name=node.get("run_name"))  # fmt: skip


@contextlib.contextmanager
def tracked(command: str, cfg: DictConfig | Mapping[str, Any],
            run_dir: Path) -> Iterator[Tracker]:  # fmt: skip
    """Run a command's work inside its tracker (see the module's docstring).

    Starts the tracked run with the config as params; the body calls
    :meth:`Tracker.finish` with its result.  The run ends ``FINISHED`` (or
    ``KILLED`` if the result says ``interrupted``), ``KILLED`` on Ctrl-C and
    ``FAILED`` on an error, which propagates as it would untracked.
    """
    tracker = make_tracker(command, cfg, run_dir)
    status = "FAILED"
    try:
        tracker.start(cfg)
        yield tracker
        status = tracker.status
    except KeyboardInterrupt:
        status = "KILLED"
        raise
    finally:
        tracker.close(status)
