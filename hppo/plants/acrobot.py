r"""Acrobot: two links, a passive shoulder and a torque at the elbow (Spong's model).

State ``(theta1, theta2, theta1_dot, theta2_dot)``; ``theta1 = 0`` hangs down,
``theta2`` is the elbow angle relative to link 1, counter-clockwise positive;
upright is ``(pi, 0)``.  With ``I_i`` the inertia of link ``i`` about its own
centre of mass,

.. math::

    M(\theta)\ddot\theta + C(\theta, \dot\theta)\dot\theta + G(\theta)
        = (w_1 - F_1(\dot\theta_1),\; \tau + w_2 - F_2(\dot\theta_2))

    M_{11} = I_1 + I_2 + m_1 l_{c1}^2 + m_2 (l_1^2 + l_{c2}^2 + 2 l_1 l_{c2}\cos\theta_2)
        + (1 + g_r^2) I_r

    M_{12} = I_2 + m_2 (l_{c2}^2 + l_1 l_{c2}\cos\theta_2) - g_r I_r,\quad
    M_{22} = I_2 + m_2 l_{c2}^2 + g_r^2 I_r

    F_i(\dot\theta_i) = b_i \dot\theta_i + c_{f,i} \arctan(100\,\dot\theta_i)

The paper prints ``M22 = I2`` (and ``M12`` without ``m2 lc2^2``), which holds
only if ``I2`` were taken about the elbow; we take ``I`` about the centre of
mass as Spong and Gymnasium do (tested against Acrobot-v1).

The rotor inertia ``I_r`` (both motors, gear ratio ``g_r``) and the smooth
Coulomb friction ``c_f atan(100 qdot)`` are those of the RealAIGym
``double_pendulum`` package (``src/python/double_pendulum/model/plant.py``,
"UnderactuatedLecture" formulas); its inertias are about the joints, ours
about the centres of mass: :func:`inertia_about_com` converts, and
:attr:`AcrobotParams.link_inertia_pivot_1` / ``_2`` convert back.  With
``I_r = c_f = 0`` (the default) the equations are Spong's, bit for bit.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np

from hppo.plants import records
from hppo.plants.base import Plant, PlantParams, finite, nonnegative, positive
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
    #: moments of inertia about each link's centre of mass [kg m^2]; may be negative (a
    #: link's mass moved away from its centre of mass, as RealAIGym's robustness protocol
    #: does), as long as the mass matrix stays positive definite
    link_inertia_1: FloatLike = dataclasses.field(default=0.1667, metadata=finite("kg m^2"))
    link_inertia_2: FloatLike = dataclasses.field(default=0.1667, metadata=finite("kg m^2"))
    gravity: FloatLike = dataclasses.field(default=9.8, metadata=positive("m/s^2"))
    #: viscous friction of the shoulder and elbow joints [N m s/rad]; negative feeds energy in
    #: (RealAIGym's robustness protocol varies it from -0.1 to 0.1)
    joint_friction_1: FloatLike = dataclasses.field(default=0.0, metadata=finite("N m s/rad"))
    joint_friction_2: FloatLike = dataclasses.field(default=0.0, metadata=finite("N m s/rad"))
    #: Coulomb friction of the shoulder and elbow, ``cf atan(100 qdot)`` (-> ``cf pi/2``) [N m];
    #: negative as the viscous friction
    coulomb_friction_1: FloatLike = dataclasses.field(default=0.0, metadata=finite("N m"))
    coulomb_friction_2: FloatLike = dataclasses.field(default=0.0, metadata=finite("N m"))
    #: rotor inertia of each motor, before the gear [kg m^2]
    motor_inertia: FloatLike = dataclasses.field(default=0.0, metadata=nonnegative("kg m^2"))
    #: gear ratio of the motors (acts only with ``motor_inertia`` > 0)
    gear_ratio: FloatLike = dataclasses.field(default=6.0, metadata=positive("1"))

    def __post_init__(self) -> None:
        """Check the bounds, and that ``M(theta)`` is positive definite at every elbow angle."""
        super().__post_init__()
        # M(theta2) must be positive definite for every elbow angle.  M22 does not depend on
        # theta2 and det M = -b^2 c^2 + ... is concave in c = cos(theta2): both ends suffice
        dets = []
        for c in (-1.0, 1.0):
            m11, m12, m22 = mass_entries(self, c)
            dets.append(np.asarray(m11 * m22 - m12 * m12, dtype=np.float64))
        if np.any(np.asarray(m22) <= 0) or np.any(dets[0] <= 0) or np.any(dets[1] <= 0):
            raise ValueError(
                "AcrobotParams: the link inertias "
                f"(link_inertia_1={self.link_inertia_1!r}, link_inertia_2={self.link_inertia_2!r}"
                ", about the centres of mass) leave the mass matrix not positive definite; "
                "use larger inertias"
            )

    @property
    def link_inertia_pivot_1(self) -> FloatLike:
        """Moment of inertia of link 1 about the shoulder [kg m^2]."""
        return self.link_inertia_1 + self.link_mass_1 * self.link_com_1**2

    @property
    def link_inertia_pivot_2(self) -> FloatLike:
        """Moment of inertia of link 2 about the elbow [kg m^2]."""
        return self.link_inertia_2 + self.link_mass_2 * self.link_com_2**2


def mass_entries(p: AcrobotParams, c2: Any) -> tuple[Any, Any, Any]:
    """``M11, M12, M22`` of the acrobot's mass matrix at ``cos(theta2) = c2``.

    Rotor inertia included; ``c2`` and the parameters may be arrays.
    """
    m2, l1, lc2 = p.link_mass_2, p.link_length_1, p.link_com_2
    ir, gr = p.motor_inertia, p.gear_ratio
    m11 = (p.link_inertia_1 + p.link_inertia_2 + p.link_mass_1 * p.link_com_1**2
           + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + (1.0 + gr * gr) * ir)  # fmt: skip
    m12 = p.link_inertia_2 + m2 * (lc2**2 + l1 * lc2 * c2) - gr * ir
    m22 = p.link_inertia_2 + m2 * lc2**2 + gr * gr * ir
    return m11, m12, m22


def inertia_about_com(pivot_inertia: FloatLike, mass: FloatLike, com: FloatLike) -> FloatLike:
    """A link's moment of inertia about its centre of mass from the one about its joint.

    ``I_com = I_joint - m r^2`` (parallel axes), ``r`` the joint-to-centre-of-mass
    distance; the inverse of :attr:`AcrobotParams.link_inertia_pivot_1`.
    """
    return pivot_inertia - mass * com**2


#: RealAIGym's model test (robustness v2): the parameters it varies one at a time, in its
#: names and order (inertias about the joints)
REALAIGYM_MODEL_PARAMETERS: tuple[str, ...] = ("Ir", "m1r1", "I1", "b1", "cf1", "m2r2", "m2",
                                               "I2", "b2", "cf2")  # fmt: skip
#: the ones it scales (x their nominal value, :func:`realaigym_value`); the others it sets
REALAIGYM_RELATIVE: tuple[str, ...] = ("m1r1", "I1", "m2r2", "m2", "I2")
REALAIGYM_MODEL_SCALE = (0.75, 1.25)  #: the relative range of the scaled ones
REALAIGYM_MOTOR_INERTIA = (0.0, 1e-4)  #: [kg m^2]
REALAIGYM_VISCOUS_FRICTION = (-0.1, 0.1)  #: [N m s/rad]
REALAIGYM_COULOMB_FRICTION = (-0.2, 0.2)  #: [N m]


def realaigym_ranges(
    scale: tuple[float, float] = REALAIGYM_MODEL_SCALE,
    motor_inertia: tuple[float, float] = REALAIGYM_MOTOR_INERTIA,
    viscous: tuple[float, float] = REALAIGYM_VISCOUS_FRICTION,
    coulomb: tuple[float, float] = REALAIGYM_COULOMB_FRICTION,
) -> dict[str, tuple[float, float]]:
    """Each model-test parameter's range: relative for :data:`REALAIGYM_RELATIVE`, else absolute."""
    fixed = {"Ir": motor_inertia, "b1": viscous, "cf1": coulomb, "b2": viscous, "cf2": coulomb}
    return {k: tuple(scale if k in REALAIGYM_RELATIVE else fixed[k])  # type: ignore[misc]
            for k in REALAIGYM_MODEL_PARAMETERS}  # fmt: skip


