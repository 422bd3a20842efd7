"""The start (the ``reset_rows`` hook): where each episode begins.

:class:`RandomInit` spreads the task's start uniformly over every state channel.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.common import _channel_vector, _per_kind, _uniform_rows
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import require


class RandomInit(Disturbance):
    """Random start: uniform perturbations of every state channel around the task's start.

    Half-widths by channel kind: ``angle`` [rad], ``rate`` [rad/s],
    ``position`` [m], ``velocity`` [m/s].
    """

    name: ClassVar[str] = "random_init"

    def __init__(
        self, angle: float = 0.3, rate: float = 0.5, position: float = 0.5, velocity: float = 0.3
    ) -> None:
        super().__init__()
        for k, v in {"angle": angle, "rate": rate, "position": position,
                     "velocity": velocity}.items():  # fmt: skip
            require(np.isfinite(v) and v >= 0, f"random_init.{k} must be >= 0, got {v}")
        self.spreads = (float(angle), float(rate), float(position), float(velocity))
        self.spread = np.zeros(4)

    def bind(self, plant: Plant[Any], n: int) -> None:
        """Attach to ``plant`` for ``n`` rows: the half-width of each of its state channels."""
        super().bind(plant, n)
        self.spread = _channel_vector(plant, *self.spreads)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """``x0`` plus a uniform draw in ``[-spread, spread]`` per channel (its row's generator)."""
        return x0 + _uniform_rows(rngs, 4) * self.spread

    def describe(self) -> dict[str, Any]:
        """Name and the half-widths by channel kind (the plant's kinds once bound), for reports."""
        names = ("angle", "rate", "position", "velocity")
        return {"disturbance": self.name, **_per_kind(self.plant, names, self.spreads)}
