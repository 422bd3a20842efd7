"""Sweeps as a user runs them: Hydra multiruns through the ``hppo`` CLI, then ``hppo report``.

Each job is tiny (balance for 1 s, 2 episodes, no plots) so the launchers'
own overhead is what the time goes on: the basic launcher runs in-process,
joblib and submitit_local start fresh Python processes per job.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pandas as pd
import pytest
import yaml
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import OmegaConf

from hppo.config.commands import register_configs
from hppo.config.search import check_search, command_config
from hppo.config.search_schemas import SearchConfig

CONF = Path(__file__).resolve().parents[2] / "conf"
TINY = ["controller=lqr", "task=balance", "episodes=2", "task.duration=1", "plots=false"]


def hppo(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run(
        [sys.executable, "-m", "hppo.cli.main", *args],
        cwd=cwd, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip


def the_sweep(cwd: Path, command: str = "evaluate") -> Path:
    (sweep,) = (cwd / "outputs" / "multirun" / command).iterdir()
    return sweep


@pytest.mark.parametrize(
    "launcher",
    ["basic", pytest.param("joblib", marks=pytest.mark.slow),
     pytest.param("submitit_local", marks=pytest.mark.slow)],
)  # fmt: skip
def test_failed_job_keeps_the_others_and_report_lists_it(tmp_path: Path, launcher: str) -> None:
    extra = [] if launcher == "basic" else [f"hydra/launcher={launcher}"]
    # a job that fails as it runs (a bad value the first checks can see, e.g.
    # plant.pole_mass=-1, refuses the whole sweep before any job: tests/cli/test_cli.py)
    r = hppo("evaluate", "-m", *extra, "controller=lqr,ppo", "model=nowhere", *TINY[1:],
             cwd=tmp_path)  # fmt: skip
    assert r.returncode != 0  # Hydra reports the failed job ...
    sweep = the_sweep(tmp_path)
    ok, bad = sweep / "0", sweep / "1"
    # ... and the other job's results survive in their own folder
    episodes = pd.read_csv(ok / "episodes.csv")
    assert len(episodes) == 2
    assert (ok / "summary.md").is_file()
    assert not (bad / "episodes.csv").exists()
    assert "no trained model at 'nowhere'" in (bad / "error.txt").read_text()

    r = hppo("report", str(sweep), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "warning: 1 of 2 jobs failed" in r.stderr
    assert "job 1: failed: controller ppo: no trained model at 'nowhere'" in r.stderr
    report = sweep / "report"
    table = pd.read_csv(report / "episodes.csv")
    assert len(table) == 2 and set(table["job"]) == {0}
    assert set(table["controller"]) == {"lqr"}
    jobs = pd.read_csv(report / "jobs.csv").set_index("job")
    assert jobs.loc[0, "status"] == "ok" and jobs.loc[1, "status"] == "failed"
    md = (report / "report.md").read_text()
    assert "## Failed or missing jobs" in md and "controller=ppo" in md


@pytest.mark.slow
def test_two_plant_sweep_reports_one_row_per_job_and_episode(tmp_path: Path) -> None:
    r = hppo("evaluate", "-m", "plant=cartpole,acrobot", *TINY, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    sweep = the_sweep(tmp_path)
    out = tmp_path / "rep"
    r = hppo("report", str(sweep), "--out", str(out), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr
    table = pd.read_csv(out / "episodes.csv")
    assert len(table) == 2 * 2
    assert sorted(table["plant"].unique()) == ["acrobot", "cartpole"]
    summary = pd.read_csv(out / "summary.csv")
    rate = summary[summary["metric"] == "success_rate"]
    assert sorted(rate["plant"]) == ["acrobot", "cartpole"] and set(rate["n"]) == {2}
    assert (out / "success_rate_vs_plant.png").is_file()
    assert "| plant |" in (out / "report.md").read_text()


@pytest.mark.slow
def test_ablation_experiment_sweeps_its_params(tmp_path: Path) -> None:
    r = hppo("evaluate", "-m", "experiment=ablate_boundary_layer", "episodes=2",
             "task.duration=1", "plots=false", "controller.phi=0.05,0.5",
             cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    sweep = the_sweep(tmp_path)
    assert sorted(p.name for p in sweep.iterdir() if p.name.isdigit()) == ["0", "1"]
    assert hppo("report", str(sweep), cwd=tmp_path).returncode == 0
    summary = pd.read_csv(sweep / "report" / "summary.csv")
    assert sorted(summary["controller.phi"].unique()) == [0.05, 0.5]
    assert (sweep / "report" / "tv_u_per_s_vs_controller.phi.png").is_file()


@pytest.mark.slow
def test_policy_width_ablation_keeps_the_critic_in_step(tmp_path: Path) -> None:
    """The escaped ``${ppo.pi_layers}`` of ablate_policy_width reaches each job intact."""
    # the command line replaces the preset's values of the same keys (smaller, one seed)
    r = hppo("train", "-m", "experiment=ablate_policy_width", "seed=0",
             "ppo.pi_layers=[8],[16,16]", "controller=ppo",
             "plant=cartpole", "task=balance", "disturbance=none", "total_steps=64",
             "ppo.rollout_batch=64", "ppo.batch_size=32", "experiment.n_envs=2", "eval_episodes=0",
             "checkpoint_every=0", "eval_every=0", "progress=false", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    sweep = the_sweep(tmp_path, "train")
    for job, width in (("0", [8]), ("1", [16, 16])):
        meta = yaml.safe_load((sweep / job / "model_meta.json").read_text())
        assert meta["ppo"]["pi_layers"] == width and meta["ppo"]["vf_layers"] == width
    r = hppo("report", str(sweep), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    report = sweep / "report"
    assert len(pd.read_csv(report / "train_jobs.csv")) == 2
    curves = pd.read_csv(report / "learning_curves.csv")
    assert set(curves["job"]) == {0, 1} and "ppo.pi_layers" in curves.columns
    assert (report / "learning_curve_return.png").is_file()


# ------------------------------------------------------------------ every config composes
@pytest.fixture(scope="module")
def hydra_conf() -> Iterator[None]:
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_module("hppo.conf", version_base="1.3"):
        yield
    GlobalHydra.instance().clear()


#: the command each preset is for
ABLATIONS = {
    "ablate_switch_threshold": "evaluate",
    "ablate_switch_rule": "evaluate",
    "ablate_boundary_layer": "evaluate",
    "ablate_balancer_phi": "evaluate",
    "ablate_shaping": "train",
    "ablate_policy_width": "train",
}
SEARCHES = {"smc_gains": "evaluate", "ppo_lr_width": "train", "ppo_alone": "train"}


def test_every_preset_is_listed() -> None:
    assert sorted(p.stem for p in (CONF / "experiment").glob("ablate_*.yaml")) == sorted(ABLATIONS)
    assert sorted(p.stem for p in (CONF / "hparams_search").glob("*.yaml")) == sorted(SEARCHES)


@pytest.mark.usefixtures("hydra_conf")
@pytest.mark.parametrize("name", sorted(ABLATIONS))
def test_ablation_composes(name: str) -> None:
    for command in ("evaluate", "train"):  # experiment files compose with either command
        cfg = compose(command, overrides=[f"experiment={name}"], return_hydra_config=True)
        assert cfg.experiment.name == name
        assert cfg.hydra.sweeper.params
    cfg = compose(ABLATIONS[name], overrides=[f"experiment={name}"], return_hydra_config=True)
    params = dict(cfg.hydra.sweeper.params)
    if name == "ablate_switch_threshold":
        assert cfg.controller.switch.kind == "verticality"
        assert params["controller.switch.threshold"] == "0.8,0.85,0.9,0.95,0.98"
    elif name == "ablate_shaping":
        assert cfg.controller.name == "hybrid" and params["shaping"] == "true,false"
    elif name == "ablate_policy_width":
        assert params["ppo.pi_layers"] == "[32,32],[64,64],[128,128]"
    for key in params:  # every swept key exists in the command's config
        node, _, leaf = key.rpartition(".")
        assert leaf in (OmegaConf.select(cfg, node) if node else cfg), key


@pytest.mark.usefixtures("hydra_conf")
@pytest.mark.parametrize("name", sorted(SEARCHES))
def test_hparams_search_composes(name: str) -> None:
    """Each preset is hppo tune's search of its command (``tests/cli/test_tune.py`` runs one)."""
    cfg = compose("tune", overrides=[f"hparams_search={name}"])
    search = cfg.hparams_search
    assert OmegaConf.get_type(search) is SearchConfig and search.command == SEARCHES[name]
    check_search(search)
    base = command_config(search)  # every searched key is a setting of the command's config
    assert base.objective.metric and set(search.params)
    if name == "ppo_alone":  # standalone PPO, scored success first, from RL-Zoo's settings
        assert search.direction == "maximize" and base.controller.name == "ppo"
        assert base.objective.metric.startswith("best_eval.") and base.objective.success_weight < 0
        assert len(search.enqueue) == 3 and base.ppo.vf_layers == base.ppo.pi_layers
    elif name == "ppo_lr_width":
        assert search.direction == "maximize"
        assert base.ppo.vf_layers == base.ppo.pi_layers  # the critic follows the actor
        trial = compose("train", [*search.overrides, "ppo.pi_layers=[8]"])
        assert trial.ppo.vf_layers == [8]
    else:
        assert search.direction == "minimize"
        assert base.controller.name == "smc" and base.task.name == "balance"


@pytest.mark.usefixtures("hydra_conf")
@pytest.mark.parametrize("launcher", ["joblib", "submitit_local", "submitit_slurm", "slurm"])
def test_launcher_presets_compose(launcher: str) -> None:
    cfg = compose("train", overrides=[f"hydra/launcher={launcher}"], return_hydra_config=True)
    assert cfg.hydra.launcher._target_.startswith("hydra_plugins.")
    if launcher == "slurm":
        assert cfg.hydra.launcher.cpus_per_task == 2
