"""The built-in controllers: how they are built from their config sections.

How the balancers, the switch rules and the energy swing-up are built, and their lines in
the registry (:mod:`hppo.config.registry`).
"""

from __future__ import annotations

from typing import Any

from hppo.config.base import ConfigError, given, wrap
from hppo.config.registry import register_controller
from hppo.config.schemas import (
    EnergyConfig,
    HybridConfig,
    LQRConfig,
    PPOControllerConfig,
    SMCConfig,
)
from hppo.controllers.base import Controller
from hppo.plants import Plant


def build_balancer(plant: Plant[Any], cfg: dict[str, Any],
                   swingup: str | None = None) -> Controller:  # fmt: skip
    """The balancer of a ``balancer`` (or ``controller``) section: ``lqr`` or ``smc``.

    ``swingup`` names the controller it takes over from (the SMC's own defaults after it,
    :func:`hppo.controllers.sliding_mode.designed_defaults`).
    """
    from hppo.controllers.lqr import LQRController
    from hppo.controllers.sliding_mode import SlidingModeController

    cfg = dict(cfg)
    name = cfg.pop("name")
    if name == "lqr":
        kw = given({k: cfg.get(k) for k in ("Q", "R")}, drop=())
        return wrap("balancer lqr", LQRController, plant, **kw)  # type: ignore[no-any-return]
    if name == "smc":
        variant = cfg.get("variant", "designed")
        # every field that is set; the controller refuses those of the other variant
        keys = ("eta", "phi", "k", "Q", "lambdas", "gains", "weights")
        kw = given({k: cfg.get(k) for k in keys}, drop=())
        return wrap(f"balancer smc ({variant})", SlidingModeController, plant,  # type: ignore[no-any-return]
                    variant=variant, swingup=swingup, **kw)  # fmt: skip
    raise ConfigError(f"balancer.name must be one of ['lqr', 'smc'], got {name!r}")


def build_switch(plant: Plant[Any], cfg: dict[str, Any], swingup: str | None = None) -> Any:
    """The switch rule of a ``switch`` section.

    ``swingup`` names the controller it hands over from (its own default levels,
    :data:`hppo.controllers.switching.SWINGUP_LEVELSET`).
    """
    from hppo.controllers.switching import make_switch

    cfg = dict(cfg)
    kind = cfg.pop("kind")
    return wrap("switch", make_switch, kind, plant, swingup, **given(cfg, drop=()))


def build_energy(plant: Plant[Any], d: dict[str, Any]) -> Controller:
    """The energy swing-up of ``plant`` (its class by plant name), then the balancer."""
    from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
    from hppo.controllers.energy import CartPoleEnergySwingUp
    from hppo.controllers.pendubot_energy import PendubotEnergySwingUp
    from hppo.controllers.switched import SwitchedController

    #: the energy swing-up of each plant, by plant name
    swingups: dict[str, type[Controller]] = {
        "cartpole": CartPoleEnergySwingUp,
        "acrobot": AcrobotEnergySwingUp,
        "pendubot": PendubotEnergySwingUp,
    }

    swing_cls = swingups.get(plant.name)
    if swing_cls is None:
        raise ConfigError(
            f"controller energy: no energy swing-up for the {plant.name}; there is one for "
            f"{sorted(swingups)} (or train one: controller=hybrid)"
        )
    swingup = wrap("controller.gains", swing_cls, plant, **d.get("gains", {}))
    balancer = build_balancer(plant, d["balancer"], swingup="energy")
    rule = build_switch(plant, d["switch"], swingup="energy")
    return SwitchedController(plant, swingup, balancer, rule)


# ----------------------------------------------------------------- the registry's lines


register_controller("ppo", schema=PPOControllerConfig, swings_up=True, learned=True,
                    actions=("continuous", "discrete"))  # fmt: skip
register_controller("smc", schema=SMCConfig, build=build_balancer)
register_controller("hybrid", schema=HybridConfig, swings_up=True, learned=True,
                    actions=("continuous", "discrete"))  # fmt: skip
register_controller("lqr", schema=LQRConfig, build=build_balancer)
register_controller("energy", schema=EnergyConfig, build=build_energy, swings_up=True)
