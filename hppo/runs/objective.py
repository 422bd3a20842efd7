"""What a sweep job hands its sweeper: the objective value and, on failure, the reason.

:func:`objective_value` is the float a sweeper (Optuna) minimises or
maximises; :func:`write_job_error` leaves ``error.txt`` in the job folder, the
reason ``hppo report`` lists for a failed job (:data:`JOB_ERROR_FILE` is the
name the report reads, so it lives with the reader in
:mod:`hppo.reports.sweep`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from hppo.reports.sweep import JOB_ERROR_FILE


def objective_value(
    result: Mapping[str, Any] | None,
    metric: str,
    *,
    penalty: float,
    success_weight: float = 0.0,
) -> float:
    """The number a sweep job returns to its sweeper (Optuna needs one float).

    Parameters
    ----------
    result : mapping or None
        The run's result; None when the run gave none.
    metric : str
        Key of ``result``; a dotted ``metric`` looks into nested dicts
        (``last_eval.eval/mean_return``).
    penalty : float
        Returned when the run gave no result or the value is not finite (e.g.
        no balanced part, so no angle error).
    success_weight : float
        When not 0, ``success_weight * (1 - success_rate)`` is added.  Pick
        signs to suit the direction: when maximising, a negative penalty and
        a negative ``success_weight``.  The success rate is ``result["success_rate"]``,
        or, for a dotted ``metric``, that of the same record (``best_eval.eval/mean_return``:
        ``best_eval``'s ``eval/success_rate``): a training run's success first, then its
        return.

    Returns
    -------
    float

    Raises
    ------
    ValueError
        Naming the available keys when ``metric`` is not in ``result`` (a
        misspelt metric should stop the sweep, not be penalised).

    Examples
    --------
    >>> objective_value({"rms_angle_error_deg": 0.4, "success_rate": 0.5},
    ...                 "rms_angle_error_deg", penalty=1e6, success_weight=10.0)
    5.4
    >>> objective_value({"rms_angle_error_deg": float("nan")}, "rms_angle_error_deg", penalty=1e6)
    1000000.0
    """
    if result is None:
        return float(penalty)
    node: Any = result
    record: Mapping[str, Any] = result  # the mapping that holds the metric
    for part in metric.split("."):
        if isinstance(node, Mapping):
            record = node
        if not isinstance(node, Mapping) or part not in node:
            keys = sorted(str(k) for k in node) if isinstance(node, Mapping) else []
            raise ValueError(
                f"objective.metric={metric!r}: no {part!r} in the run's result; "
                f"choose one of {', '.join(keys)}"
            )
        node = node[part]
    try:
        value = float(node) if node is not None else math.nan
    except (TypeError, ValueError):
        raise ValueError(f"objective.metric={metric!r} is not a number: {node!r}") from None
    if success_weight:
        rate = result.get("success_rate", record.get("success_rate",
                                                     record.get("eval/success_rate")))  # fmt: skip
        if rate is None:
            raise ValueError("objective.success_weight needs a result with success_rate")
        value += float(success_weight) * (1.0 - float(rate))
    return value if math.isfinite(value) else float(penalty)


def write_job_error(run_dir: Path, error: BaseException) -> Path:
    """Record why a sweep job failed (``error.txt``), for ``hppo report`` to list."""
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    path = run_dir / JOB_ERROR_FILE
    msg = " ".join(str(error).split()) or type(error).__name__
    path.write_text(f"{msg}\n{type(error).__module__}.{type(error).__qualname__}\n")
    return path