def realaigym_value(params: AcrobotParams, name: str, level: Any) -> Any:
    """Model-test parameter ``name`` at ``level`` of its range (:func:`realaigym_ranges`).

    A relative one is ``level`` x its nominal value (``m1 r1``, ``I1`` about the joint,
    ...), multiplied in that order; the others are ``level`` itself.  ``level`` may be an
    array.
    """
    factors = {
        "m1r1": (params.link_mass_1, params.link_com_1),
        "I1": (params.link_inertia_pivot_1,),
        "m2r2": (params.link_mass_2, params.link_com_2),
        "m2": (params.link_mass_2,),
        "I2": (params.link_inertia_pivot_2,),
    }
    for f in factors.get(name, ()):
        level = level * f
    return level


def realaigym_change(params: AcrobotParams, name: str, value: Any) -> dict[str, Any]:
    """Our parameter fields for RealAIGym's model-test parameter ``name`` set to ``value``.

    ``value`` may be an array (one per row).  Their link inertias are about the joints and
    stay put when a mass or a centre of mass changes; ours are about the centres of mass,
    so those changes move them too (:func:`inertia_about_com`).
    """
    m1, m2 = float(params.link_mass_1), float(params.link_mass_2)
    r1, r2 = float(params.link_com_1), float(params.link_com_2)
    i1, i2 = float(params.link_inertia_pivot_1), float(params.link_inertia_pivot_2)
    v = value if np.ndim(value) else float(value)
    table: dict[str, Callable[[], dict[str, Any]]] = {
        "Ir": lambda: {"motor_inertia": v},
        "m1r1": lambda: {"link_com_1": v / m1, "link_inertia_1": i1 - m1 * (v / m1) ** 2},
        "I1": lambda: {"link_inertia_1": v - m1 * r1**2},
        "b1": lambda: {"joint_friction_1": v},
        "cf1": lambda: {"coulomb_friction_1": v},
        "m2r2": lambda: {"link_com_2": v / m2, "link_inertia_2": i2 - m2 * (v / m2) ** 2},
        "m2": lambda: {"link_mass_2": v, "link_inertia_2": i2 - v * r2**2},
        "I2": lambda: {"link_inertia_2": v - m2 * r2**2},
        "b2": lambda: {"joint_friction_2": v},
        "cf2": lambda: {"coulomb_friction_2": v},
    }
    return table[name]()


