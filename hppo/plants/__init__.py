"""Plants: pure, batched physics (numpy, with the integration step compiled by numba)."""

from __future__ import annotations

from typing import Any

from hppo.plants.acrobot import PRESETS as ACROBOT_PRESETS
from hppo.plants.acrobot import Acrobot, AcrobotParams
from hppo.plants.base import Plant, PlantParams, wrap_angle
from hppo.plants.cartpole import PRESETS as CARTPOLE_PRESETS
from hppo.plants.cartpole import CartPole, CartPoleParams
from hppo.plants.pendubot import PRESETS as PENDUBOT_PRESETS
from hppo.plants.pendubot import Pendubot

PLANTS: dict[str, type[Plant[Any]]] = {"cartpole": CartPole, "acrobot": Acrobot,
                                       "pendubot": Pendubot}  # fmt: skip
PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "cartpole": CARTPOLE_PRESETS,
    "acrobot": ACROBOT_PRESETS,
    "pendubot": PENDUBOT_PRESETS,
}


def make_plant(name: str, preset: str | None = None, **overrides: Any) -> Plant[Any]:
    """Build a plant by name and preset, e.g. ``make_plant("acrobot", "spong1994")``.

    ``preset`` None: the plant's ``default_preset`` (``paper``; the pendubot's ``realaigym``).
    """
    if name not in PLANTS:
        raise ValueError(f"unknown plant {name!r}; choose one of {sorted(PLANTS)}")
    cls: Any = PLANTS[name]
    return cls.from_preset(cls.default_preset if preset is None else preset, **overrides)  # type: ignore[no-any-return]


__all__ = [
    "PLANTS",
    "PRESETS",
    "Acrobot",
    "AcrobotParams",
    "CartPole",
    "CartPoleParams",
    "Pendubot",
    "Plant",
    "PlantParams",
    "make_plant",
    "wrap_angle",
]
