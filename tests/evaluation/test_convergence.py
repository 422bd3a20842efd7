"""The evaluation-based convergence rule (c) on constructed evaluation curves."""

from __future__ import annotations

from typing import Any

import pandas as pd

from hppo.evaluation.convergence import convergence_line, convergence_summary, eval_convergence


def evals(*points: tuple[int, float]) -> list[dict[str, Any]]:
    return [{"env_steps": float(k), "eval/success_rate": r, "eval/mean_return": 0.0}
            for k, r in points]  # fmt: skip


def test_reaches_and_stays_counts_the_first_evaluation_of_the_pair() -> None:
    curve = pd.DataFrame({"env_steps": [4_000, 9_000, 12_000, 30_000, 41_000]})
    got = eval_convergence(evals((5_000, 0.2), (10_000, 0.9), (25_000, 0.93), (50_000, 1.0)),
                           curve=curve)  # fmt: skip
    # 0.9 at 10k (the bar is >=) and still >= 0.9 at 25k; two training episodes by 10k
    assert got == {"steps": 10_000, "episodes": 2}


def test_a_pass_that_drops_at_the_next_evaluation_does_not_count() -> None:
    got = eval_convergence(evals((10_000, 0.95), (25_000, 0.6), (50_000, 0.91), (75_000, 0.89),
                                 (100_000, 0.97), (125_000, 0.92)))  # fmt: skip
    assert got["steps"] == 100_000


def test_never_and_a_last_pass_without_a_next_evaluation() -> None:
    assert eval_convergence(evals((10_000, 0.1), (25_000, 0.85)))["steps"] is None
    # the last evaluation passes, nothing after it: not converged (no confirmation)
    assert eval_convergence(evals((10_000, 0.1), (25_000, 0.95)))["steps"] is None
    # a repeated step count (the final model's evaluation at the budget) is no second check
    assert eval_convergence(evals((10_000, 0.1), (25_000, 0.95), (25_000, 0.95)))["steps"] is None
    assert eval_convergence([])["steps"] is None


def test_a_confirmed_stop_counts_its_confirmation_as_the_next_evaluation() -> None:
    history = evals((10_000, 0.4), (25_000, 0.96))
    confirmed = {"reason": "stop_when", "env_steps": 25_000,
                 "confirmed": {"eval/success_rate": 0.94}}  # fmt: skip
    assert eval_convergence(history, confirmed)["steps"] == 25_000
    # a confirmation below 0.9 (possible with another stop metric) does not count
    low = {**confirmed, "confirmed": {"eval/success_rate": 0.88}}
    assert eval_convergence(history, low)["steps"] is None
    # a stop by another rule (time limit) has no confirmation
    assert (
        eval_convergence(history, {"reason": "max_seconds", "env_steps": 25_000})["steps"] is None
    )


def test_the_summary_and_the_console_line_carry_the_evaluation_rule() -> None:
    curve = pd.DataFrame({"env_steps": [1_000 * k for k in range(1, 31)],
                          "success": [0] * 30, "max_verticality": 0.5, "return": 0.0})  # fmt: skip
    summary = convergence_summary(curve, "acrobot", "swingup_balance", 2000,
                                  evals((10_000, 0.9), (20_000, 0.95)))  # fmt: skip
    assert (summary["eval_convergence_steps"], summary["eval_convergence_episodes"]) == (10_000, 10)
    assert summary["episodes_to_converge"] is None  # the training episodes never succeed
    line = convergence_line(summary)
    assert "by the evaluations (deterministic eval/success_rate >= 0.9" in line
    assert line.endswith("10000 steps, 10 episodes")
