"""Shared fixtures: real plants from presets, and composed Hydra configs."""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

from hppo.plants import make_plant
from hppo.rl.ppo import one_torch_thread

# the test workers run as every hppo command does: torch and the BLAS libraries on one
# thread (scripts/test.sh runs two workers on two cores; left alone each worker's torch and
# OpenBLAS start a thread per core: in a suite run so, test_chain's PPO and hybrid cases took
# about four times as long as on one thread; benchmarks/README.md, the suite's time)
one_torch_thread()

# SB3 makes a logger folder under /tmp for every model built without TensorBoard;
# keep those of the test run in one place that is removed afterwards
_SB3_LOGS = tempfile.TemporaryDirectory(prefix="hppo-tests-sb3-")
os.environ.setdefault("SB3_LOGDIR", _SB3_LOGS.name)

PLANT_PRESETS = [
    ("cartpole", "paper"),
    ("cartpole", "gymnasium"),
    ("acrobot", "paper"),
    ("acrobot", "gymnasium"),
    ("acrobot", "spong1994"),
]


@pytest.fixture(params=PLANT_PRESETS, ids=[f"{p}-{s}" for p, s in PLANT_PRESETS])
def plant(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    name, preset = request.param
    return make_plant(name, preset)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
