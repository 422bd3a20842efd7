"""Config -> objects: the only place that turns a composed config into plants,
tasks, disturbances and controllers (library code takes typed objects)."""

from __future__ import annotations

import dataclasses
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hppo.controllers.base import Controller
from hppo.disturbances import Disturbance, make_disturbance
from hppo.envs.tasks import TaskSpec
from hppo.plants import Plant, make_plant


class ConfigError(ValueError):
    """A config value is wrong; the message names the field and what is allowed."""


def _plain(node: Any) -> dict[str, Any]:
    if isinstance(node, DictConfig):
        out = OmegaConf.to_container(node, resolve=True)
        assert isinstance(out, dict)
        return {str(k): v for k, v in out.items()}
    return dict(node)


def _given(d: dict[str, Any], drop: tuple[str, ...] = ("name",)) -> dict[str, Any]:
    """The fields that are set (not None), without ``drop``."""
    return {k: v for k, v in d.items() if v is not None and k not in drop}


def _wrap(section: str, fn: Any, *args: Any, **kw: Any) -> Any:
    try:
        return fn(*args, **kw)
    except TypeError as e:  # an unexpected keyword: name it
        raise ConfigError(f"{section}: {e}") from None
    except ValueError as e:
        raise ConfigError(f"{section}: {e}") from None


def build_plant(cfg: Any) -> Plant[Any]:
    d = _plain(cfg)
    kw = _given(d, drop=("name", "preset"))
    if "velocity_limit" in kw:
        kw["velocity_limit"] = tuple(kw["velocity_limit"])
    return _wrap("plant", make_plant, d["name"], d.get("preset", "paper"), **kw)  # type: ignore[no-any-return]


def build_task(cfg: Any) -> TaskSpec:
    d = _plain(cfg)
    for k in ("acrobot_weights", "cartpole_weights"):
        if k in d:
            d[k] = tuple(d[k])
    fields = {f.name for f in dataclasses.fields(TaskSpec)}
    unknown = sorted(set(d) - fields)
    if unknown:
        raise ConfigError(f"task: unknown field(s) {unknown}; valid: {sorted(fields)}")
    return _wrap("task", TaskSpec, **d)  # type: ignore[no-any-return]


def build_disturbance(cfg: Any) -> Disturbance:
    d = _plain(cfg)
    name = d.pop("name")
    if name == "combined":
        parts = {k: _given(v) for k, v in d.items() if v is not None}
        if not parts:
            raise ConfigError(
                "disturbance combined: set at least one component "
                "(random_init, param_mismatch, actuator, impulse, sensor_noise)"
            )
        return _wrap("disturbance", make_disturbance, "combined", parts=parts)  # type: ignore[no-any-return]
    return _wrap(f"disturbance {name}", make_disturbance, name, **_given(d))  # type: ignore[no-any-return]


def build_balancer(plant: Plant[Any], cfg: dict[str, Any]) -> Controller:
    from hppo.controllers.lqr import LQRController
    from hppo.controllers.sliding_mode import SlidingModeController

    cfg = dict(cfg)
    name = cfg.pop("name")
    if name == "lqr":
        kw = _given({k: cfg.get(k) for k in ("Q", "R")}, drop=())
        return _wrap("balancer lqr", LQRController, plant, **kw)  # type: ignore[no-any-return]
    if name == "smc":
        variant = cfg.get("variant", "designed")
        # every field that is set; the controller refuses those of the other variant
        keys = ("eta", "phi", "k", "Q", "lambdas", "gains", "weights")
        kw = _given({k: cfg.get(k) for k in keys}, drop=())
        return _wrap(  # type: ignore[no-any-return]
            f"balancer smc ({variant})", SlidingModeController, plant, variant=variant, **kw
        )
    raise ConfigError(f"balancer.name must be one of ['lqr', 'smc'], got {name!r}")


def build_switch(plant: Plant[Any], cfg: dict[str, Any]) -> Any:
    from hppo.controllers.switching import make_switch

    cfg = dict(cfg)
    kind = cfg.pop("kind")
    return _wrap("switch", make_switch, kind, plant, **_given(cfg, drop=()))


def build_controller(plant: Plant[Any], cfg: Any, *, action: str = "continuous") -> Controller:
    """A classical controller (lqr, smc, energy) from its config section.

    PPO and the hybrid need a trained model and are built in
    :mod:`hppo.experiments.evaluate` from ``model=``.
    """
    from hppo.controllers.energy import AcrobotEnergySwingUp, CartPoleEnergySwingUp
    from hppo.controllers.switching import SwitchedController

    d = _plain(cfg)
    name = d["name"]
    if name in ("lqr", "smc", "energy") and action != "continuous":
        raise ConfigError(
            f"controller {name!r} outputs a continuous force/torque and cannot drive a "
            f"{action!r} action space; use task.action=continuous, or controller=ppo/hybrid "
            "for discrete actions"
        )
    if name in ("lqr", "smc"):
        return build_balancer(plant, d)
    if name == "energy":
        swing_cls: Any = CartPoleEnergySwingUp if plant.name == "cartpole" else AcrobotEnergySwingUp
        swingup = _wrap("controller.gains", swing_cls, plant, **d.get("gains", {}))
        balancer = build_balancer(plant, d["balancer"])
        rule = build_switch(plant, d["switch"])
        return SwitchedController(plant, swingup, balancer, rule)
    raise ConfigError(
        f"controller {name!r} cannot be built here; classical controllers are "
        "['energy', 'lqr', 'smc'] (ppo and hybrid need model=<trained run>)"
    )
