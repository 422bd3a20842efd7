"""The plant model an exported controller predicts with: numpy only, one state at a time.

The equations of motion are the simulation's own, :mod:`hppo.plants.equations` (plain
Python, which :mod:`hppo.plants.kernels` compiles), with the parameters checked and
ordered by the plant's parameter dataclass and the acrobot's mass matrix from
:func:`hppo.plants.acrobot.mass_entries`; none of these import numba.  Here: their
integration for a single state (classical RK4 or explicit Euler over ``substeps`` equal
steps, angles wrapped to (-pi, pi] after each period, rates clipped when the plant has a
velocity limit, as :func:`hppo.plants.kernels.advance`), the energy, the observation and
the errors the controllers use (``tests/deploy/test_model.py`` holds each equal to
hppo's).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from hppo.plants import equations
from hppo.plants.acrobot import AcrobotParams, mass_entries
from hppo.plants.base import PlantParams
from hppo.plants.cartpole import CartPoleParams

TWO_PI = 2.0 * math.pi
#: what the model's (and a law's) float arithmetic raises where it fails: an overflow,
#: a zero divisor, math's domain errors (``math.sin(inf)``); hppo.deploy's estimator
#: restarts from the measurement, its step gives the input 0
ARITHMETIC = (ArithmeticError, ValueError)
#: each plant's parameters and equations of motion
PLANTS: dict[str, tuple[type[PlantParams], Callable[..., tuple[float, ...]]]] = {
    "cartpole": (CartPoleParams, equations.cartpole),
    "acrobot": (AcrobotParams, equations.acrobot),
    "pendubot": (AcrobotParams, equations.pendubot),
}


def wrap(a: float) -> float:
    """Wrap to (-pi, pi], as :func:`hppo.plants.base.wrap_angle`."""
    return math.pi - float(np.mod(math.pi - a, TWO_PI))


class Model:
    """A plant model from ``controller.json``'s ``plant`` section."""

    def __init__(self, spec: Mapping[str, Any]) -> None:
        self.name = str(spec["name"])
        if self.name not in PLANTS:
            raise ValueError(f"unknown plant {self.name!r} in controller.json")
        cls, self._equations = PLANTS[self.name]
        self.p = {str(k): float(v) for k, v in dict(spec["params"]).items()}
        fields = [f.name for f in dataclasses.fields(cls)]
        if sorted(self.p) != sorted(fields):
            raise ValueError(f"controller.json: the {self.name}'s params must be {fields}, "
                             f"got {sorted(self.p)}")  # fmt: skip
        self.params = cls(**self.p)
        #: the parameters in field order, as :mod:`hppo.plants.equations` takes them
        self.row = tuple(self.p[k] for k in fields)
        self.dt = float(spec["dt"])
        self.substeps = int(spec["substeps"])
        self.euler = spec["integrator"] == "euler"
        self.input_limit = float(spec["input_limit"])
        vlim = spec.get("velocity_limit")
        self.velocity_limit = None if vlim is None else (float(vlim[0]), float(vlim[1]))
        self.upright = np.asarray(spec["upright"], dtype=np.float64)
        self.angle_index = tuple(int(i) for i in spec["angle_index"])

    # -- equations ---------------------------------------------------------------------
    def f(self, s: tuple[float, ...], u: float,
          w: tuple[float, float] = (0.0, 0.0)) -> tuple[float, ...]:  # fmt: skip
        """``dx/dt`` at state ``s`` with input ``u`` and generalised forces ``w`` (none)."""
        return self._equations(*s, u, w[0], w[1], *self.row)

    # -- one control period --------------------------------------------------------------
    def step(self, x: np.ndarray, u: float,
             w: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:  # fmt: skip
        """The state one control period after ``x`` with ``u`` and the forces ``w`` held."""
        s = tuple(float(v) for v in x)
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            a = self.f(s, u, w)
            if self.euler:
                s = tuple(si + h * ai for si, ai in zip(s, a))
                continue
            h2, h6 = h / 2.0, h / 6.0
            b = self.f(tuple(si + h2 * ai for si, ai in zip(s, a)), u, w)
            c = self.f(tuple(si + h2 * bi for si, bi in zip(s, b)), u, w)
            d = self.f(tuple(si + h * ci for si, ci in zip(s, c)), u, w)
            s = tuple(si + h6 * (ai + 2 * bi + 2 * ci + di)
                      for si, ai, bi, ci, di in zip(s, a, b, c, d))  # fmt: skip
        out = list(s)
        rates = (1, 3) if self.name == "cartpole" else (2, 3)
        for i in self.angle_index:
            out[i] = wrap(out[i])
        if self.velocity_limit is not None:
            for r, lim in zip(rates, self.velocity_limit):
                out[r] = min(max(out[r], -lim), lim)
        return np.asarray(out, dtype=np.float64)

    def derivatives(self, x: np.ndarray, u: float) -> np.ndarray:
        """``dx/dt`` (4,) at state ``x`` with input ``u`` [N or N m] (no external force)."""
        return np.asarray(self.f(tuple(float(v) for v in x), u), dtype=np.float64)

    # -- energies (the swing-up's) ---------------------------------------------------------
    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """The acrobot's ``M(theta)`` (:meth:`hppo.plants.acrobot.Acrobot.mass_matrix`)."""
        assert isinstance(self.params, AcrobotParams)
        m11, m12, m22 = mass_entries(self.params, math.cos(float(x[1])))
        return np.array([[m11, m12], [m12, m22]])

    def energy(self, x: np.ndarray) -> float:
        """The acrobot's total energy [J] (:meth:`hppo.plants.acrobot.Acrobot.energy`)."""
        p = self.p
        qd = np.asarray(x[2:4], dtype=np.float64)
        kin = 0.5 * float(qd @ self.mass_matrix(x) @ qd)
        pot = -p["gravity"] * ((p["link_mass_1"] * p["link_com_1"] + p["link_mass_2"]
                                * p["link_length_1"]) * math.cos(float(x[0]))
                               + p["link_mass_2"] * p["link_com_2"]
                               * math.cos(float(x[0]) + float(x[1])))  # fmt: skip
        return kin + pot

    # -- what the controller sees -----------------------------------------------------------
    def observe(self, x: np.ndarray, bound: float = 1e6) -> np.ndarray:
        """Observation float32 (angles as cos, sin), as :func:`hppo.plants.kernels.observe`."""

        def clip(v: float) -> float:
            return min(max(float(v), -bound), bound)

        if self.name == "cartpole":
            vals = [clip(x[0]), clip(x[1]), math.cos(x[2]), math.sin(x[2]), clip(x[3])]
        else:
            vals = [math.cos(x[0]), math.sin(x[0]), math.cos(x[1]), math.sin(x[1]), clip(x[2]),
                    clip(x[3])]  # fmt: skip
        return np.asarray(vals, dtype=np.float32)

    def state_from_obs(self, obs: np.ndarray) -> np.ndarray:
        """Invert :meth:`observe` (float64 of the float32 observation)."""
        o = np.asarray(obs, dtype=np.float64)
        if self.name == "cartpole":
            return np.array([o[0], o[1], math.atan2(o[3], o[2]), o[4]])
        return np.array([math.atan2(o[1], o[0]), math.atan2(o[3], o[2]), o[4], o[5]])

    def error(self, x: np.ndarray) -> np.ndarray:
        """``x - upright`` with the angles wrapped (:func:`hppo.controllers.errors.state_error`)."""
        e = np.asarray(x, dtype=np.float64) - self.upright
        for i in self.angle_index:
            e[i] = wrap(e[i])
        return e

    def verticality(self, x: np.ndarray) -> float:
        """How upright the pendulum is: 1 upright, -1 hanging (as ``Plant.verticality``)."""
        if self.name == "cartpole":
            return -math.cos(float(x[2]))
        return (-math.cos(float(x[0])) - math.cos(float(x[0]) + float(x[1]))) / 2.0
