"""Shared fixtures: real plants from presets, and composed Hydra configs."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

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


@pytest.fixture
def hppo_main(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> Callable[[Sequence[str], Path], tuple[object, list[str]]]:
    """``hppo <args>`` run by ``main`` (as the console script calls it) in ``cwd``, made if
    missing: its exit status (an argparse exit's too) and its non-empty stderr lines."""
    from hppo.cli.main import main

    def run(args: Sequence[str], cwd: Path) -> tuple[object, list[str]]:
        cwd.mkdir(parents=True, exist_ok=True)
        monkeypatch.chdir(cwd)
        capsys.readouterr()
        try:
            code: object = main(list(args))
        except SystemExit as e:  # argparse's exit (hppo report)
            code = e.code
        return code, [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]

    return run


@pytest.fixture(params=PLANT_PRESETS, ids=[f"{p}-{s}" for p, s in PLANT_PRESETS])
def plant(request: pytest.FixtureRequest):  # type: ignore[no-untyped-def]
    name, preset = request.param
    return make_plant(name, preset)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)
