"""The command's first value checks (:mod:`hppo.cli.checks`): the task's message, found
before the task's heavy imports."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from hppo.cli import checks

#: one bad value per check of each command's prefix, and a few its prefix leaves to the task
CASES: list[list[str]] = [
    ["evaluate", "episodes=0"],
    ["evaluate", "experiment.trajectories=-1"],
    ["evaluate", "plant.pole_mass=-1"],
    ["evaluate", "task.duration=-1"],
    ["evaluate", "disturbance=impulse", "disturbance.duration=-1"],
    ["evaluate", "controller=smc", "controller.eta=-1"],
    ["evaluate", "controller=ppo"],
    ["evaluate", "controller=lqr"],  # a balancer from hanging: a silent 0 % otherwise
    ["evaluate", "controller=smc_paper", "task=swingup"],
    ["evaluate", "estimator.process_std=-1"],
    ["evaluate", "estimator.process_std=1e308"],
    ["evaluate", "estimator.disturbance_std=-1"],  # an OverflowError (internal), before
    ["evaluate", "episodes=1000000000000"],
    ["evaluate", "plant.pole_mass=-1", "episodes=0"],  # two errors: the task's first
    ["evaluate", "plant.pole_mass=-1", "controller=ppo", "model=nowhere"],
    ["train", "plant.link_mass_1=-1"],
    ["train", "task.duration=-1"],
    ["train", "disturbance.random_init.angle=-1"],
    ["train", "controller=lqr", "disturbance.random_init.angle=-1"],
    ["train", "action_repeat=0", "disturbance.random_init.angle=-1"],
    ["train", "task=balance"],  # the robust random start past the balance task's limit
    ["train", "ppo.learning_rate=-1"],
    ["train", "ppo.device=quantum"],
    ["train", "experiment.n_envs=0"],
    ["train", "eval_episodes=1000000000000"],
    ["train", "stop_metric=eval/success_rate", "stop_at=null"],
    ["train", "stop_metric=eval/sucess_rate"],
    ["train", "stop_confirm=-1"],
    ["train", "stop_at=1.5"],  # a success rate never reached: the whole budget, before
    ["train", "stop_metric=eval/mean_return", "stop_at=inf"],
    ["train", "plateau_evals=0"],
    ["train", "plateau_delta=-1", "plateau_evals=2"],
    ["train", "plateau_delta=nan"],  # no plateau rule: unread, and accepted, before
    ["train", "plateau_evals=2", "plateau_metric=eval/mean_retrun"],
    ["train", "shaping_bonus=nan"],
    ["train", "task.rate_cap=0"],
    ["train", "controller=ppo", "shaping_lookahead=inf"],  # PPO alone does not read it
    ["train", "ppo.learning_rate=1e308"],
    ["train", "ppo.vf_coef=1e308"],
    ["train", "max_seconds=0"],
    ["train", "total_steps=-1"],  # an untrained model, rc 0, before
    ["train", "total_steps=0"],
    ["train", "checkpoint_every=-1"],
    ["train", "eval_every=-5"],
    ["train", "plant.velocity_limit=[nan,1]"],
    ["train", "eval_scenarios=[nope]", "eval_episodes=0"],  # no evaluation: accepted, before
    ["train", "plant=pendubot", "disturbance.param_mismatch.model_draws=2"],
    ["train", "plant=pendubot", "disturbance.param_mismatch.model_parameters=[m3]"],
    ["train", "plant=cartpole", "disturbance.param_mismatch.model_draws=0.5"],  # a test it lacks
    ["compare", "seeds=0"],
    ["compare", "scenarios=[impulse]"],
    ["compare", "noise_scales=[1,nan]"],  # accepted before: the run went on
    ["compare", "gif_seconds=-1"],
    ["compare", "compare.cartpole.main.total_steps=-1"],  # after a training's bar, before
    ["linearize", "plant.dt=0"],
    ["linearize", "region_samples=-1"],
    ["robustness", "protocol.levels=0"],
    ["robustness", "protocol.duration=1e308"],  # an OverflowError (internal), before
    ["robustness", "protocol.levels=100000"],  # more rows than its seeds keep apart
    ["robustness", "seed=-1"],
    ["robustness", "plant=cartpole", "plant.pole_mass=-1"],
    ["robustness", "plant.link_mass_1=-1"],
    ["robustness", "controller=lqr"],
    ["robustness", "controller=energy", "controller.balancer.Q=[1,2]"],
    ["export", "plant.link_mass_1=-1"],
    ["export", "controller=ppo"],
    ["export", "format=tflite", "plant.link_mass_1=-1"],
    ["tune", "hparams_search.direction=up"],
    ["tune", "hparams_search.pruner.name=hyperband"],
    ["tune", "hparams_search=ppo_lr_width", "hparams_search.n_trials=-1"],
]


#: a case of each command whose task is also run without the checks in the default suite;
#: every case is, with ``-m slow``
AGREEMENT_EACH_COMMAND = {"evaluate plant.pole_mass=-1 episodes=0", "train stop_at=1.5",
                          "compare seeds=0", "linearize plant.dt=0",
                          "robustness controller=lqr", "export controller=ppo",
                          "tune hparams_search.direction=up"}  # fmt: skip


@pytest.mark.parametrize("args", CASES, ids=[" ".join(c) for c in CASES])
def test_each_bad_value_is_one_line_from_the_checks(args: list[str], tmp_path: Path,
                                                    hppo_main: Any) -> None:  # fmt: skip
    code, lines = hppo_main(args, tmp_path / "checked")
    assert code == 2 and len(lines) == 1, (code, lines)
    assert lines[0].startswith(f"hppo {args[0]}: error: ") and "Traceback" not in lines[0]


@pytest.mark.parametrize(
    "args",
    [c if " ".join(c) in AGREEMENT_EACH_COMMAND else pytest.param(c, marks=pytest.mark.slow)
     for c in CASES],
    ids=[" ".join(c) for c in CASES],
)  # fmt: skip
def test_the_checks_report_what_the_task_reports(
    args: list[str], tmp_path: Path, hppo_main: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Exit status and line with the checks and without them (the task alone)."""
    early = hppo_main(args, tmp_path / "checked")
    with monkeypatch.context() as m:
        m.setattr(checks, "CHECKS", {})
        late = hppo_main(args, tmp_path / "task")
    assert early == late
    assert early[0] == 2 and len(early[1]) == 1, early


