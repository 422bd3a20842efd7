"""A run that a stop rule or the time limit ends, and a plateau rule across a resume.

The plateau rule's counters go into every training state, so a run cut by its budget
and resumed stops at the evaluation the uninterrupted run stops at; a run ended by a
stop rule writes its final training state (at the last rollout boundary), so resuming
it with the rule off goes on as a run that never had it.
"""

from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any

import pytest
import torch

from hppo.cli.main import main
from hppo.rl.training_state import TRAINING_STATE_FILE, read_state

#: rollouts of 256 steps (2 envs x 128), an evaluation after each; the success rate of one
#: evaluation episode of an untrained policy stays 0, so the curve plateaus at once
ARGS = ["plant=cartpole", "task=balance", "disturbance=none", "estimator=none",
        "controller=ppo", "experiment.n_envs=2", "ppo.rollout_batch=256", "ppo.batch_size=128",
        "ppo.n_epochs=1", "checkpoint_every=0", "eval_every=256", "eval_episodes=1",
        "stop_metric=null", "stop_at=null", "progress=false"]  # fmt: skip
PLATEAU = ["plateau_evals=3", "plateau_delta=0.01"]


def _train(*args: str) -> int:
    """``hppo train <args>`` in this process; Hydra's log file closed and detached after it.

    (A refused run's folder is removed: a handler left on it would fail the next test's log.)
    """
    try:
        return main(["train", *args])
    finally:
        root = logging.getLogger()
        for h in list(root.handlers):
            if isinstance(h, logging.FileHandler):
                h.close()
                root.removeHandler(h)


def _summary(run: Path) -> dict[str, Any]:
    return json.loads((run / "train_summary.json").read_text())  # type: ignore[no-any-return]


def _weights(run: Path) -> dict[str, torch.Tensor]:
    return torch.load(run / "policy.pt", weights_only=True)["policy"]  # type: ignore[no-any-return]


@pytest.fixture(scope="module")
def plateaued(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("plateau") / "uninterrupted"
    assert _train(*ARGS, *PLATEAU, "total_steps=4096", f"hydra.run.dir={run}") == 0
    return run


def test_a_resumed_run_stops_at_the_uninterrupted_runs_evaluation(
    plateaued: Path, tmp_path: Path
) -> None:
    want = _summary(plateaued)["stopped_early"]
    assert want["reason"] == "plateau" and want["evaluations_without_gain"] == 3
    assert want["env_steps"] == 4 * 256  # the first evaluation sets the best, 3 more
    cut = tmp_path / "cut"  # two evaluations in, one without a gain: its counters matter
    assert _train(*ARGS, *PLATEAU, "total_steps=512", f"hydra.run.dir={cut}") == 0
    plateau = read_state(cut / TRAINING_STATE_FILE).callbacks["plateau"]
    assert plateau["since"] == 1 and plateau["best_steps"] == 256
    again = tmp_path / "resumed"
    assert _train(f"resume={cut}", "total_steps=4096", f"hydra.run.dir={again}") == 0
    got = _summary(again)["stopped_early"]
    keys = ("reason", "env_steps", "best", "best_steps", "evaluations_without_gain")
    assert {k: got[k] for k in keys} == {k: want[k] for k in keys}
    w0, w1 = _weights(plateaued), _weights(again)
    assert all(torch.equal(w0[k], w1[k]) for k in w0)


def test_a_run_ended_by_its_stop_rule_resumes_exactly(plateaued: Path, tmp_path: Path) -> None:
    # the stop came inside a rollout (its last step's evaluation): the run's model and
    # training state are those of that rollout's start, the steps trained on
    summary = _summary(plateaued)
    state = read_state(plateaued / TRAINING_STATE_FILE)
    assert summary["num_timesteps"] == state.num_timesteps == 3 * 256
    never = tmp_path / "never_stopped"
    assert _train(*ARGS, "total_steps=1536", f"hydra.run.dir={never}") == 0
    again = tmp_path / "resumed"
    assert _train(f"resume={plateaued}", "plateau_evals=null", "total_steps=1536",
                  f"hydra.run.dir={again}") == 0  # fmt: skip
    assert _summary(again)["num_timesteps"] == _summary(never)["num_timesteps"] == 1536
    w0, w1 = _weights(never), _weights(again)
    assert all(torch.equal(w0[k], w1[k]) for k in w0), "the weights differ"


def test_a_key_of_the_runs_plant_on_resume_is_the_resumes_error(plateaued: Path) -> None:
    # the overrides compose against train's defaults (the acrobot): not "unknown key"
    from hppo.cli.preflight import preflight
    from hppo.config.commands import register_configs

    register_configs()
    problem = preflight("train", [f"resume={plateaued}", "plant.pole_mass=2"], {})
    assert problem is not None and problem.startswith(f"resume={plateaued} continues that run")
    assert "plant.pole_mass=2 (the run: null)" in problem and "unknown key" not in problem


def test_resuming_to_fewer_steps_than_trained_is_refused(
    plateaued: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    again = tmp_path / "resumed"
    assert _train(f"resume={plateaued}", "total_steps=10", f"hydra.run.dir={again}") == 2
    (line,) = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert "has trained 768 steps already, more than total_steps=10" in line
    assert not again.exists()  # refused: no folder (it trained nothing, rc 0, before)
