"""The disturbance contract: hooks a batched simulation calls, each drawing from given generators.

A disturbance acts on the plant (initial state, true parameters, external
forces, the actuator) or on the measurement, never on controller code.  It
holds one row of state per batch row (delay buffers, per-episode parameters)
and draws only from the ``np.random.Generator`` of the row it acts on, so the
same seed gives the same disturbance and N copies equal N single runs.

Order within one control step of the simulation:

1. ``u = actuate(u_command, rngs, rows)`` — saturation, noise, delay, response
2. ``w = force(t)`` — generalised external force on the plant's coordinates
3. integrate the plant with ``params()`` (the *true* plant)
4. ``advanced(x, rows)`` — the true states the period ended in (a delay keeps them)
5. ``y = measure(x, rngs, rows)`` — what the controller sees; ``x`` is untouched

``rows`` are the batch rows the period runs in (None: every row); rows whose
episode has ended are not actuated, advanced or measured.

The same hooks run compiled, one row at a time (:mod:`hppo.disturbances.hooks`),
from the arrays :meth:`Disturbance.hook_fields` names: a scenario keeps its
per-row state (levels, buffers, profiles) in arrays bound once in :meth:`bind`
and changed in place afterwards, so that either path can run any period.

A scenario's size (a noise's standard deviation, a delay, a parameter's value)
may be one value for every row or one per row, so that one batch runs every
level of a robustness test (:mod:`hppo.evaluation.protocol`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

import numpy as np

from hppo.plants.base import Plant, PlantParams
from hppo.types import FloatArray

Rngs = Sequence[np.random.Generator]


class Disturbance:
    """No disturbance; the base of all others (every hook is the identity)."""

    name: ClassVar[str] = "none"

    def __init__(self) -> None:
        self.plant: Plant[Any] | None = None
        self.n = 0

    def bind(self, plant: Plant[Any], n: int) -> None:
        """Attach to the nominal ``plant`` (the controller's model) for ``n`` batch rows."""
        self.plant = plant
        self.n = n

    def _nominal(self) -> Plant[Any]:
        if self.plant is None:
            raise RuntimeError(f"disturbance {self.name!r} used before bind(plant, n)")
        return self.plant

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """New episodes start in ``rows`` from ``x0`` (len(rows), 4); return the start states.

        ``rngs[k]`` is the generator of row ``rows[k]``.
        """
        return x0

    def params(self) -> PlantParams:
        """The true plant's parameters (scalars, or one value per row)."""
        return self._nominal().params

    def force(self, t: FloatArray) -> FloatArray | None:
        """Generalised external force (n, 2) at times ``t`` (n,) [s], or None."""
        return None

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """The input the plant receives, from the commanded ``u`` (k, 1) of ``rows``.

        ``rows`` None: every row; ``rngs[j]`` is the generator of the ``j``-th of them.
        """
        return u

    def advanced(self, x: FloatArray, rows: np.ndarray | None = None) -> None:
        """A control period ended with true states ``x`` in ``rows`` (None: every row)."""

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """What the sensors report of the true states ``x`` of ``rows`` (None: every row).

        Never modifies ``x``.
        """
        return x

    def measurement_std(self) -> FloatArray | None:
        """Standard deviation (4,) of the noise :meth:`measure` adds per channel, if it adds any.

        An estimator is designed with it (:class:`hppo.estimation.KalmanFilter`).
        """
        return None

    #: the hooks a simulation calls, in the order of the module docstring
    HOOKS: ClassVar[tuple[str, ...]] = (
        "reset_rows", "params", "force", "actuate", "advanced", "measure",
    )  # fmt: skip

    def hook_fields(self) -> dict[str, Any] | None:
        """What this scenario puts into the compiled hooks' record, or None (Python only).

        The record is :class:`hppo.disturbances.hooks.Hooks`: its arrays by field name, and
        the ops it adds under ``actuate`` / ``measure`` (lists, in its order of
        application); None if its hooks exist in Python only.  The identity hooks put
        nothing.
        """
        return None if self.overridden_hooks() - {"reset_rows", "params"} else {}

    def compiled_fields(self) -> dict[str, Any] | None:
        """:meth:`hook_fields`, unless a subclass changed a per-period hook below it: None.

        None when a subclass changed a per-period hook below the class that defines them
        (its compiled form would then not be its hooks).
        """
        cls = type(self)
        owner = next(c for c in cls.__mro__ if "hook_fields" in vars(c))
        period_hooks = ("force", "actuate", "advanced", "measure")
        if any(getattr(cls, h) is not getattr(owner, h) for h in period_hooks):
            return None
        return self.hook_fields()

    def overridden_hooks(self) -> frozenset[str]:
        """The hooks this disturbance changes (the others are the identity of :class:`Disturbance`).

        A batch may skip the identity hooks (a compiled step does).
        """
        cls = type(self)
        return frozenset(h for h in self.HOOKS if getattr(cls, h) is not getattr(Disturbance, h))

    def describe(self) -> dict[str, Any]:
        """The disturbance as plain data, for reports: its name (subclasses: and settings)."""
        return {"disturbance": self.name}
