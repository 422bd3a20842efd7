"""The float a sweep job returns to its sweeper, and the reason a failed job leaves."""

from __future__ import annotations

from pathlib import Path

import pytest

from hppo.reports.sweep import JOB_ERROR_FILE
from hppo.runs.objective import objective_value, write_job_error


def test_objective_value() -> None:
    result = {"success_rate": 1.0, "last_eval": {"eval/mean_return": -3.5}, "x": None}
    assert objective_value(result, "last_eval.eval/mean_return", penalty=-1e9) == -3.5
    assert objective_value(None, "x", penalty=7.0) == 7.0
    assert objective_value(result, "x", penalty=7.0) == 7.0  # None: no value
    with pytest.raises(ValueError, match=r"no 'mean_return'.*choose one of"):
        objective_value(result, "mean_return", penalty=0.0)
    with pytest.raises(ValueError, match="needs a result with success_rate"):
        objective_value({"a": 1.0}, "a", penalty=0.0, success_weight=1.0)


def test_job_error_is_one_line_then_the_exception_type(tmp_path: Path) -> None:
    path = write_job_error(tmp_path / "3", RuntimeError("no\n  such   key"))
    assert path == tmp_path / "3" / JOB_ERROR_FILE
    assert path.read_text().splitlines() == ["no such key", "builtins.RuntimeError"]


def test_a_training_result_scores_success_first_from_its_own_record() -> None:
    """success_weight reads the success rate beside a dotted metric (best_eval's)."""
    result = {"best_eval": {"eval/mean_return": -200.0, "eval/success_rate": 0.75}}
    got = objective_value(result, "best_eval.eval/mean_return", penalty=-1e9,
                          success_weight=-1000.0)  # fmt: skip
    assert got == -200.0 - 1000.0 * 0.25
    with pytest.raises(ValueError, match="needs a result with success_rate"):
        objective_value({"best_eval": {"eval/mean_return": 1.0}}, "best_eval.eval/mean_return",
                        penalty=0.0, success_weight=-1.0)  # fmt: skip