#: RealAIGym's acrobot, "design C.1 / model 1.0" (``data/system_identification/identified_
#: parameters/design_C.1/model_1.0/model_parameters.yml`` of the ``double_pendulum`` package),
#: with damping, Coulomb friction and motor inertia set to 0 as their robustness leaderboard
#: does (``leaderboard/acrobot/robustness_v2/sim_parameters.py``); their inertias are about
#: the joints
_REALAIGYM = {
    "m1": 0.5234602302310271,
    "m2": 0.6255677234174437,
    "r1": 0.2,
    "r2": 0.25569305436052964,
    "I1": 0.031887199591513114,
    "I2": 0.05086984812807257,
}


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
    "realaigym": {
        "params": AcrobotParams(
            link_mass_1=_REALAIGYM["m1"],
            link_mass_2=_REALAIGYM["m2"],
            link_length_1=0.2,
            link_length_2=0.3,
            link_com_1=_REALAIGYM["r1"],
            link_com_2=_REALAIGYM["r2"],
            link_inertia_1=inertia_about_com(_REALAIGYM["I1"], _REALAIGYM["m1"], _REALAIGYM["r1"]),
            link_inertia_2=inertia_about_com(_REALAIGYM["I2"], _REALAIGYM["m2"], _REALAIGYM["r2"]),
            gravity=9.81,
            motor_inertia=0.0,
            gear_ratio=6.0,
        ),
        "dt": 0.002,
        "integrator": "rk4",
        "input_limit": 6.0,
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

    kernel: ClassVar[int] = records.ACROBOT
    name: ClassVar[str] = "acrobot"
    #: the presets :meth:`from_preset` reads (name -> settings and parameters)
    presets: ClassVar[dict[str, dict[str, Any]]] = PRESETS
    #: the joint the input torque acts on: 1, the elbow (:class:`~hppo.plants.Pendubot`: 0)
    input_joint: ClassVar[int] = 1
    state_names: ClassVar[tuple[str, ...]] = ("theta1", "theta2", "theta1_dot", "theta2_dot")
    angle_index: ClassVar[tuple[int, ...]] = (0, 1)
    rate_index: ClassVar[tuple[int, ...]] = (2, 3)
    BOUNDED_TERMS: ClassVar[tuple[str, ...]] = ("coulomb_friction_1", "coulomb_friction_2")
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
    def from_preset(cls, preset: str | None = None, **overrides: Any) -> Acrobot:
        """Build from a named preset (None: :attr:`default_preset`) and ``overrides``.

        ``overrides`` may set settings or parameter fields.
        """
        preset = cls.default_preset if preset is None else preset
        if preset not in cls.presets:
            raise ValueError(f"unknown {cls.name} preset {preset!r}; choose one of "
                             f"{sorted(cls.presets)}")  # fmt: skip
        spec = dict(cls.presets[preset])
        params: AcrobotParams = spec.pop("params")
        fields = {f.name for f in dataclasses.fields(AcrobotParams)}
        pchanges = {k: v for k, v in overrides.items() if k in fields}
        spec.update({k: v for k, v in overrides.items() if k not in fields})
        return cls(params.replace(**pchanges), preset=preset, **spec)

    def mass_matrix(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        """Inertia matrices ``M(theta)``, shape (n, 2, 2)."""
        p = self.params if params is None else params
        m11, m12, m22 = mass_entries(p, np.cos(np.atleast_2d(x)[:, 1]))
        m22 = np.broadcast_to(m22, m11.shape)
        return np.stack([np.stack([m11, m12], -1), np.stack([m12, m22], -1)], -2)

    def potential(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        """Potential energy [J] of each state, zero at the shoulder's height, shape (n,)."""
        p = self.params if params is None else params
        x = np.atleast_2d(x)
        return -p.gravity * (  # type: ignore[no-any-return]
            (p.link_mass_1 * p.link_com_1 + p.link_mass_2 * p.link_length_1) * np.cos(x[:, 0])
            + p.link_mass_2 * p.link_com_2 * np.cos(x[:, 0] + x[:, 1])
        )

    def energy(self, x: FloatArray, params: AcrobotParams | None = None) -> FloatArray:
        """Total mechanical energy [J], ``0.5 qd^T M(theta) qd`` + :meth:`potential`, shape (n,)."""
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
        """``hanging``, ``upright`` and the two mixed ones, ``down_up`` and ``up_down``."""
        return {
            "hanging": np.array([0.0, 0.0, 0.0, 0.0]),
            "upright": np.array([np.pi, 0.0, 0.0, 0.0]),
            "down_up": np.array([0.0, np.pi, 0.0, 0.0]),
            "up_down": np.array([np.pi, np.pi, 0.0, 0.0]),
        }

    def linearize(
        self, x0: FloatArray | str = "upright", params: AcrobotParams | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Analytic ``A, B`` at an equilibrium ``(k pi, k pi, 0, 0)`` (or its name), ``u = 0``.

        Viscous friction and the Coulomb friction's slope at rest are in ``A``.

        Raises
        ------
        ValueError
            If ``x0`` is not such an equilibrium.
        """
        p = self.params if params is None else params
        if isinstance(x0, str):
            x0 = self.equilibria()[x0]
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape != (4,) or np.any(np.abs(np.sin(x0[:2])) > 1e-12) or np.any(x0[2:] != 0):
            raise ValueError(
                f"{self.name} linearize needs an equilibrium x0 = (k*pi, k*pi, 0, 0) of shape "
                f"(4,), got {x0}"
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
        # viscous friction, and Coulomb friction's slope at rest: d/dv cf atan(k v) = k cf
        k = records.COULOMB_SLOPE
        b1 = p.joint_friction_1 + k * p.coulomb_friction_1
        b2 = p.joint_friction_2 + k * p.coulomb_friction_2
        D = np.diag([b1, b2]).astype(float)
        A = np.zeros((4, 4))
        A[0:2, 2:4] = np.eye(2)
        A[2:4, 0:2] = -Minv @ dG
        A[2:4, 2:4] = -Minv @ D
        B = np.zeros((4, 1))
        B[2:4, 0] = Minv[:, self.input_joint]  # M^-1 times the unit torque on that joint
        return A, B

    def angle_errors(self, x: FloatArray) -> FloatArray:
        """Wrapped errors of both joint angles from upright [rad], shape (n, 2)."""
        return self._errors_and_verticality(x)[0][:, :2]

    def verticality(self, x: FloatArray) -> FloatArray:
        """Paper eq. 14 with the sign fixed: ``(-cos th1 - cos(th1 + th2)) / 2``."""
        return self._errors_and_verticality(x)[1]
