"""The built-in plants, disturbances and estimators: their lines in the registry.

Each line names an option, its class and its config schema (:mod:`hppo.config.registry`);
the built-in controllers have theirs in :mod:`hppo.config.controllers`.
"""

from __future__ import annotations

from hppo.config import disturbance_schemas as ds
from hppo.config.registry import register_disturbance, register_estimator, register_plant
from hppo.config.schemas import (
    AcrobotConfig,
    CartPoleConfig,
    KalmanConfig,
    NoEstimatorConfig,
    PendubotConfig,
)
from hppo.disturbances import (
    Actuator,
    Combined,
    Disturbance,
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
from hppo.estimation import Estimator, KalmanFilter
from hppo.plants import Acrobot, CartPole, Pendubot

register_plant("cartpole", CartPole, CartPoleConfig)
register_plant("acrobot", Acrobot, AcrobotConfig)
register_plant("pendubot", Pendubot, PendubotConfig)

register_disturbance("none", Disturbance, ds.NoDisturbanceConfig)
register_disturbance("impulse", Impulse, ds.ImpulseConfig)
register_disturbance("sensor_noise", SensorNoise, ds.SensorNoiseConfig)
register_disturbance("random_init", RandomInit, ds.RandomInitConfig)
register_disturbance("param_mismatch", ParamMismatch, ds.ParamMismatchConfig)
register_disturbance("actuator", Actuator, ds.ActuatorConfig)
register_disturbance("torque_noise", TorqueNoise, ds.TorqueNoiseConfig)
register_disturbance("torque_response", TorqueResponse, ds.TorqueResponseConfig)
register_disturbance("measurement_delay", MeasurementDelay, ds.MeasurementDelayConfig)
register_disturbance("pulses", Pulses, ds.PulsesConfig)
register_disturbance("true_params", TrueParams, ds.TrueParamsConfig)
register_disturbance("combined", Combined, ds.CombinedConfig)

register_estimator("none", Estimator, NoEstimatorConfig)
register_estimator("kalman", KalmanFilter, KalmanConfig)
