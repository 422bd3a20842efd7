"""The true plant (the ``params`` hook): the simulated plant differs from the controller's model.

:class:`ParamMismatch` scales masses, lengths and inertias (each episode its own scales)
and adds friction; :class:`TrueParams` sets parameter fields to given values, one or one
per row (RealAIGym's model test).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.common import _levels, _per_row, _plain, _uniform_rows
from hppo.plants.acrobot import (
    REALAIGYM_MODEL_PARAMETERS,
    AcrobotParams,
    realaigym_change,
    realaigym_ranges,
    realaigym_value,
)
from hppo.plants.base import Plant, PlantParams
from hppo.types import FloatArray
from hppo.validation import require

_MASS_FIELDS = ("cart_mass", "pole_mass", "link_mass_1", "link_mass_2")
_LENGTH_FIELDS = ("pole_length", "link_length_1", "link_length_2", "link_com_1", "link_com_2")
_INERTIA_FIELDS = ("pole_inertia", "link_inertia_1", "link_inertia_2")
_FRICTION_FIELDS = ("cart_friction", "pole_friction", "joint_friction_1", "joint_friction_2")


class ParamMismatch(Disturbance):
    """The simulated plant differs from the controller's model.

    Masses are scaled by ``s_m``, lengths by ``s_l`` and inertias by
    ``s_m s_l^2``; with ``random=True`` each episode draws ``s_m, s_l``
    uniformly in ``[1 - error, 1 + error]`` from its own generator, otherwise
    ``s_m = s_l = 1 + error``.  ``friction`` adds viscous friction to every
    joint (and the cart) of the true plant [N m s/rad or N s/m].  ``model_draws``
    (acrobot and pendubot): the probability that an episode is instead one run of
    RealAIGym's model test at a level of its own (the nominal plant with one of
    :data:`~hppo.plants.acrobot.REALAIGYM_MODEL_PARAMETERS`, or of
    ``model_parameters``, drawn uniformly in its range), so a policy trains over that
    test's distribution, not its levels.
    """

    name: ClassVar[str] = "param_mismatch"

    def __init__(self, error: float = 0.1, random: bool = True, friction: float = 0.02,
                 model_draws: float = 0.0,
                 model_parameters: Sequence[str] = REALAIGYM_MODEL_PARAMETERS) -> None:  # fmt: skip
        super().__init__()
        require(0 <= error < 1, f"param_mismatch.error must be in [0, 1), got {error}")
        require(friction >= 0, f"param_mismatch.friction must be >= 0, got {friction}")
        require(0 <= model_draws <= 1,
                f"param_mismatch.model_draws is a probability in [0, 1], "
                f"got {model_draws}")  # fmt: skip
        self.error = float(error)
        self.random = bool(random)
        self.friction = float(friction)
        unknown = sorted(set(model_parameters) - set(REALAIGYM_MODEL_PARAMETERS))
        require(len(model_parameters) > 0 and not unknown,
                f"param_mismatch.model_parameters: unknown {unknown or 'none given'}; choose "
                f"from {list(REALAIGYM_MODEL_PARAMETERS)}")  # fmt: skip
        self.model_draws = float(model_draws)
        self.model_parameters = tuple(str(k) for k in model_parameters)
        self._scales = np.ones((0, 2))
        #: per row: the model-test parameter drawn (its index, -1: none) and its value
        self._drawn = np.full(0, -1)
        self._value = np.zeros(0)
        self._params: PlantParams | None = None

    def bind(self, plant: Plant[Any], n: int) -> None:
        """Attach to ``plant`` for ``n`` rows, each with scales ``1 + error`` (1 if random).

        Raises
        ------
        ValueError
            ``model_draws`` on a plant that is not an acrobot or pendubot.
        """
        require(self.model_draws == 0 or isinstance(plant.params, AcrobotParams),
                f"param_mismatch.model_draws draws RealAIGym's model test, defined for the "
                f"acrobot and the pendubot, not {plant.name}; set it to 0")  # fmt: skip
        super().bind(plant, n)
        self._scales = np.full((n, 2), 1.0 + (0.0 if self.random else self.error))
        self._drawn = np.full(n, -1)
        self._value = np.zeros(n)
        self._params = None

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """New episodes in ``rows``: with ``random``, each draws its mass and length scales.

        With ``model_draws`` > 0 each then draws three more numbers: whether it is one of
        RealAIGym's model-test runs instead (with that probability), which parameter and
        its value, uniform in the test's range.
        """
        if self.random and len(rows):
            self._scales[rows] = 1.0 + self.error * _uniform_rows(rngs, 2)
            self._params = None
        if self.model_draws > 0 and len(rows):
            u = 0.5 * (_uniform_rows(rngs, 3) + 1.0)
            k = np.minimum((u[:, 1] * len(self.model_parameters)).astype(int),
                           len(self.model_parameters) - 1)  # fmt: skip
            self._drawn[rows] = np.where(u[:, 0] < self.model_draws, k, -1)
            self._value[rows] = u[:, 2]
            self._params = None
        return x0

    def params(self) -> PlantParams:
        """The nominal parameters scaled per row, plus the friction (cached until a new draw).

        A row with a model-test draw has the nominal parameters with that one changed.
        """
        if self._params is None:
            nominal = self._nominal().params
            drawn = self._drawn >= 0
            sm = np.where(drawn, 1.0, self._scales[:, 0])
            sl = np.where(drawn, 1.0, self._scales[:, 1])
            extra = np.where(drawn, 0.0, self.friction)
            changes: dict[str, Any] = {}
            for f in dataclasses.fields(nominal):
                v = getattr(nominal, f.name)
                if f.name in _MASS_FIELDS:
                    changes[f.name] = v * sm
                elif f.name in _LENGTH_FIELDS:
                    changes[f.name] = v * sl
                elif f.name in _INERTIA_FIELDS:
                    changes[f.name] = v * sm * sl**2
                elif f.name in _FRICTION_FIELDS:
                    changes[f.name] = v + extra
            ranges = realaigym_ranges()
            for i in np.unique(self._drawn[drawn]):
                rows = self._drawn == i
                name = self.model_parameters[i]
                lo, hi = ranges[name]
                value = realaigym_value(nominal, name, lo + (hi - lo) * self._value[rows])
                for field, column_value in realaigym_change(nominal, name, value).items():
                    column = np.array(np.broadcast_to(changes.get(field, getattr(nominal, field)),
                                                      drawn.shape), dtype=float)  # fmt: skip
                    column[rows] = column_value
                    changes[field] = column
            self._params = nominal.replace(**changes)
        return self._params

    def describe(self) -> dict[str, Any]:
        """Name, ``error``, ``random``, ``friction`` and ``model_draws``, for reports.

        ``model_parameters`` too when ``model_draws`` > 0.
        """
        out = {
            "disturbance": self.name,
            "error": self.error,
            "random": self.random,
            "friction": self.friction,
            "model_draws": self.model_draws,
        }
        if self.model_draws > 0:
            out["model_parameters"] = list(self.model_parameters)
        return out


class TrueParams(Disturbance):
    """The simulated plant has other parameters; the controller keeps the nominal model.

    ``values``: parameter fields and the true plant's values (one value, or one
    per row), e.g. ``{"joint_friction_1": -0.05}``.  RealAIGym's model test
    varies one parameter at a time this way.
    """

    name: ClassVar[str] = "true_params"

    def __init__(self, values: Mapping[str, Any] = MappingProxyType({})) -> None:
        super().__init__()
        self.values = {str(k): _levels(f"true_params.values.{k}", v, low=-np.inf)
                       for k, v in dict(values).items()}  # fmt: skip
        self._params: PlantParams | None = None

    def bind(self, plant: Plant[Any], n: int) -> None:
        """Attach to ``plant`` for ``n`` rows: its parameters with the given values.

        Raises
        ------
        ValueError
            For a name that is not one of the plant's parameter fields.
        """
        super().bind(plant, n)
        fields = {f.name for f in dataclasses.fields(plant.params)}
        unknown = sorted(set(self.values) - fields)
        require(not unknown, f"true_params.values: {unknown} are not {plant.name} parameters; "
                f"choose from {sorted(fields)}")  # fmt: skip
        changes = {k: _per_row(v, n, f"true_params.values.{k}") if v.ndim else float(v)
                   for k, v in self.values.items()}  # fmt: skip
        self._params = plant.params.replace(**changes)

    def params(self) -> PlantParams:
        """The nominal parameters with the given values; only after :meth:`bind`."""
        if self._params is None:
            raise RuntimeError("true_params used before bind(plant, n)")
        return self._params

    def describe(self) -> dict[str, Any]:
        """Name and the given values as plain data, for reports."""
        return {"disturbance": self.name, "values": {k: _plain(v) for k, v in self.values.items()}}
