"""The plant model an exported controller predicts with: numpy only, one state at a time.

The same equations and integration as :mod:`hppo.plants.kernels` (Spong's acrobot
with rotor inertia and smooth Coulomb friction, the cart-pole of
:mod:`hppo.plants.cartpole`; classical RK4 or explicit Euler over ``substeps``
equal steps, angles wrapped to (-pi, pi] after each period, rates clipped when
the plant has a velocity limit), written for a single state so that it needs
neither numba nor the rest of hppo.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

#: slope of the smooth Coulomb friction (as :data:`hppo.plants.kernels.COULOMB_SLOPE`)
COULOMB_SLOPE = 100.0
TWO_PI = 2.0 * math.pi


def wrap(a: float) -> float:
    """Wrap to (-pi, pi], as :func:`hppo.plants.base.wrap_angle`."""
    return math.pi - float(np.mod(math.pi - a, TWO_PI))


class Model:
    """A plant model from ``controller.json``'s ``plant`` section."""

    def __init__(self, spec: Mapping[str, Any]) -> None:
        self.name = str(spec["name"])
        if self.name not in ("acrobot", "cartpole"):
            raise ValueError(f"unknown plant {self.name!r} in controller.json")
        self.p = {str(k): float(v) for k, v in dict(spec["params"]).items()}
        self.dt = float(spec["dt"])
        self.substeps = int(spec["substeps"])
        self.euler = spec["integrator"] == "euler"
        self.input_limit = float(spec["input_limit"])
        vlim = spec.get("velocity_limit")
        self.velocity_limit = None if vlim is None else (float(vlim[0]), float(vlim[1]))
        self.upright = np.asarray(spec["upright"], dtype=np.float64)
        self.angle_index = tuple(int(i) for i in spec["angle_index"])

    # -- equations ---------------------------------------------------------------------
    def f(self, s: tuple[float, float, float, float], u: float) -> tuple[float, ...]:
        """``dx/dt`` at state ``s`` with input ``u``."""
        return self._acrobot(*s, u) if self.name == "acrobot" else self._cartpole(*s, u)

    def _cartpole(self, s0: float, s1: float, s2: float, s3: float, u: float) -> tuple[float, ...]:
        p = self.p
        mc, mp, length, inertia = (
            p["cart_mass"],
            p["pole_mass"],
            p["pole_length"],
            p["pole_inertia"],
        )
        g, bx, bth = p["gravity"], p["cart_friction"], p["pole_friction"]
        s, c = math.sin(s2), math.cos(s2)
        ml = mp * length
        m11 = mc + mp
        m12 = ml * c
        m22 = inertia + mp * length**2
        f1 = u - bx * s1 + ml * s3**2 * s
        f2 = -bth * s3 - ml * g * s
        det = m11 * m22 - m12 * m12
        return s1, (m22 * f1 - m12 * f2) / det, s3, (m11 * f2 - m12 * f1) / det

    def _acrobot(self, th1: float, th2: float, d1t: float, d2t: float,
                 u: float) -> tuple[float, ...]:  # fmt: skip
        p = self.p
        m1, m2, l1 = p["link_mass_1"], p["link_mass_2"], p["link_length_1"]
        lc1, lc2 = p["link_com_1"], p["link_com_2"]
        i1, i2, g = p["link_inertia_1"], p["link_inertia_2"], p["gravity"]
        b1, b2 = p["joint_friction_1"], p["joint_friction_2"]
        cf1, cf2 = p["coulomb_friction_1"], p["coulomb_friction_2"]
        ir, gr = p["motor_inertia"], p["gear_ratio"]
        fc1 = cf1 * math.atan(COULOMB_SLOPE * d1t) if cf1 != 0.0 else 0.0
        fc2 = cf2 * math.atan(COULOMB_SLOPE * d2t) if cf2 != 0.0 else 0.0
        tau1 = -b1 * d1t - fc1
        tau2 = u - b2 * d2t - fc2
        c2, s2 = math.cos(th2), math.sin(th2)
        h = m2 * l1 * lc2
        d1 = (
            m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2 + (1.0 + gr * gr) * ir
        )
        d2 = m2 * (lc2**2 + l1 * lc2 * c2) + i2 - gr * ir
        d22 = m2 * lc2**2 + i2 + gr * gr * ir
        phi2 = m2 * lc2 * g * math.sin(th1 + th2)
        phi1 = (-h * d2t**2 * s2 - 2 * h * d2t * d1t * s2
                + (m1 * lc1 + m2 * l1) * g * math.sin(th1) + phi2 - tau1)  # fmt: skip
        dd2 = (tau2 + d2 / d1 * phi1 - h * d1t**2 * s2 - phi2) / (d22 - d2**2 / d1)
        dd1 = -(d2 * dd2 + phi1) / d1
        return d1t, d2t, dd1, dd2

    # -- one control period --------------------------------------------------------------
    def step(self, x: np.ndarray, u: float) -> np.ndarray:
        """The state one control period after ``x`` with ``u`` held."""
        s = tuple(float(v) for v in x)
        h = self.dt / self.substeps
        for _ in range(self.substeps):
            a = self.f(s, u)  # type: ignore[arg-type]
            if self.euler:
                s = tuple(si + h * ai for si, ai in zip(s, a))
                continue
            h2, h6 = h / 2.0, h / 6.0
            b = self.f(tuple(si + h2 * ai for si, ai in zip(s, a)), u)  # type: ignore[arg-type]
            c = self.f(tuple(si + h2 * bi for si, bi in zip(s, b)), u)  # type: ignore[arg-type]
            d = self.f(tuple(si + h * ci for si, ci in zip(s, c)), u)  # type: ignore[arg-type]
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
        return np.asarray(self.f(tuple(float(v) for v in x), u), dtype=np.float64)  # type: ignore[arg-type]

    # -- energies (the swing-up's) ---------------------------------------------------------
    def mass_matrix(self, x: np.ndarray) -> np.ndarray:
        """The acrobot's ``M(theta)`` (:meth:`hppo.plants.acrobot.Acrobot.mass_matrix`)."""
        p = self.p
        c2 = math.cos(float(x[1]))
        m2, l1, lc2 = p["link_mass_2"], p["link_length_1"], p["link_com_2"]
        ir, gr = p["motor_inertia"], p["gear_ratio"]
        m11 = (p["link_inertia_1"] + p["link_inertia_2"] + p["link_mass_1"] * p["link_com_1"] ** 2
               + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2))  # fmt: skip
        m11 = m11 + (1.0 + gr * gr) * ir
        m12 = p["link_inertia_2"] + m2 * (lc2**2 + l1 * lc2 * c2) - gr * ir
        m22 = p["link_inertia_2"] + m2 * lc2**2 + gr * gr * ir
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
        if self.name == "cartpole":
            return -math.cos(float(x[2]))
        return (-math.cos(float(x[0])) - math.cos(float(x[0]) + float(x[1]))) / 2.0
