"""State estimation between the sensor and every controller (numpy + python-control).

The chain of every simulation, at training and at evaluation alike:
plant -> sensor (:meth:`hppo.disturbances.Disturbance.measure`) -> estimator
(here) -> controller.  :class:`~hppo.envs.core.EpisodeBatch` runs it.
"""

from __future__ import annotations

from typing import Any

from hppo.estimation.estimators import (
    ESTIMATORS,
    MEASURED,
    Estimator,
    KalmanFilter,
)


def make_estimator(name: str, **kwargs: Any) -> Estimator:
    """Build an estimator by name (``none`` or ``kalman``)."""
    if name not in ESTIMATORS:
        raise ValueError(f"unknown estimator {name!r}; choose one of {sorted(ESTIMATORS)}")
    return ESTIMATORS[name](**kwargs)


__all__ = ["ESTIMATORS", "MEASURED", "Estimator", "KalmanFilter", "make_estimator"]
