"""Disturbance scenarios acting on the plant or the measurement (numpy only).

The scenarios of the SPEC (impulse, sensor noise, random start, parameter mismatch,
actuator imperfections, their combination) and of RealAIGym's robustness protocol (torque
noise, torque response, measurement delay, Gaussian torque pulses, a true plant with other
parameters), one module per hook they act through (:mod:`hppo.disturbances.base`):

- :mod:`~hppo.disturbances.start` (``reset_rows``): :class:`RandomInit`
- :mod:`~hppo.disturbances.true_plant` (``params``): :class:`ParamMismatch`, :class:`TrueParams`
- :mod:`~hppo.disturbances.pushes` (``force``): :class:`Impulse`, :class:`Pulses`
- :mod:`~hppo.disturbances.actuator` (``actuate``): :class:`Actuator`, :class:`TorqueNoise`,
  :class:`TorqueResponse`
- :mod:`~hppo.disturbances.sensor` (``measure``): :class:`SensorNoise`,
  :class:`MeasurementDelay`, the sensor levels
- :mod:`~hppo.disturbances.combined`: :class:`Combined`, the preset's parts of ``robust``

with what they share in :mod:`~hppo.disturbances.common`.  The per-period hooks of one row
compiled (:mod:`~hppo.disturbances.hooks`, numba) are imported only where they run.
"""

from __future__ import annotations

from typing import Any

from hppo.disturbances.actuator import Actuator, TorqueNoise, TorqueResponse
from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.combined import Combined
from hppo.disturbances.pushes import Impulse, Pulses
from hppo.disturbances.sensor import MeasurementDelay, SensorNoise
from hppo.disturbances.start import RandomInit
from hppo.disturbances.true_plant import ParamMismatch, TrueParams

#: name -> class, built by :func:`make_disturbance` (the config layer registers options with
#: their schemas here: :func:`hppo.config.registry.register_disturbance`)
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
    "combined": Combined,
}


def make_disturbance(name: str, **kwargs: Any) -> Disturbance:
    """Build a disturbance by name; ``combined`` takes ``parts={name: kwargs, ...}``."""
    if name == "combined":
        parts = kwargs.pop("parts", {})
        if kwargs:
            raise ValueError(f"combined takes only 'parts', got {sorted(kwargs)}")
        return Combined([make_disturbance(k, **dict(v)) for k, v in dict(parts).items()])
    if name not in DISTURBANCES:
        raise ValueError(f"unknown disturbance {name!r}; choose one of {sorted(DISTURBANCES)}")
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
