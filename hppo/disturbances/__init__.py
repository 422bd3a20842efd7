"""Disturbance scenarios acting on the plant or the measurement (numpy only)."""

from __future__ import annotations

from typing import Any

from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.scenarios import (
    Actuator,
    Combined,
    Impulse,
    MeasurementDelay,
    ParamMismatch,
    Pulses,
    RandomInit,
    SensorNoise,
    TorqueNoise,
    TorqueResponse,
    TrueParams,
)

DISTURBANCES: dict[str, type[Disturbance]] = {
    "none": Disturbance,
    "impulse": Impulse,
    "sensor_noise": SensorNoise,
    "random_init": RandomInit,
    "param_mismatch": ParamMismatch,
    "actuator": Actuator,
    "torque_noise": TorqueNoise,
    "torque_response": TorqueResponse,
    "measurement_delay": MeasurementDelay,
    "pulses": Pulses,
    "true_params": TrueParams,
}


def make_disturbance(name: str, **kwargs: Any) -> Disturbance:
    """Build a disturbance by name; ``combined`` takes ``parts={name: kwargs, ...}``."""
    if name == "combined":
        parts = kwargs.pop("parts", {})
        if kwargs:
            raise ValueError(f"combined takes only 'parts', got {sorted(kwargs)}")
        return Combined([make_disturbance(k, **dict(v)) for k, v in dict(parts).items()])
    if name not in DISTURBANCES:
        raise ValueError(
            f"unknown disturbance {name!r}; choose one of {sorted([*DISTURBANCES, 'combined'])}"
        )
    return DISTURBANCES[name](**kwargs)


__all__ = [
    "DISTURBANCES",
    "Actuator",
    "Combined",
    "Disturbance",
    "Impulse",
    "MeasurementDelay",
    "ParamMismatch",
    "Pulses",
    "RandomInit",
    "Rngs",
    "SensorNoise",
    "TorqueNoise",
    "TorqueResponse",
    "TrueParams",
    "make_disturbance",
]
