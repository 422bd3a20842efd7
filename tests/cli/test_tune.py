"""``hppo tune`` as a user runs it: a study of tiny SMC evaluations, continued, and refused."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from hppo.cli.main import main
from hppo.cli.tune import hydra_args, quoted, tune_args

#: each trial balances for 1 s, 2 episodes
TINY = ["episodes=2", "task.duration=1", "progress=false"]


def hppo(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    return subprocess.run([sys.executable, "-m", "hppo.cli.main", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=600, env=env)  # fmt: skip


@pytest.mark.slow  # ~20 s; tests/commands/test_tune.py loads a study again at unit level
def test_a_study_runs_its_trials_and_a_resumed_run_continues_it(tmp_path: Path) -> None:
    r = hppo("tune", "hparams_search=smc_gains", "hparams_search.n_trials=2", *TINY,
             "hydra.run.dir=outputs/first", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    first = tmp_path / "outputs" / "first"
    assert f"trials.csv and best.yaml written to {first}" in r.stdout
    trials = pd.read_csv(first / "trials.csv")
    assert list(trials["number"]) == [0, 1] and set(trials["state"]) == {"complete"}
    for _, t in trials.iterrows():  # each trial ran the command in its own folder
        job = first / str(t["number"])
        assert len(pd.read_csv(job / "episodes.csv")) == 2  # episodes=2 reached the command
        command = (job / "command.txt").read_text()
        assert command.startswith("hppo evaluate controller=smc ") and "episodes=2" in command
        k = float(command.split("controller.k=")[1].split()[0])  # its own value
        assert k == pytest.approx(t["controller.k"], rel=1e-5)
        assert 1.0 <= t["controller.k"] <= 100.0 and 0.005 <= t["controller.phi"] <= 1.0
    best = yaml.safe_load((first / "best.yaml").read_text())
    assert best["value"] == pytest.approx(trials["value"].min(), rel=1e-5)  # minimised
    assert best["value"] < 1e6 and best["trials"] == {"complete": 2, "pruned": 0, "fail": 0}
    assert sorted(best["params"]) == ["controller.eta", "controller.k", "controller.phi"]
    assert best["overrides"][0].startswith("controller.k=")
    assert best["command"].startswith("hppo evaluate controller=smc")
    assert (first / "study.db").stat().st_size > 0

    # the same study, two trials larger: only the missing one runs, in this run's folder
    r = hppo("tune", f"resume={first}", "hparams_search.n_trials=3",
             "hydra.run.dir=outputs/second", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    second = tmp_path / "outputs" / "second"
    more = pd.read_csv(second / "trials.csv")
    assert list(more["number"]) == [0, 1, 2]
    cols = ["number", "value", "controller.k", "controller.eta", "controller.phi"]
    assert more[cols].iloc[:2].equals(trials[cols])  # the first run's trials, as they were
    assert (second / "2" / "episodes.csv").is_file() and not (second / "0").exists()
    assert "episodes=2" in (second / "2" / "command.txt").read_text()  # the study's settings
    assert more.loc[2, "controller.k"] not in set(trials["controller.k"])  # a new draw

    r = hppo("tune", f"resume={first}", "plant=acrobot", cwd=tmp_path)
    assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
    assert "drop plant=acrobot" in r.stderr


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["tune", "hparams_search=nope"], "unknown hparams_search 'nope'; choose one of"),
        (["tune", "hparams_search.direction=up"], "direction='up': choose one of minimize"),
        (["tune", "hparams_search.n_trials=0"], "n_trials must be a whole number from 1 to"),
        (["tune", "plant.pole_mass=-1"], "pole_mass must be finite and > 0"),  # every trial's
        (["tune", "controller.kk=1"], "the evaluate config hppo tune composes"),
        (["tune", "hparams_search.sampler.name=grid"], "choose one of tpe, random"),
        (["tune", "hparams_search.storage=nodb://x"], "the study cannot be opened"),
        (["evaluate", "-m", "hparams_search=smc_gains"],
         "run with hppo tune, which names the command: hppo tune hparams_search=smc_gains"),
        (["tune", "plant=acrobot", "overrides=[plant=cartpole]"], "not both"),
        (["tune", "hparams_search.params.controller.k.low=2"], "set in a preset"),
    ],
)  # fmt: skip
def test_bad_search_is_one_line_and_status_2(
    args: list[str], says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
) -> None:  # fmt: skip
    monkeypatch.chdir(tmp_path)
    assert main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"hppo {args[0]}: error: "), err
    assert says in err
    assert not list(tmp_path.rglob("trials.csv"))  # refused before the study


def test_the_command_line_splits_between_tune_and_the_command() -> None:
    args = ["hparams_search=ppo_lr_width", "hparams_search.n_trials=3", "--cfg", "job",
            "plant=acrobot", "ppo.vf_layers=${ppo.pi_layers}", "a='x y'", "resume=r",
            "hydra.run.dir=o", "+seed=1"]  # fmt: skip
    out = tune_args(args)
    assert out[:-1] == ["hparams_search=ppo_lr_width", "hparams_search.n_trials=3", "--cfg",
                        "job", "resume=r", "hydra.run.dir=o"]  # fmt: skip
    value = OverridesParser.create().parse_override(out[-1]).value()
    # read back as Hydra and OmegaConf read the saved config: what was typed
    typed = ["plant=acrobot", "ppo.vf_layers=${ppo.pi_layers}", "a='x y'", "+seed=1"]
    assert list(OmegaConf.create({"o": value}).o) == typed
    assert tune_args(["resume=r"]) == ["resume=r"]
    assert quoted("b=c\\") == "'b=c\\\\'"
    assert hydra_args("evaluate", ["plant=acrobot"]) == ["plant=acrobot"]
    with pytest.raises(ValueError, match="hppo tune hparams_search=<preset>"):
        hydra_args("train", ["hparams_search.n_trials=3"])
