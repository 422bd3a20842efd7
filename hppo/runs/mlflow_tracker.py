"""``logger=mlflow`` (``pip install 'hppo[mlflow]'``): :class:`MLflowTracker`.

One MLflow run per hppo run, in the experiment ``logger.experiment_name`` (null:
``hppo-<command>``), named ``logger.run_name`` (null: the run folder's name,
:func:`default_run_name`), at ``logger.tracking_uri`` (null: the local file store
:data:`DEFAULT_STORE` under the working directory, ``file:<cwd>/outputs/mlruns``; any
MLflow tracking URI works: ``sqlite:///...``, ``http://...``).  It logs

- params: the resolved config, flattened to dot keys (``plant.name``),
  each value as text (JSON for numbers, lists, null), cut to MLflow's length
  limit (``mlflow.utils.validation.MAX_PARAM_VAL_LENGTH``);
- metrics: during training every ``train/*`` and ``eval/*`` scalar SB3's
  logger writes, at its step (:meth:`MLflowTracker.attach` adds an output format
  to the model's SB3 logger when training starts); at the end the numbers
  of the command's result (``hppo evaluate``: ``success_rate``,
  ``success_ci_low/high``, each metric's mean; ``hppo compare``:
  ``success_rate/<plant>/<controller>/<scenario>``;
  ``hppo train``: ``episodes``, ``last_eval/eval/...``, ``best_eval/eval/...``);
- artifacts: the run folder's files (``learning_curve.csv``, the model
  folders, reports, plots, ``.hydra/``; not ``tensorboard/``, whose values are
  the metrics) and any further folders a command names (``hppo compare``:
  the models it trained or reused, ``models/<plant>/<folder>``).

A call that fails (a bad URI, a full disk, a server that is down) costs one warning line
on stderr and no more tracking for that run.  MLflow is imported only by the methods
that call it.
"""

from __future__ import annotations

import json
import os
import re
import sys
import time
import warnings
from collections.abc import Mapping
from pathlib import Path
from typing import Any
from urllib.parse import urlparse

from omegaconf import DictConfig

from hppo.runs.tracker import NOT_ARTIFACTS, Tracker, sb3_output

#: the local store when ``logger.tracking_uri`` is null, under the working directory
DEFAULT_STORE = Path("outputs") / "mlruns"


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


def _metric_key(key: str) -> str:
    """A key MLflow accepts (letters, digits, ``_ - . / :`` and spaces)."""
    return re.sub(r"[^\w\-. /:]", "_", key)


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
            self._output = sb3_output(self)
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
