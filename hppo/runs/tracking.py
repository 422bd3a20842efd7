"""Tracking a run beyond its folder: ``logger=tensorboard`` (the default) | ``logger=mlflow``.

``hppo train``, ``hppo evaluate`` and ``hppo compare`` each run inside
:func:`tracked`, which hands them a :class:`Tracker`:

- ``logger=tensorboard``: :class:`Tracker` itself, which does nothing. The run
  folder is the record (``hppo train`` writes TensorBoard's files into
  ``tensorboard/`` whatever the logger).
- ``logger=mlflow`` (``pip install 'hppo[mlflow]'``): :class:`MLflowTracker`,
  one MLflow run per hppo run, in the experiment ``logger.experiment_name``
  (null: ``hppo-<command>``), named ``logger.run_name`` (null: the run
  folder's name), at ``logger.tracking_uri`` (null: the local file store
  :data:`DEFAULT_STORE` under the working directory, ``file:<cwd>/outputs/mlruns``;
  any MLflow tracking URI works: ``sqlite:///...``, ``http://...``). It logs

  - params: the resolved config, flattened to dot keys (``plant.name``),
    each value as text (JSON for numbers, lists, null), cut to MLflow's length
    limit (``mlflow.utils.validation.MAX_PARAM_VAL_LENGTH``);
  - metrics: during training every ``train/*`` and ``eval/*`` scalar SB3's
    logger writes, at its step (:meth:`Tracker.attach` adds an output format
    to the model's SB3 logger when training starts); at the end the numbers
    of the command's result (``hppo evaluate``: ``success_rate``,
    ``success_ci_low/high``, each metric's mean; ``hppo compare``:
    ``success_rate/<plant>/<controller>/<scenario>``;
    ``hppo train``: ``episodes``, ``last_eval/eval/...``, ``best_eval/eval/...``);
  - artifacts: the run folder's files (``learning_curve.csv``, the model
    folders, reports, plots, ``.hydra/``; not ``tensorboard/``, whose values are
    the metrics) and any further folders a command names (``hppo compare``:
    the models it trained or reused, ``models/<plant>/<folder>``).

The run's own files are written first; the tracker only reads them. A
tracking backend that fails (a bad URI, a full disk, a server that is down)
costs one warning line on stderr and no more tracking for that run: the run
goes on and its folder is complete.  MLflow is imported only for
``logger=mlflow``; without it installed, :func:`check_logger` names the
install command (the CLI calls it before anything runs).
"""

from __future__ import annotations

import contextlib
import json
import math
import numbers
import os
import re
import sys
import time
import warnings
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any, TypeVar
from urllib.parse import urlparse

from omegaconf import DictConfig

R = TypeVar("R")

#: the options of the ``logger`` config group
LOGGERS = ("tensorboard", "mlflow")
INSTALL = "pip install 'hppo[mlflow]'"
#: the local store when ``logger.tracking_uri`` is null, under the working directory
DEFAULT_STORE = Path("outputs") / "mlruns"
#: run-folder entries not copied as artifacts (TensorBoard's event files: the metrics)
NOT_ARTIFACTS = ("tensorboard",)
#: the SB3 logger keys forwarded as metrics during training
TRACKED_PREFIXES = ("train/", "eval/")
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


def default_store() -> str:
    """``file:<cwd>/outputs/mlruns``: the local file store of ``logger.tracking_uri=null``."""
    return (Path.cwd() / DEFAULT_STORE).as_uri()


def default_run_name(run_dir: Path) -> str:
    """The run folder's name; a sweep job's (``.../<sweep>/3``) is ``<sweep>/3``."""
    run_dir = Path(run_dir)
    if run_dir.name.isdigit() and run_dir.parent.name:
        return f"{run_dir.parent.name}/{run_dir.name}"
    return run_dir.name


def flatten_params(node: Mapping[str, Any], limit: int, prefix: str = "") -> dict[str, str]:
    """A nested config as MLflow params: dot keys, text values, cut to ``limit`` characters.

    >>> flatten_params({"plant": {"name": "cartpole", "dt": None}, "seeds": [1, 2]}, 6000)
    {'plant.name': 'cartpole', 'plant.dt': 'null', 'seeds': '[1, 2]'}
    """
    out: dict[str, str] = {}
    for k, v in node.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            out.update(flatten_params(v, limit, f"{key}."))
            continue
        text = v if isinstance(v, str) else json.dumps(v, default=str)
        if len(text) > limit:
            text = text[: limit - 3] + "..."
        out[key] = text
    return out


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


def _metric_key(key: str) -> str:
    """A key MLflow accepts (letters, digits, ``_ - . / :`` and spaces)."""
    return re.sub(r"[^\w\-. /:]", "_", key)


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


