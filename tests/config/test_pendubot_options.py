"""``plant=pendubot`` through every command: its config, Gymnasium ids, linearize, robustness."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from hppo.cli.main import main
from hppo.config import builders
from hppo.config.commands import register_configs
from hppo.config.compose import compose
from hppo.envs.registration import ENV_IDS, register_envs
from hppo.plants import Pendubot

register_configs()


def test_plant_pendubot_composes_its_default_preset_and_overrides() -> None:
    cfg = compose("evaluate", ["plant=pendubot", "plant.link_mass_2=0.7"])
    plant = builders.build_plant(cfg.plant)
    assert isinstance(plant, Pendubot) and plant.preset == "realaigym"
    assert float(plant.params.link_mass_2) == 0.7 and plant.input_limit == 6.0
    paper = builders.build_plant(compose("evaluate", ["plant=pendubot",
                                                      "plant.preset=paper"]).plant)  # fmt: skip
    assert paper.preset == "paper" and paper.dt == 0.01


def test_its_gymnasium_env_drives_the_shoulder() -> None:
    register_envs()
    assert "hppo/PendubotSwingUpBalance-v0" in ENV_IDS
    assert "hppo/PendubotBalanceDiscrete-v0" in ENV_IDS
    env = gym.make("hppo/PendubotSwingUpBalance-v0")
    obs, _ = env.reset(seed=100)
    assert obs.shape == (6,)
    for _ in range(20):
        after, *_ = env.step(np.array([1.0], dtype=np.float32))
    # a shoulder torque from (near) rest turns link 1 forward and the passive elbow back
    assert after[4] - obs[4] > 0.5 and after[5] - obs[5] < 0


def test_bad_pendubot_input_is_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["evaluate", "plant=pendubot", "plant.preset=spong1994"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "unknown pendubot preset 'spong1994'" in err[0]


def test_linearize_reports_the_pendubot(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["linearize", "plant=pendubot", "region_samples=0",
                 f"hydra.run.dir={tmp_path}"]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert "controllability rank: 4 of 4" in out
    assert "designed SMC inside the boundary layer: stable" in out


def test_robustness_runs_the_protocol_on_the_pendubot(tmp_path: Path) -> None:
    assert main(["robustness", "plant=pendubot", "controller=energy", "protocol.levels=2",
                 "protocol.repeats=1", "protocol.perturbation_runs=2", "progress=false",
                 "plots=false", f"hydra.run.dir={tmp_path}"]) == 0  # fmt: skip
    import pandas as pd

    runs = pd.read_csv(tmp_path / "runs.csv")
    assert set(runs.category) == {"model", "velocity_noise", "torque_noise", "torque_response",
                                  "delay", "perturbation"}  # fmt: skip
    # the nominal model's levels swing up and hold: not every run fails
    assert runs.success.any()


def test_compare_refuses_a_plant_without_the_papers_tables(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["compare", "plant=pendubot"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not of the pendubot" in err[0]
