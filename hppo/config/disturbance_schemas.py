"""Typed schemas of the ``disturbance`` group: one dataclass per disturbance option.

Registered by :func:`hppo.config.commands.register_configs` through
:data:`hppo.config.schemas.GROUP_SCHEMAS`; every field mirroring a constructor's argument is
``None`` (the constructor's default), as in :mod:`hppo.config.schemas`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

from omegaconf import MISSING


@dataclass
class DisturbanceConfig:
    """A ``disturbance`` option: the base of the schemas below, one per disturbance."""

    name: str = MISSING


@dataclass
class NoDisturbanceConfig(DisturbanceConfig):
    """No disturbance: the nominal plant, exact measurements."""

    name: str = "none"


@dataclass
class ImpulseConfig(DisturbanceConfig):
    """A push on one coordinate over a time window (:class:`~hppo.disturbances.Impulse`)."""

    name: str = "impulse"
    magnitude: Optional[float] = None  #: [N] on the cart / [N m] on the shoulder
    start: Optional[float] = None  #: [s]
    duration: Optional[float] = None  #: [s]
    coordinate: Optional[int] = None


@dataclass
class SensorNoiseConfig(DisturbanceConfig):
    """Gaussian noise on the measured channels (:class:`~hppo.disturbances.SensorNoise`)."""

    name: str = "sensor_noise"
    level: Optional[str] = None  #: encoder (real sensors) | harsh (0.01 rad, 0.05 rad/s)
    scale: Optional[float] = None  #: multiplies the level's standard deviations
    angle_std: Optional[float] = None  #: [rad]; replaces the level's value
    rate_std: Optional[float] = None  #: [rad/s]
    position_std: Optional[float] = None  #: [m]
    velocity_std: Optional[float] = None  #: [m/s]


@dataclass
class RandomInitConfig(DisturbanceConfig):
    """Uniform perturbations of the start state (:class:`~hppo.disturbances.RandomInit`)."""

    name: str = "random_init"
    angle: Optional[float] = None  #: half-width [rad]
    rate: Optional[float] = None  #: [rad/s]
    position: Optional[float] = None  #: [m]
    velocity: Optional[float] = None  #: [m/s]


@dataclass
class ParamMismatchConfig(DisturbanceConfig):
    """Scaled masses and lengths and extra friction (:class:`~hppo.disturbances.ParamMismatch`)."""

    name: str = "param_mismatch"
    error: Optional[float] = None  #: relative error of masses and lengths
    random: Optional[bool] = None  #: draw per episode in [1 - error, 1 + error]
    friction: Optional[float] = None  #: extra viscous friction on every joint and the cart
    #: acrobot, pendubot: probability an episode is one of RealAIGym's model-test runs instead
    model_draws: Optional[float] = None
    #: the model-test parameters drawn (RealAIGym's names: Ir, m1r1, I1, b1, cf1, m2r2, m2, I2,
    #: b2, cf2); null: all
    model_parameters: Optional[list[str]] = None


@dataclass
class ActuatorConfig(DisturbanceConfig):
    """Lower saturation, input noise and a delay (:class:`~hppo.disturbances.Actuator`)."""

    name: str = "actuator"
    saturation: Optional[float] = None  #: usable fraction of the input limit
    noise_std: Optional[float] = None  #: [N or N m]
    delay_steps: Optional[int] = None


@dataclass
class TorqueNoiseConfig(DisturbanceConfig):
    """Gaussian noise on the commanded input (:class:`~hppo.disturbances.TorqueNoise`)."""

    name: str = "torque_noise"
    std: Optional[float] = None  #: [N or N m] on the commanded input
    std_range: Optional[list[float]] = None  #: [low, high]: each episode draws its std


@dataclass
class TorqueResponseConfig(DisturbanceConfig):
    """A motor that follows its command at a rate (:class:`~hppo.disturbances.TorqueResponse`)."""

    name: str = "torque_response"
    k: Optional[float] = None  #: u = u_prev + k (u_cmd - u_prev), 0 < k <= 2
    k_range: Optional[list[float]] = None  #: [low, high]: each episode draws its k


@dataclass
class MeasurementDelayConfig(DisturbanceConfig):
    """The sensors report an earlier state (:class:`~hppo.disturbances.MeasurementDelay`)."""

    name: str = "measurement_delay"
    delay: Optional[float] = None  #: [s], in whole control periods
    channels: Optional[str] = None  #: all | rates
    delay_range: Optional[list[float]] = None  #: [low, high] [s]: each episode draws its delay


@dataclass
class PulsesConfig(DisturbanceConfig):
    """Random Gaussian torque pulses on every coordinate (:class:`~hppo.disturbances.Pulses`)."""

    name: str = "pulses"
    per_coordinate: Optional[int] = None  #: pulses on each coordinate
    min_gap: Optional[float] = None  #: [s] between pulse centres
    width: Optional[list[float]] = None  #: [low, high] of the Gaussian's sigma [s]
    amplitude: Optional[list[float]] = None  #: [low, high] of the size [N m or N]
    horizon: Optional[float] = None  #: [s] the pulses fall in (0, horizon)


@dataclass
class TrueParamsConfig(DisturbanceConfig):
    """The simulated plant's parameters set to values (:class:`~hppo.disturbances.TrueParams`)."""

    name: str = "true_params"
    #: the simulated plant's parameters, e.g. {joint_friction_1: -0.05}
    values: dict[str, float] = field(default_factory=dict)


@dataclass
class CombinedConfig(DisturbanceConfig):
    """Components that are not null act together, in this order."""

    name: str = "combined"
    #: also the plant preset's components (hppo.disturbances.combined.ROBUST_PRESET_PARTS)
    preset_parts: bool = False
    random_init: Optional[RandomInitConfig] = None
    param_mismatch: Optional[ParamMismatchConfig] = None
    true_params: Optional[TrueParamsConfig] = None
    actuator: Optional[ActuatorConfig] = None
    torque_response: Optional[TorqueResponseConfig] = None
    torque_noise: Optional[TorqueNoiseConfig] = None
    impulse: Optional[ImpulseConfig] = None
    pulses: Optional[PulsesConfig] = None
    measurement_delay: Optional[MeasurementDelayConfig] = None
    sensor_noise: Optional[SensorNoiseConfig] = None
