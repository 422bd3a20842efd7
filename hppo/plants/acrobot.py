"""Acrobot: two links, a passive shoulder and a torque at the elbow (Spong's model).

State ``(theta1, theta2, theta1_dot, theta2_dot)``; ``theta1 = 0`` hangs down,
``theta2`` is the elbow angle relative to link 1, counter-clockwise positive;
upright is ``(pi, 0)``.  With ``I_i`` the inertia of link ``i`` about its own
centre of mass,

.. math::

    M(\\theta)\\ddot\\theta + C(\\theta, \\dot\\theta)\\dot\\theta + G(\\theta)
        = (w_1 - b_1\\dot\\theta_1,\\; \\tau + w_2 - b_2\\dot\\theta_2)

    M_{11} = I_1 + I_2 + m_1 l_{c1}^2 + m_2 (l_1^2 + l_{c2}^2 + 2 l_1 l_{c2}\\cos\\theta_2)

    M_{12} = I_2 + m_2 (l_{c2}^2 + l_1 l_{c2}\\cos\\theta_2),\\quad
    M_{22} = I_2 + m_2 l_{c2}^2

The paper prints ``M22 = I2`` (and ``M12`` without ``m2 lc2^2``), which holds
only if ``I2`` were taken about the elbow; we take ``I`` about the centre of
mass as Spong and Gymnasium do (tested against Acrobot-v1).
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from hppo.plants import kernels
from hppo.plants.base import Plant, PlantParams, nonnegative, positive
from hppo.types import FloatArray, FloatLike


@dataclasses.dataclass(frozen=True)
class AcrobotParams(PlantParams):
    """Physical parameters of the acrobot (SI units)."""

    link_mass_1: FloatLike = dataclasses.field(default=1.0, metadata=positive("kg"))
    link_mass_2: FloatLike = dataclasses.field(default=1.0, metadata=positive("kg"))
    link_length_1: FloatLike = dataclasses.field(default=0.5, metadata=positive("m"))
    link_length_2: FloatLike = dataclasses.field(default=0.5, metadata=positive("m"))
    #: distance from the shoulder to link 1's centre of mass [m]
    link_com_1: FloatLike = dataclasses.field(default=0.25, metadata=positive("m"))
    #: distance from the elbow to link 2's centre of mass [m]
    link_com_2: FloatLike = dataclasses.field(default=0.25, metadata=positive("m"))
    #: moments of inertia about each link's centre of mass [kg m^2]
    link_inertia_1: FloatLike = dataclasses.field(default=0.1667, metadata=nonnegative("kg m^2"))
    link_inertia_2: FloatLike = dataclasses.field(default=0.1667, metadata=nonnegative("kg m^2"))
    gravity: FloatLike = dataclasses.field(default=9.8, metadata=positive("m/s^2"))
    #: viscous friction of the shoulder and elbow joints [N m s/rad]
    joint_friction_1: FloatLike = dataclasses.field(default=0.0, metadata=nonnegative("N m s/rad"))
    joint_friction_2: FloatLike = dataclasses.field(default=0.0, metadata=nonnegative("N m s/rad"))


PRESETS: dict[str, dict[str, Any]] = {
    "paper": {
        "params": AcrobotParams(),
        "dt": 0.01,
        "integrator": "rk4",
        "input_limit": 10.0,
    },
    "gymnasium": {
        "params": AcrobotParams(
            link_length_1=1.0,
            link_length_2=1.0,
            link_com_1=0.5,
            link_com_2=0.5,
            link_inertia_1=1.0,
            link_inertia_2=1.0,
        ),
        "dt": 0.2,
        "integrator": "rk4",
        "input_limit": 1.0,
        "velocity_limit": (4 * np.pi, 9 * np.pi),
    },
    "spong1994": {
        "params": AcrobotParams(
            link_length_1=1.0,
            link_length_2=2.0,
            link_com_1=0.5,
            link_com_2=1.0,
            link_inertia_1=0.083,
            link_inertia_2=0.33,
            gravity=9.81,
            joint_friction_1=0.1,
            joint_friction_2=0.1,
        ),
        "dt": 0.01,
        "integrator": "rk4",
        "input_limit": 20.0,
    },
}


class Acrobot(Plant[AcrobotParams]):
    """Acrobot plant with torque limit and integration settings.

    Examples
    --------
    >>> plant = Acrobot.from_preset("spong1994")
    >>> float(plant.verticality(plant.upright)[0])
    1.0
    """

    kernel: ClassVar[int] = kernels.ACROBOT
    name: ClassVar[str] = "acrobot"
    state_names: ClassVar[tuple[str, ...]] = ("theta1", "theta2", "theta1_dot", "theta2_dot")
    angle_index: ClassVar[tuple[int, ...]] = (0, 1)
    rate_index: ClassVar[tuple[int, ...]] = (2, 3)
    input_name: ClassVar[str] = "torque"
    input_unit: ClassVar[str] = "N m"
    obs_names: ClassVar[tuple[str, ...]] = (
        "cos_theta1",
        "sin_theta1",
        "cos_theta2",
        "sin_theta2",
        "theta1_dot",
        "theta2_dot",
    )

    @classmethod
    def from_preset(cls, preset: str = "paper", **overrides: Any) -> Acrobot:
        """Build from a named preset; ``overrides`` may set settings or parameter fields."""
        if preset not in PRESETS:
            raise ValueError(f"unknown acrobot preset {preset!r}; choose one of {sorted(PRESETS)}")
        spec = dict(PRESETS[preset])
        params: AcrobotParams = spec.pop("params")
        fields = {f.name for f in dataclasses.fields(AcrobotParams)}
        pchanges = {k: v for k, v in overrides.items() if k in fields}
        spec.update({k: v for k, v in overrides.items() if k not in fields})
        return cls(params.replace(**pchanges), preset=preset, **spec)

    def mass_matrix(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        """Inertia matrices ``M(theta)``, shape (n, 2, 2)."""
        p = self.params if params is None else params
        c2 = np.cos(np.atleast_2d(x)[:, 1])
        m2, l1, lc2 = p.link_mass_2, p.link_length_1, p.link_com_2
        m11 = (
            p.link_inertia_1
            + p.link_inertia_2
            + p.link_mass_1 * p.link_com_1**2
            + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2)
        )
        m12 = p.link_inertia_2 + m2 * (lc2**2 + l1 * lc2 * c2)
        m22 = np.broadcast_to(p.link_inertia_2 + m2 * lc2**2, m11.shape)
        return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)

    def potential(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        p = self.params if params is None else params
        x = np.atleast_2d(x)
        return -p.gravity * (  # type: ignore[no-any-return]
            (p.link_mass_1 * p.link_com_1 + p.link_mass_2 * p.link_length_1) * np.cos(x[:, 0])
            + p.link_mass_2 * p.link_com_2 * np.cos(x[:, 0] + x[:, 1])
        )

    def energy(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        x = np.atleast_2d(x)
        q_dot = x[:, 2:4]
        M = self.mass_matrix(x, params)
        kin = 0.5 * np.einsum("ni,nij,nj->n", q_dot, M, q_dot)
        return kin + self.potential(x, params)  # type: ignore[no-any-return]

    def momentum(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        """Generalised momenta ``M(theta) theta_dot``, shape (n, 2)."""
        x = np.atleast_2d(x)
        return np.einsum("nij,nj->ni", self.mass_matrix(x, params), x[:, 2:4])  # type: ignore[no-any-return]

    def equilibria(self) -> dict[str, FloatArray]:
        return {
            "hanging": np.array([0.0, 0.0, 0.0, 0.0]),
            "upright": np.array([np.pi, 0.0, 0.0, 0.0]),
            "down_up": np.array([0.0, np.pi, 0.0, 0.0]),
            "up_down": np.array([np.pi, np.pi, 0.0, 0.0]),
        }

    def linearize(
        self, x0: FloatArray | str = "upright", params: AcrobotParams | None = None
    ) -> tuple[FloatArray, FloatArray]:
        p = self.params if params is None else params
        if isinstance(x0, str):
            x0 = self.equilibria()[x0]
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape != (4,) or np.any(np.abs(np.sin(x0[:2])) > 1e-12) or np.any(x0[2:] != 0):
            raise ValueError(
                "acrobot linearize needs an equilibrium x0 = (k*pi, k*pi, 0, 0) of shape (4,), "
                f"got {x0}"
            )
        M = self.mass_matrix(x0, p)[0]
        Minv = np.linalg.inv(M)
        g = p.gravity
        c1, c12 = np.cos(x0[0]), np.cos(x0[0] + x0[1])
        a = p.link_mass_2 * p.link_com_2 * g * c12
        dG = np.array(
            [
                [(p.link_mass_1 * p.link_com_1 + p.link_mass_2 * p.link_length_1) * g * c1 + a, a],
                [a, a],
            ]
        )
        D = np.diag([p.joint_friction_1, p.joint_friction_2]).astype(float)
        A = np.zeros((4, 4))
        A[0:2, 2:4] = np.eye(2)
        A[2:4, 0:2] = -Minv @ dG
        A[2:4, 2:4] = -Minv @ D
        B = np.zeros((4, 1))
        B[2:4, 0] = Minv @ np.array([0.0, 1.0])
        return A, B

    def angle_errors(self, x: FloatArray) -> FloatArray:
        return self._errors_and_verticality(x)[0][:, :2]

    def verticality(self, x: FloatArray) -> FloatArray:
        """Paper eq. 14 with the sign fixed: ``(-cos th1 - cos(th1 + th2)) / 2``."""
        return self._errors_and_verticality(x)[1]

    def observe(self, x: FloatArray) -> FloatArray:
        x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
        return kernels.observe(self.kernel, x, np.inf)  # type: ignore[no-any-return]

    def state_from_obs(self, obs: FloatArray) -> FloatArray:
        o = np.atleast_2d(np.asarray(obs, dtype=np.float64))
        return np.stack(
            [np.arctan2(o[:, 1], o[:, 0]), np.arctan2(o[:, 3], o[:, 2]), o[:, 4], o[:, 5]], axis=-1
        )
