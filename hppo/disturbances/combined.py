"""Several scenarios at once, and the parts a plant's preset adds to ``disturbance=robust``.

:class:`Combined` runs every hook of its parts in their order (the forces summed, the
independent noises' standard deviations added in quadrature); :func:`preset_parts` merges
:data:`ROBUST_PRESET_PARTS` into a combined disturbance's components.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.plants.base import Plant, PlantParams
from hppo.types import FloatArray
from hppo.validation import require

#: what ``disturbance=robust`` (a ``combined`` with ``preset_parts: true``) adds per (plant,
#: preset) to its random start, parameter mismatch and sensor noise: components it lacks are
#: added, and fields a component leaves null take these values (:func:`preset_parts`).
#: ``realaigym``: the kinds of disturbance of RealAIGym's robustness protocol
#: (:mod:`hppo.evaluation.protocol`), each episode drawing its own level, so the policy
#: is trained on what it is scored on; the other presets add nothing.
ROBUST_PRESET_PARTS: dict[tuple[str, str], dict[str, dict[str, Any]]] = {
    ("acrobot", "realaigym"): {
        "torque_response": {"k_range": [0.3, 2.0]},
        "torque_noise": {"std_range": [0.0, 0.8]},
        "pulses": {"horizon": 20.0},
        "measurement_delay": {"delay_range": [0.0, 0.03]},
    },
    # RealAIGym's pendubot board has the same protocol (its torque on the shoulder)
    ("pendubot", "realaigym"): {
        "torque_response": {"k_range": [0.3, 2.0]},
        "torque_noise": {"std_range": [0.0, 0.8]},
        "pulses": {"horizon": 20.0},
        "measurement_delay": {"delay_range": [0.0, 0.03]},
    },
}


def preset_parts(plant: Plant[Any], parts: dict[str, dict[str, Any]],
                 order: list[str]) -> dict[str, dict[str, Any]]:  # fmt: skip
    """``parts`` of a combined disturbance with the plant's :data:`ROBUST_PRESET_PARTS`.

    Merged in: a component given keeps every field it sets; in the order ``order`` (the
    components' order of application).
    """
    extra = ROBUST_PRESET_PARTS.get((plant.name, str(plant.preset)), {})
    unknown = sorted(set(parts) - set(order))
    require(not unknown, f"combined: unknown component(s) {unknown}")
    merged = {k: {**extra.get(k, {}), **parts[k]} if k in parts else dict(extra[k])
              for k in order if k in parts or k in extra}  # fmt: skip
    return merged


class Combined(Disturbance):
    """Several disturbances at once, applied in the order given."""

    name: ClassVar[str] = "combined"

    def __init__(self, parts: list[Disturbance]) -> None:
        super().__init__()
        require(len(parts) > 0, "combined needs at least one component")
        changing = [p.name for p in parts if "params" in p.overridden_hooks()]
        require(len(changing) <= 1,
                "combined may hold at most one scenario that changes the plant, "
                f"got {changing}")  # fmt: skip
        self.parts = parts

    def bind(self, plant: Plant[Any], n: int) -> None:
        """Attach itself and every part to ``plant`` for ``n`` rows."""
        super().bind(plant, n)
        for p in self.parts:
            p.bind(plant, n)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """Every part's ``reset_rows`` in order, each from the start states of the one before."""
        for p in self.parts:
            x0 = p.reset_rows(rows, x0, rngs)
        return x0

    def params(self) -> PlantParams:
        """The parameters of the part that changes the plant (at most one does), else nominal."""
        for p in self.parts:
            if "params" in p.overridden_hooks():
                return p.params()
        return self._nominal().params

    def force(self, t: FloatArray) -> FloatArray | None:
        """The parts' generalised forces summed, or None if no part pushes."""
        ws = [w for w in (p.force(t) for p in self.parts) if w is not None]
        return sum(ws[1:], ws[0]) if ws else None

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """Every part's ``actuate`` in order, each on the input the one before returned."""
        for p in self.parts:
            u = p.actuate(u, rngs, rows)
        return u

    def advanced(self, x: FloatArray, rows: np.ndarray | None = None) -> None:
        """Every part's ``advanced`` in order."""
        for p in self.parts:
            p.advanced(x, rows)

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """Every part's ``measure`` in order, each on the measurement the one before returned."""
        for p in self.parts:
            x = p.measure(x, rngs, rows)
        return x

    def measurement_std(self) -> FloatArray | None:
        """The parts' noise standard deviations added in quadrature (independent), or None."""
        stds = [s for s in (p.measurement_std() for p in self.parts) if s is not None]
        return np.sqrt(sum(s**2 for s in stds)) if stds else None  # independent noises add

    def describe(self) -> dict[str, Any]:
        """Name and each part's description, in order, as plain data for reports."""
        return {"disturbance": self.name, "parts": [p.describe() for p in self.parts]}
