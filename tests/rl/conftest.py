"""Train configs built by hand (a key one lacks takes the train schema's default)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
from omegaconf import DictConfig, OmegaConf


def train_cfg(**overrides: Any) -> DictConfig:
    """A tiny ``hppo train`` config; ``overrides`` are merged in (nested dicts allowed)."""
    base = {
        "plant": {"name": "cartpole", "preset": "gymnasium"},
        "task": {"name": "balance", "action": "discrete"},
        "controller": {"name": "ppo"},
        "disturbance": {"name": "none"},
        "experiment": {"n_envs": 4},
        "seed": 0,
        "ppo": {"preset": "paper", "rollout_batch": 512, "batch_size": 128, "n_epochs": 2},
        "total_steps": 1024,
        "checkpoint_every": 512,
        "eval_every": 0,
        "eval_episodes": 4,
        "eval_scenarios": [],  # under the training disturbance (the schema: a mix)
        "stop_metric": None,  # train the budget (the schema: stop at a success rate)
        "stop_at": None,
        "stop_confirm": 0,  # stop at the first pass (the schema: confirm on 100 per scenario)
        "resume": None,
        "shaping": True,
        "progress": False,
    }
    cfg = OmegaConf.merge(OmegaConf.create(base), OmegaConf.create(overrides))
    assert isinstance(cfg, DictConfig)
    return cfg


@pytest.fixture(scope="session")
def trained_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """One tiny cart-pole balance run (discrete), shared by the tests that only read it."""
    from hppo.commands.train import run_train

    run = tmp_path_factory.mktemp("train") / "run"
    return run, run_train(train_cfg(), run)


@pytest.fixture(scope="session")
def make_cfg() -> Any:
    """``make_cfg(**overrides) -> DictConfig`` (see :func:`train_cfg`)."""
    return train_cfg
