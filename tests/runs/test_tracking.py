"""``logger=mlflow``: runs tracked in a local MLflow file store, read back with MLflow's client.

The commands run as a user runs them (subprocesses in a scratch folder) or, for
the failure paths, in this process through :func:`hppo.cli.main.main`.
"""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hppo.runs import mlflow_tracker, tracking

#: the tests that read a store back need MLflow (scripts/setup.sh installs the extra)
needs_mlflow = pytest.mark.skipif(
    importlib.util.find_spec("mlflow") is None, reason="pip install 'hppo[mlflow]'"
)

#: a tiny training run: the cart-pole balance task, a few thousand steps, evaluated
TRAIN = ["plant=cartpole", "task=balance", "disturbance=none", "controller=ppo",
         "total_steps=2048", "experiment.n_envs=4", "eval_every=1024", "eval_episodes=2",
         "eval_scenarios=[]", "stop_metric=null", "stop_at=null", "checkpoint_every=1024",
         "progress=false"]  # fmt: skip


def _hppo(cwd: Path, *args: str) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "MLFLOW_ALLOW_FILE_STORE"}
    return subprocess.run([sys.executable, "-m", "hppo.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600, env=env)  # fmt: skip


def _client(uri: str) -> Any:
    os.environ.setdefault("MLFLOW_ALLOW_FILE_STORE", "true")  # MLflow's opt-in to a file store
    from mlflow.tracking import MlflowClient

    return MlflowClient(tracking_uri=uri)


def _only_run(client: Any, experiment: str) -> Any:
    exp = client.get_experiment_by_name(experiment)
    assert exp is not None, f"no experiment {experiment!r}"
    (run,) = client.search_runs([exp.experiment_id])
    return run


def _artifacts(client: Any, run_id: str, path: str | None = None) -> set[str]:
    """Every artifact file of a run, by its path."""
    out: set[str] = set()
    for f in client.list_artifacts(run_id, path):
        out |= _artifacts(client, run_id, f.path) if f.is_dir else {f.path}
    return out


@pytest.mark.slow
@needs_mlflow
def test_train_is_tracked_params_metrics_with_steps_and_artifacts(tmp_path: Path) -> None:
    store = (tmp_path / "store").as_uri()
    r = _hppo(tmp_path, "train", *TRAIN, "logger=mlflow", f"logger.tracking_uri={store}",
              "hydra.run.dir=run")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert "warning" not in r.stderr
    run_dir = tmp_path / "run"
    assert (run_dir / "tensorboard").is_dir()  # TensorBoard is written as without MLflow
    client = _client(store)
    run = _only_run(client, "hppo-train")
    assert run.info.status == "FINISHED" and run.info.run_name == "run"
    assert run.data.tags["hppo.command"] == "train"
    params = run.data.params
    assert params["plant.name"] == "cartpole" and params["controller.name"] == "ppo"
    assert params["total_steps"] == "2048" and params["task.name"] == "balance"
    assert params["logger.name"] == "mlflow" and params["eval_scenarios"] == "[]"
    metrics = run.data.metrics
    assert {"train/ep_return_mean", "train/success_rate", "train/episodes", "train/loss",
            "eval/mean_return", "eval/success_rate", "episodes"} <= set(metrics)  # fmt: skip
    evals = client.get_metric_history(run.info.run_id, "eval/mean_return")
    assert [m.step for m in evals][:2] == [1024, 2048]  # every eval_every steps, at its step
    curve = client.get_metric_history(run.info.run_id, "train/ep_return_mean")
    assert curve and all(m.step > 0 for m in curve)
    files = _artifacts(client, run.info.run_id)
    assert {"learning_curve.csv", "policy.pt", "model_meta.json", "normalization.npz",
            "train_summary.json", "best/policy.pt", ".hydra/config.yaml",
            "checkpoints/step_0000002048/policy.pt"} <= files  # fmt: skip
    assert not any(f.startswith("tensorboard") for f in files)

    # resume=: the logger is how a run reports, so it may be given; the run continues its steps
    more = _hppo(tmp_path, "train", "resume=run", "total_steps=4096", "logger=mlflow",
                 f"logger.tracking_uri={store}", "hydra.run.dir=run2")  # fmt: skip
    assert more.returncode == 0, more.stderr[-3000:]
    exp = client.get_experiment_by_name("hppo-train")
    (resumed,) = client.search_runs([exp.experiment_id], "attributes.run_name = 'run2'")
    steps = [m.step for m in client.get_metric_history(resumed.info.run_id, "eval/mean_return")]
    assert steps and min(steps) > 2048


@pytest.mark.slow
@needs_mlflow
def test_evaluate_is_tracked_in_the_default_store_under_outputs(tmp_path: Path) -> None:
    r = _hppo(tmp_path, "evaluate", "episodes=2", "logger=mlflow", "logger.run_name=ev")
    assert r.returncode == 0, r.stderr[-3000:]
    assert (tmp_path / mlflow_tracker.DEFAULT_STORE).is_dir()  # outputs/mlruns, beside the runs
    client = _client((tmp_path / mlflow_tracker.DEFAULT_STORE).as_uri())
    run = _only_run(client, "hppo-evaluate")
    assert run.info.status == "FINISHED" and run.info.run_name == "ev"
    assert run.data.params["controller.name"] == "energy"
    m = run.data.metrics
    assert {"success_rate", "success_ci_low", "success_ci_high", "episodes",
            "rms_angle_error_deg"} <= set(m)  # fmt: skip
    assert m["episodes"] == 2 and 0 <= m["success_ci_low"] <= m["success_rate"]
    files = _artifacts(client, run.info.run_id)
    assert {"episodes.csv", "summary.csv", "summary.md", "angles.png", "command.txt"} <= files
    # the store is not a run: the next run beside it is written as usual
    again = _hppo(tmp_path, "evaluate", "episodes=2", "logger=mlflow", "logger.run_name=ev2")
    assert again.returncode == 0, again.stderr[-3000:]
    exp = client.get_experiment_by_name("hppo-evaluate")
    assert len(client.search_runs([exp.experiment_id])) == 2


def _main(*args: str) -> int:
    from hppo.cli.main import main

    return main(list(args))


def test_without_mlflow_logger_mlflow_fails_in_one_line_before_any_work(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setitem(sys.modules, "mlflow", None)  # `import mlflow` raises ImportError
    code = _main("evaluate", "episodes=2", "logger=mlflow", f"hydra.run.dir={tmp_path / 'run'}")
    err = capfd.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and err.startswith("hppo evaluate: error: logger=mlflow")
    assert "pip install 'hppo[mlflow]'" in err
    assert not (tmp_path / "run").exists()  # nothing ran, nothing was written
    from hppo.config.base import ConfigError

    with pytest.raises(ConfigError, match=r"pip install 'hppo\[mlflow\]'"):
        tracking.make_tracker("train", {"logger": {"name": "mlflow"}}, tmp_path)


@needs_mlflow
def test_a_failing_backend_costs_one_warning_and_no_run_files(
    tmp_path: Path, capfd: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "afile").write_text("not a folder")
    bad = (tmp_path / "afile" / "store").as_uri()  # the store cannot be made
    code = _main("evaluate", "episodes=2", "plots=false", "logger=mlflow",
                 f"logger.tracking_uri={bad}", f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    err = capfd.readouterr().err
    assert code == 0, err
    warnings = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "MLflow tracking at" in warnings[0], err
    assert "Traceback" not in err
    for name in ("episodes.csv", "summary.csv", "summary.md"):
        assert (tmp_path / "run" / name).is_file()


@needs_mlflow
def test_a_backend_failing_midway_ends_the_run_failed_and_keeps_the_files(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capfd: pytest.CaptureFixture[str]
) -> None:
    from mlflow.tracking import MlflowClient

    def broken(*args: Any, **kwargs: Any) -> None:
        raise OSError("disk full")

    monkeypatch.setattr(MlflowClient, "log_artifact", broken)
    store = (tmp_path / "store").as_uri()
    code = _main("evaluate", "episodes=2", "plots=false", "logger=mlflow",
                 f"logger.tracking_uri={store}", f"hydra.run.dir={tmp_path / 'run'}")  # fmt: skip
    err = capfd.readouterr().err
    assert code == 0, err
    assert sum("warning" in ln for ln in err.splitlines()) == 1 and "disk full" in err
    run = _only_run(_client(store), "hppo-evaluate")
    assert run.info.status == "FAILED" and "success_rate" in run.data.metrics
    assert (tmp_path / "run" / "episodes.csv").is_file()


@needs_mlflow
def test_params_are_dot_keys_cut_to_mlflows_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import mlflow.utils.validation as v

    monkeypatch.setenv("MLFLOW_ALLOW_FILE_STORE", "true")
    store = (tmp_path / "store").as_uri()
    tracker = mlflow_tracker.MLflowTracker("evaluate", tmp_path / "run", tracking_uri=store)
    tracker.start({"a": {"b": {"c": 1.5}, "d": []}, "e": "x" * 10_000})
    tracker.close("FINISHED")
    assert not tracker.failed
    params = _only_run(_client(store), "hppo-evaluate").data.params
    assert params["a.b.c"] == "1.5" and params["a.d"] == "[]"
    assert len(params["e"]) == v.MAX_PARAM_VAL_LENGTH and params["e"].endswith("...")


@pytest.mark.slow
@needs_mlflow
def test_compare_is_tracked_with_its_cells_and_models(tmp_path: Path) -> None:
    store = (tmp_path / "store").as_uri()
    r = _hppo(tmp_path, "compare", "plant=cartpole", "seeds=1", "episodes=2", "workers=1",
              "scenarios=[none]", "compare.cartpole.convergence.total_steps=256",
              "compare.cartpole.convergence.ppo_total_steps=256",
              "compare.cartpole.convergence.n_envs=4", "compare.cartpole.main.total_steps=256",
              "compare.cartpole.main.ppo_total_steps=256", "compare.cartpole.main.n_envs=4",
              "compare.cartpole.main.eval_every=0", "gif=false", "noise_episodes=0",
              "logger=mlflow", f"logger.tracking_uri={store}")  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    client = _client(store)
    run = _only_run(client, "hppo-compare")
    assert run.info.status == "FINISHED"
    assert run.data.params["compare.cartpole.main.total_steps"] == "256"
    cells = {k for k in run.data.metrics if k.startswith("success_rate/cartpole/")}
    assert {"success_rate/cartpole/lqr/none", "success_rate/cartpole/hybrid/none"} <= cells
    files = _artifacts(client, run.info.run_id)
    assert {"table1.csv", "report.md", "episodes.csv"} <= files
    models = {f.split("/")[2] for f in files if f.startswith("models/cartpole/")}
    assert len(models) == 4  # ppo and hybrid, main and convergence, seed 0
    assert any(f.endswith("/policy.pt") for f in files if f.startswith("models/"))
