"""Learning itself, at real budgets (minutes): ``pytest -m slow``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from hppo.commands.train import run_train


@pytest.mark.slow
@pytest.mark.parametrize("update", ["torch", "compiled"])
def test_ppo_balance_preset_converges_within_the_issue_bar(
    make_cfg: Any, tmp_path: Path, update: str
) -> None:
    # the Gym balance task as in hppo compare's convergence row: ppo=balance, 4 envs, 50k
    # steps; seed 0 converged at episode 84 (SB3's update) and 114 (compiled) when
    # measured (bar: <= 150).  Balance converges by the 20-episode mean return >= 475 (the
    # swing-up tasks' success rate does not apply; nor does the paper's verticality rule)
    cfg = make_cfg(ppo={"preset": "balance", "rollout_batch": None, "batch_size": None,
                        "n_epochs": None, "update": update}, total_steps=50_000,
                   checkpoint_every=0, eval_episodes=0)  # fmt: skip
    result = run_train(cfg, tmp_path / "run")
    assert result["converge_metric"]["column"] == "return"
    assert result["paper_converge_metric"] is None
    assert result["episodes_to_converge"] is not None
    assert result["episodes_to_converge"] <= 150
