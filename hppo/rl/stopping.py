"""What an evaluation reports and the checks of the rules that stop training on it.

No torch here: :mod:`hppo.cli.checks` runs these checks before a command imports
Stable-Baselines3, and the stop rules of :mod:`hppo.rl.stop_rules` run them again for a
caller that builds the rules itself.
"""

from __future__ import annotations

import math
from typing import Any

from hppo.validation import count, positive

#: The evaluation's success rate (under several scenarios: their mix's): what training stops
#: on by default (``hppo train``'s and ``hppo compare``'s ``stop_metric``) and the plateau
#: rule's metric when no ``stop_metric`` is set.
STOP_METRIC = "eval/success_rate"

#: What an evaluation reports (see :meth:`hppo.rl.train_evaluation.PolicyEvaluation.run`).
EVAL_METRICS: tuple[str, ...] = (
    "eval/mean_return",
    STOP_METRIC,
    "eval/min_success_rate",
    "eval/mean_length",
    "eval/max_verticality",
    "eval/switch_rate",
)


#: the bars a stop rule can be reached at, of the metrics that are bounded: (lo, hi]
STOP_RANGES: dict[str, tuple[float, float]] = {
    STOP_METRIC: (0.0, 1.0), "eval/min_success_rate": (0.0, 1.0),
    "eval/switch_rate": (0.0, 1.0), "eval/max_verticality": (-1.0, 1.0),
}  # fmt: skip


def check_metric(metric: Any, what: str) -> str:
    """``metric`` if an evaluation reports it, else ValueError naming ``what`` asked."""
    if metric not in EVAL_METRICS:
        raise ValueError(f"{what}: unknown metric {metric!r}; choose one of {list(EVAL_METRICS)}")
    return str(metric)


def check_plateau(patience: Any, min_delta: Any) -> tuple[int, float]:
    """``(plateau_evals, plateau_delta)`` as numbers, else ValueError."""
    if (
        isinstance(patience, bool)
        or not isinstance(patience, (int, float))
        or (int(patience) != patience or patience < 1)
    ):
        raise ValueError(f"plateau_evals must be a whole number >= 1, got {patience}")
    return int(patience), positive("plateau_delta", min_delta, allow_zero=True)


def check_stop_settings(get: Any) -> None:
    """ValueError for the first bad stop setting of ``hppo train``.

    ``get(key)`` reads ``stop_metric``, ``stop_at``, ``stop_confirm``, ``plateau_evals``,
    ``plateau_delta``, ``plateau_metric`` and ``max_seconds`` (None where unset).
    """
    metric, bar = get("stop_metric"), get("stop_at")
    if (metric is None) != (bar is None):
        raise ValueError("stop_metric and stop_at go together, e.g. "
                         f"stop_metric={STOP_METRIC} stop_at=0.95")  # fmt: skip
    if metric is not None:
        check_metric(metric, "stop_metric")
        try:
            level = float(bar)
        except (TypeError, ValueError):
            level = math.nan
        if math.isnan(level):
            raise ValueError(f"stop_at must be a number, got {bar!r}")
        lo, hi = STOP_RANGES.get(str(metric), (-math.inf, math.inf))
        if not (math.isfinite(level) and lo < level <= hi):
            where = f"in ({lo:g}, {hi:g}] for {metric}" if math.isfinite(lo) else "finite"
            raise ValueError(f"stop_at must be {where} (a bar training can reach), got {bar!r}")
    count("stop_confirm", get("stop_confirm") or 0, 0)
    if get("plateau_delta") is not None:  # also without a plateau rule: no NaN passes
        positive("plateau_delta", get("plateau_delta"), allow_zero=True)
    if get("plateau_evals") is not None:
        check_metric(get("plateau_metric") or metric or STOP_METRIC, "plateau_metric")
        check_plateau(get("plateau_evals"), get("plateau_delta"))
    if get("max_seconds") is not None:
        try:
            positive("max_seconds", get("max_seconds"), "s")
        except ValueError as e:
            raise ValueError(f"{e} (or null: no time limit)") from None
