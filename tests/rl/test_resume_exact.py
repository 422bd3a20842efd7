"""An interrupted run, resumed, ends where the uninterrupted one does: the same steps,
updates, learning curve and weights (bit for bit).

The interrupted run is a real ``hppo train`` in a subprocess, killed (SIGKILL) or stopped
(SIGTERM, SIGINT) once its first checkpoint is on disk, somewhere in a later rollout; each
step of it sleeps 2 ms (nothing else changes) so the signal lands before the run ends.
"""

from __future__ import annotations

import json
import logging
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import torch

from hppo.cli.main import main

#: 6144 steps in rollouts of 512 (4 envs x 128); checkpoint_every=1000 is rounded up to 1024
ARGS = ["plant=cartpole", "task=balance", "disturbance=none", "estimator=none",
        "controller=ppo", "experiment.n_envs=4", "ppo.rollout_batch=512", "ppo.batch_size=128",
        "ppo.n_epochs=2", "total_steps=6144", "checkpoint_every=1000", "eval_every=0",
        "eval_episodes=0", "progress=false"]  # fmt: skip
FIRST = "step_0000001024"

#: ``hppo train`` with every step 2 ms longer (a sleep: no number changes)
SLOW_HPPO = """
import sys, time
from hppo.rl.learning_curve import EpisodeLogger
step = EpisodeLogger._on_step
def slow(self):
    time.sleep(0.002)
    return step(self)
EpisodeLogger._on_step = slow
from hppo.cli.main import main
sys.exit(main(sys.argv[1:]))
"""


def _train(*args: str) -> int:
    """``hppo train <args>`` in this process; Hydra's log file closed after it."""
    try:
        return main(["train", *args])
    finally:
        for h in logging.getLogger().handlers:
            if isinstance(h, logging.FileHandler):
                h.close()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("exact") / "uninterrupted"
    assert _train(*ARGS, f"hydra.run.dir={run}") == 0
    return run


def _interrupted(run: Path, sig: signal.Signals) -> int:
    """The run in a subprocess, sent ``sig`` in the rollout after its first checkpoint."""

    def default_sigint() -> None:  # a background job's children start with SIGINT ignored
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen([sys.executable, "-c", SLOW_HPPO, "train", *ARGS,
                             f"hydra.run.dir={run}"], cwd=run.parent, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=default_sigint)  # fmt: skip
    try:
        first = run / "checkpoints" / FIRST / "model_meta.json"  # renamed into place: whole
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and not first.is_file() and proc.poll() is None:
            time.sleep(0.02)
        time.sleep(0.15)  # into the next rollouts (128 steps of 2 ms each)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert first.is_file(), err[-2000:]
    return proc.returncode


def _model(run: Path) -> tuple[dict[str, torch.Tensor], dict[str, int]]:
    meta = json.loads((run / "model_meta.json").read_text())
    weights = torch.load(run / "policy.pt", weights_only=True)["policy"]
    return weights, {k: meta[k] for k in ("num_timesteps", "n_updates")}


@pytest.mark.parametrize(
    ("sig", "code"),
    [
        (signal.SIGTERM, 128 + signal.SIGTERM),
        pytest.param(signal.SIGKILL, -signal.SIGKILL, marks=pytest.mark.slow),
        pytest.param(signal.SIGINT, 128 + signal.SIGINT, marks=pytest.mark.slow),
    ],
    ids=["SIGTERM", "SIGKILL", "SIGINT"],
)
def test_a_resumed_run_ends_with_the_weights_of_the_uninterrupted_one(
    uninterrupted: Path, tmp_path: Path, sig: signal.Signals, code: int
) -> None:
    run = tmp_path / "interrupted"
    assert _interrupted(run, sig) == code
    steps = sorted(int(p.name[5:]) for p in (run / "checkpoints").glob("step_*"))
    assert steps and all(s % 512 == 0 for s in steps) and max(steps) < 6144  # boundaries
    if sig != signal.SIGKILL:  # the signal's checkpoint: back at the rollout's start
        summary = json.loads((run / "train_summary.json").read_text())
        assert summary["interrupted"] and summary["num_timesteps"] == max(steps)
        assert summary["checkpoint"] == str(run / "checkpoints" / f"step_{max(steps):010d}")
        assert _model(run)[1]["num_timesteps"] == max(steps)
    again = tmp_path / "resumed"
    assert _train(f"resume={run}", f"hydra.run.dir={again}") == 0
    want, want_counts = _model(uninterrupted)
    got, got_counts = _model(again)
    assert got_counts == want_counts == {"num_timesteps": 6144, "n_updates": 12 * 2}
    assert want.keys() == got.keys()
    assert all(torch.equal(want[k], got[k]) for k in want), "the weights differ"
    cols = ["episode", "env_steps", "return", "length", "end_reason"]
    curves = [pd.read_csv(r / "learning_curve.csv")[cols] for r in (again, uninterrupted)]
    pd.testing.assert_frame_equal(*curves)
    ck = sorted(p.name for p in (uninterrupted / "checkpoints").iterdir())
    assert ck == [f"step_{s:010d}" for s in range(1024, 6145, 1024)]  # 1000 rounded up