class MLflowTracker(Tracker):
    """One MLflow run, in ``experiment_name`` at ``tracking_uri``, through ``MlflowClient``.

    Parameters
    ----------
    command : str
        ``train``, ``evaluate`` or ``compare``: the default experiment is ``hppo-<command>``.
    run_dir : path
        The hppo run folder (the default run name, a tag).
    tracking_uri : str, optional
        Any MLflow tracking URI; None: :func:`default_store`.  A file store
        (``file:`` or a path) is allowed for this process
        (``MLFLOW_ALLOW_FILE_STORE=true`` unless already set): MLflow keeps it
        in maintenance mode and otherwise refuses it.
    experiment_name, run_name : str, optional
        None: ``hppo-<command>`` and :func:`default_run_name`.
    """

    def __init__(self, command: str, run_dir: Path, tracking_uri: str | None = None,
                 experiment_name: str | None = None,
                 run_name: str | None = None) -> None:  # fmt: skip
        super().__init__(run_dir)
        self.command = command
        self.uri = default_store() if tracking_uri is None else str(tracking_uri)
        self.experiment_name = experiment_name or f"hppo-{command}"
        self.run_name = run_name or default_run_name(self.run_dir)
        self.failed = False
        self.run_id: str | None = None
        self._client: Any = None
        self._output: Any = None  # the SB3 logger output format of :meth:`attach`
        self._call(self._create)

    def _create(self) -> None:
        if urlparse(self.uri).scheme in ("", "file"):  # a local file store
            os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")
        from mlflow.tracking import MlflowClient

        import hppo
        from hppo.runs.folders import command_line

        self._client = client = MlflowClient(tracking_uri=self.uri)
        found = client.get_experiment_by_name(self.experiment_name)
        exp = client.create_experiment(self.experiment_name) if found is None else (
            found.experiment_id)  # fmt: skip
        tags = {"hppo.command": self.command, "hppo.run_dir": str(self.run_dir.resolve()),
                "hppo.command_line": command_line(), "hppo.version": hppo.__version__}  # fmt: skip
        self.run_id = client.create_run(exp, run_name=self.run_name, tags=tags).info.run_id

    def _call(self, fn: Any, *args: Any) -> None:
        """Run one tracking call; the first failure prints one line and stops tracking."""
        if self.failed:
            return
        try:
            with warnings.catch_warnings():  # MLflow's own deprecation notices
                warnings.simplefilter("ignore", DeprecationWarning)
                warnings.simplefilter("ignore", FutureWarning)
                fn(*args)
        except Exception as e:
            self.failed = True
            why = " ".join(f"{type(e).__name__}: {e}".split())[:300]
            print(f"hppo {self.command}: warning: MLflow tracking at {self.uri} failed, "
                  f"the rest of this run is not tracked ({why}); the run's files are in "
                  f"{self.run_dir}", file=sys.stderr)  # fmt: skip

    def start(self, cfg: DictConfig | Mapping[str, Any]) -> None:
        """Record the resolved config as params (the ``hydra`` node left out).

        Each value is cut to MLflow's length limit; a config that does not resolve costs
        one warning line.
        """
        try:
            from mlflow.utils.validation import MAX_PARAM_VAL_LENGTH

            from hppo.config.plain import as_dict

            ours = {k: v for k, v in as_dict(cfg).items() if k != "hydra"}
            self.log_params(flatten_params(ours, MAX_PARAM_VAL_LENGTH))
        except Exception as e:  # a config that does not resolve: the command says so
            print(f"hppo {self.command}: warning: config not tracked "
                  f"({type(e).__name__}: {e})", file=sys.stderr)  # fmt: skip

    def log_params(self, params: Mapping[str, str]) -> None:
        """Log ``params`` by ``MlflowClient.log_batch`` (it splits them within MLflow's limits)."""
        from mlflow.entities import Param

        items = [Param(k, v) for k, v in params.items()]
        # MlflowClient.log_batch splits a long list into batches within MLflow's limits
        self._call(lambda: self._client.log_batch(self.run_id, params=items))

    def log_metrics(self, metrics: Mapping[str, float], step: int) -> None:
        """Log ``metrics`` at ``step``, the keys made MLflow-safe; nothing once tracking failed."""
        if not metrics or self.failed:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [Metric(_metric_key(k), float(v), now, int(step)) for k, v in metrics.items()]
        self._call(lambda: self._client.log_batch(self.run_id, metrics=items))

    def log_artifacts(self, folder: Path, artifact_path: str | None = None) -> None:
        """Copy ``folder``'s files and folders, but :data:`NOT_ARTIFACTS`, to ``artifact_path``."""
        folder = Path(folder)
        if not folder.is_dir():
            return

        def copy() -> None:
            for entry in sorted(folder.iterdir()):
                if entry.name in NOT_ARTIFACTS:
                    continue
                if entry.is_dir():
                    sub = entry.name if artifact_path is None else f"{artifact_path}/{entry.name}"
                    self._client.log_artifacts(self.run_id, str(entry), sub)
                else:
                    self._client.log_artifact(self.run_id, str(entry), artifact_path)

        self._call(copy)

    def attach(self, logger: Any) -> None:
        """Add an output format to the SB3 logger (once), so this run gets every value.

        Every value TensorBoard gets (``EpisodeLogger``, ``EvalCallback``, PPO's losses)
        reaches this run too.
        """
        if self._output is None:
            self._output = _sb3_output(self)
        if not any(f is self._output for f in logger.output_formats):
            logger.output_formats.append(self._output)

    def close(self, status: str) -> None:
        """End the MLflow run with ``status`` (``FAILED`` if a call failed); never raises."""
        if self.run_id is None:  # never started (that failure was reported)
            return
        if not self.failed:
            self._call(lambda: self._client.set_terminated(self.run_id, status))
            return
        try:  # a later call failed: end the run as FAILED if the backend still answers
            self._client.set_terminated(self.run_id, "FAILED")
        except Exception:  # reported already
            pass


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


def _sb3_output(tracker: Tracker) -> Any:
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
