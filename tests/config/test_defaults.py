"""Every default lives once: a schema field that mirrors a constructor's argument must
not restate a different default (``None`` = "the constructor's default")."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from typing import Any

import pytest
from omegaconf import MISSING

from hppo.config import schemas
from hppo.config.commands import ProtocolConfig
from hppo.controllers.lqr import LQRController
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.controllers.switching import LevelSetSwitch, VerticalitySwitch
from hppo.disturbances import DISTURBANCES
from hppo.envs.tasks import TaskSpec
from hppo.estimation import ESTIMATORS
from hppo.evaluation.protocol import Protocol
from hppo.rl.ppo import PPOSettings

#: schema -> the constructors whose arguments its fields mirror
MIRRORS: list[tuple[type, tuple[Callable[..., Any], ...]]] = [
    (schemas.TaskConfig, (TaskSpec,)),
    (schemas.ImpulseConfig, (DISTURBANCES["impulse"],)),
    (schemas.SensorNoiseConfig, (DISTURBANCES["sensor_noise"],)),
    (schemas.RandomInitConfig, (DISTURBANCES["random_init"],)),
    (schemas.ParamMismatchConfig, (DISTURBANCES["param_mismatch"],)),
    (schemas.ActuatorConfig, (DISTURBANCES["actuator"],)),
    (schemas.TorqueNoiseConfig, (DISTURBANCES["torque_noise"],)),
    (schemas.TorqueResponseConfig, (DISTURBANCES["torque_response"],)),
    (schemas.MeasurementDelayConfig, (DISTURBANCES["measurement_delay"],)),
    (schemas.PulsesConfig, (DISTURBANCES["pulses"],)),
    (schemas.TrueParamsConfig, (DISTURBANCES["true_params"],)),
    (ProtocolConfig, (Protocol,)),
    (schemas.KalmanConfig, (ESTIMATORS["kalman"],)),
    (schemas.LQRConfig, (LQRController,)),
    (schemas.SMCConfig, (SlidingModeController,)),
    (schemas.BalancerConfig, (SlidingModeController, LQRController)),
    (schemas.SwitchConfig, (VerticalitySwitch, LevelSetSwitch)),
    (schemas.PPOConfig, (PPOSettings,)),
]


def _defaults(fn: Callable[..., Any]) -> dict[str, Any]:
    if dataclasses.is_dataclass(fn):
        return {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
                for f in dataclasses.fields(fn)
                if f.default is not dataclasses.MISSING
                or f.default_factory is not dataclasses.MISSING}  # fmt: skip
    params = inspect.signature(fn).parameters.values()
    return {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return list(a) == list(b)
    return bool(a == b)


@pytest.mark.parametrize(
    ("schema", "constructors"), MIRRORS, ids=lambda v: getattr(v, "__name__", "")
)
def test_schema_defaults_are_the_constructors(schema: type, constructors: tuple[Any, ...]) -> None:
    mirrored = 0
    for f in dataclasses.fields(schema):
        given = f.default if f.default is not dataclasses.MISSING else None
        if f.default_factory is not dataclasses.MISSING:
            given = f.default_factory()
        for fn in constructors:
            d = _defaults(fn)
            if f.name not in d:
                continue
            mirrored += 1
            assert given is None or given is MISSING or _same(given, d[f.name]), (
                f"{schema.__name__}.{f.name} = {given!r} restates {fn.__name__}'s default "
                f"{d[f.name]!r} differently; make it None"
            )
    assert mirrored, f"{schema.__name__} mirrors no argument of {constructors}: wrong pairing"


def test_the_issue_drifts_are_gone() -> None:
    """param_mismatch runs with the friction the schema documents; actuator does something."""
    pm = DISTURBANCES["param_mismatch"]()
    act = DISTURBANCES["actuator"]()
    assert pm.describe()["friction"] > 0
    assert act.describe()["saturation"] < 1 and act.describe()["noise_std"] > 0