def test_the_default_agreement_cases_are_cases_of_every_command() -> None:
    cases = {" ".join(c) for c in CASES}
    assert AGREEMENT_EACH_COMMAND <= cases
    assert {c.split()[0] for c in AGREEMENT_EACH_COMMAND} == {c[0] for c in CASES}


def test_a_valid_config_passes_the_checks() -> None:
    from hydra import compose, initialize_config_module

    from hppo.config.commands import register_configs

    register_configs()
    for cmd in checks.CHECKS:
        with initialize_config_module("hppo.conf", version_base="1.3"):
            cfg = compose(cmd, return_hydra_config=True)
        assert checks.check(cmd, checks.task_config(cfg)) is None, cmd


HEAVY = ("torch", "stable_baselines3", "control", "pandas", "matplotlib", "scipy.stats")
#: and what the simulation needs: a value error found while building is reported without it
SIMULATION = (*HEAVY, "numba", "scipy", "gymnasium")


@pytest.mark.parametrize(
    ("args", "heavy"),
    [
        (["train", "--help"], (*HEAVY, "numba", "gymnasium", "hydra", "omegaconf")),
        (["robustness", "--help"], (*HEAVY, "numba", "gymnasium", "hydra", "omegaconf")),
        (["report", "--help"], (*HEAVY, "numba", "hydra")),
        (["evaluate", "plant=pendulum"], (*HEAVY, "numba")),
        (["evaluate", "plant.pole_mass=-1"], SIMULATION),
        (["evaluate", "disturbance=impulse", "disturbance.duration=-1"], SIMULATION),
        (["evaluate", "task=balance", "controller=lqr", "controller.R=-1"], SIMULATION),
        (["evaluate", "estimator.process_std=-1"], SIMULATION),  # before the LQR design
        (["train", "plant.link_mass_1=-1"], SIMULATION),
        (["train", "plant.dt=0"], SIMULATION),
        (["train", "ppo.learning_rate=-1"], SIMULATION),
        # after the memory check, which observes a state
        (["train", "stop_metric=eval/success_rate", "stop_at=null"], HEAVY),
        (["linearize", "region_samples=-1"], SIMULATION),
        (["compare", "seeds=0"], SIMULATION),
        # a sweep's value that does not compose: no job's checks run (LQR design, before)
        (["evaluate", "-m", "task=balance", "controller=lqr,smcc"], SIMULATION),
        (["robustness", "plant.link_mass_1=-1"], SIMULATION),
        (["export", "plant.link_mass_1=-1"], SIMULATION),
    ],
)  # fmt: skip
def test_help_and_config_errors_import_nothing_heavy(
    args: list[str], heavy: tuple[str, ...], tmp_path: Path
) -> None:
    """What makes ``--help`` and a config error take seconds is not imported for them."""
    code = (
        "import json, sys\nfrom hppo.cli.main import main\n"
        f"try:\n    code = main({args!r})\nexcept SystemExit as e:\n    code = e.code\n"
        f"print(json.dumps([code, [m for m in {list(heavy)!r} if m in sys.modules]]))"
    )
    r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    status, imported = json.loads(r.stdout.splitlines()[-1])
    assert status == (0 if "--help" in args else 2), r.stderr
    assert imported == [], imported


def test_a_model_cache_under_a_file_is_one_line(tmp_path: Path, hppo_main: Any) -> None:
    (tmp_path / "policy.pt").write_text("not a folder")
    code, lines = hppo_main(["compare", f"model_cache={tmp_path / 'policy.pt' / 'cache'}"],
                            tmp_path / "run")  # fmt: skip
    assert code == 2 and len(lines) == 1
    assert "policy.pt is a file, not a folder" in lines[0]  # an internal error before
