"""Energy-shaping swing-up controllers: Åström–Furuta (cart–pole) and Spong (acrobot).

Both are *swing-up* laws: they bring the plant close to upright and leave the
catch to a balancer.  The bench's full ``energy`` controller is a
:class:`~hppo.controllers.switching.SwitchedController` of one of these and an
LQR balancer.  Both invert the model, which is affine in the input: with
``f0 = f(x, 0)`` and ``g = f(x, 1) - f(x, 0)`` (from ``plant.dynamics``, using
the controller's own plant model), the input giving a desired acceleration
``a`` of the actuated coordinate is ``u = (a - f0) / g``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller
from hppo.plants.base import Plant, wrap_angle
from hppo.types import FloatArray

#: Rates below this [rad/s] count as "at rest" for the kick out of hanging.
_REST_TOL = 1e-9


def _positive(name: str, value: float, unit: str, *, allow_zero: bool = False) -> float:
    v = float(value)
    ok = np.isfinite(v) and (v >= 0 if allow_zero else v > 0)
    if not ok:
        op = ">=" if allow_zero else ">"
        raise ValueError(f"{name} must be finite and {op} 0 [{unit}], got {value!r}")
    return v


def _affine_split(
    plant: Plant[Any], x: FloatArray, index: int
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Drift ``f0`` and input gain ``g`` of ``dx/dt`` (model affine in u); ``(f0, g)[index]``."""
    n = x.shape[0]
    f0 = plant.dynamics(0.0, x, np.zeros((n, 1)), plant.params)
    f1 = plant.dynamics(0.0, x, np.ones((n, 1)), plant.params)
    return f0, f0[:, index], (f1 - f0)[:, index]


class CartPoleEnergySwingUp(Controller):
    r"""Åström–Furuta energy-shaping swing-up of the cart–pole with cart-position terms.

    The pendulum energy about the pivot (zero at the pivot height),

    .. math::

        E = \tfrac12 J_p \dot\theta^2 - m_p g l \cos\theta, \qquad
        E_\mathrm{up} = m_p g l,

    obeys :math:`\dot E = -m_p l\,\ddot x\,\dot\theta\cos\theta` (no friction),
    so the desired cart acceleration

    .. math::

        a = \operatorname{sat}_{a_\max}\!\Big(
            k_E \frac{E - E_\mathrm{up}}{E_\mathrm{up}}
            \operatorname{sgn}(\dot\theta\cos\theta) - k_x x - k_v \dot x\Big)

    drives :math:`E \to E_\mathrm{up}` while the cart terms keep it near the
    track centre.  It is turned into a force through the nonlinear model
    (partial feedback linearisation) :math:`F = (a - f_0(x)) / g(x)`, with
    :math:`\ddot x = f_0(x) + g(x) F`.  ``sgn(0)`` is taken as +1 so a start
    exactly at rest hanging gets a kick (there is no energy error to
    shape otherwise once ``smoothing > 0``).

    Parameters
    ----------
    plant : CartPole
        The controller's model.
    energy_gain : float
        :math:`k_E` [m/s^2] per unit of normalised energy error, > 0.
    position_gain, velocity_gain : float
        :math:`k_x` [1/s^2] and :math:`k_v` [1/s], >= 0.
    accel_limit : float
        :math:`a_\max` [m/s^2], > 0.
    smoothing : float
        If > 0, ``sgn(z)`` is replaced by ``tanh(z / smoothing)`` [rad/s], >= 0.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> plant = make_plant("cartpole", "paper")
    >>> ctrl = CartPoleEnergySwingUp(plant)
    >>> u = ctrl.control(plant.hanging[None])
    >>> bool(u[0] != 0.0)
    True
    """

    name: ClassVar[str] = "energy"
    plants: ClassVar[tuple[str, ...]] = ("cartpole",)

    def __init__(
        self,
        plant: Plant[Any],
        *,
        energy_gain: float = 10.0,
        position_gain: float = 4.0,
        velocity_gain: float = 3.0,
        accel_limit: float = 15.0,
        smoothing: float = 0.0,
    ) -> None:
        super().__init__(plant)
        self.energy_gain = _positive("energy_gain", energy_gain, "m/s^2")
        self.position_gain = _positive("position_gain", position_gain, "1/s^2", allow_zero=True)
        self.velocity_gain = _positive("velocity_gain", velocity_gain, "1/s", allow_zero=True)
        self.accel_limit = _positive("accel_limit", accel_limit, "m/s^2")
        self.smoothing = _positive("smoothing", smoothing, "rad/s", allow_zero=True)

    def pendulum_energy(self, x: FloatArray) -> FloatArray:
        """Pole energy about the pivot [J] (the cart's motion left out), shape (n,)."""
        p = self.plant.params
        x = np.atleast_2d(x)
        th, thd = x[:, 2], x[:, 3]
        return 0.5 * p.pole_inertia_pivot * thd**2 - p.polemass_length * p.gravity * np.cos(th)  # type: ignore[no-any-return]

    @property
    def upright_energy(self) -> float:
        """:math:`E_\\mathrm{up} = m_p g l` [J]."""
        p = self.plant.params
        return float(p.polemass_length * p.gravity)

    def desired_acceleration(self, x: FloatArray) -> FloatArray:
        """Saturated cart acceleration :math:`a` [m/s^2], shape (n,)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        z = x[:, 3] * np.cos(x[:, 2])
        if self.smoothing > 0:
            s = np.tanh(z / self.smoothing)
        else:
            s = np.sign(z)
        s = np.where(np.abs(z) <= _REST_TOL, 1.0, s)
        e_up = self.upright_energy
        a = (
            self.energy_gain * (self.pendulum_energy(x) - e_up) / e_up * s
            - self.position_gain * x[:, 0]
            - self.velocity_gain * x[:, 1]
        )
        return np.clip(a, -self.accel_limit, self.accel_limit)  # type: ignore[no-any-return]

    def control(self, x: FloatArray) -> FloatArray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        _, f0, g = _affine_split(self.plant, x, 1)
        u = (self.desired_acceleration(x) - f0) / g
        return np.clip(u, -self.plant.input_limit, self.plant.input_limit)  # type: ignore[no-any-return]

    def describe(self) -> dict[str, Any]:
        return {
            "controller": self.name,
            "energy_gain": self.energy_gain,
            "position_gain": self.position_gain,
            "velocity_gain": self.velocity_gain,
            "accel_limit": self.accel_limit,
            "smoothing": self.smoothing,
        }


class AcrobotEnergySwingUp(Controller):
    r"""Spong's collocated partial-feedback-linearisation swing-up of the acrobot.

    Inner loop: with :math:`M(\theta)\ddot\theta + b(\theta, \dot\theta) = (0, \tau)`
    (``b`` gathers Coriolis, gravity and friction, taken from ``plant.dynamics``
    at :math:`\tau = 0` as :math:`b = -M\ddot\theta|_{\tau=0}`), eliminating
    :math:`\ddot\theta_1` gives the torque that makes :math:`\ddot\theta_2 = v_2`,

    .. math::

        \tau = \Big(M_{22} - \frac{M_{21} M_{12}}{M_{11}}\Big) v_2
            + b_2 - \frac{M_{21}}{M_{11}} b_1 .

    Outer loop (``variant="atan"``, Spong 1995, with the pumping scaled by the
    energy deficit so that it stops at the upright energy :math:`E_\mathrm{top}`
    instead of overshooting):

    .. math::

        \theta_2^d = \alpha \frac{2}{\pi}\arctan(\dot\theta_1)\,
            \operatorname{sat}_1\!\Big(k_e\frac{E_\mathrm{top} - E}{E_s}\Big),\qquad
        v_2 = k_p(\theta_2^d - \theta_2) - k_d\dot\theta_2,

    with :math:`E_s = (E_\mathrm{top} - E_\mathrm{bottom})/2`; ``energy_gain=inf``
    recovers Spong's plain :math:`\theta_2^d = \alpha\frac{2}{\pi}\arctan\dot\theta_1`.
    ``variant="energy"`` is Spong's energy-based law
    :math:`v_2 = -k_p\theta_2 - k_d\dot\theta_2 + k_e (E - E_\mathrm{top})
    \operatorname{sat}_1(\dot\theta_1)` (``k_e`` then in rad/(s^2 J)); on the
    ``paper`` preset we measured it to pump far less reliably than ``"atan"``.
    A start exactly at rest gets a ``kick`` torque (nothing moves otherwise).

    Parameters
    ----------
    plant : Acrobot
        The controller's model.
    kp, kd : float
        Outer-loop PD gains [1/s^2], [1/s], > 0.
    alpha : float
        Pumping amplitude [rad], > 0.
    energy_gain : float
        :math:`k_e`, > 0 (dimensionless for ``"atan"``; ``inf`` allowed there).
    variant : {"atan", "energy"}
    kick : float
        Torque [N m] applied to rows exactly at rest below the upright energy, >= 0.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> plant = make_plant("acrobot", "paper")
    >>> ctrl = AcrobotEnergySwingUp(plant)
    >>> float(ctrl.control(plant.hanging[None])[0]) == ctrl.kick
    True
    """

    name: ClassVar[str] = "energy"
    plants: ClassVar[tuple[str, ...]] = ("acrobot",)
    VARIANTS: ClassVar[tuple[str, ...]] = ("atan", "energy")

    def __init__(
        self,
        plant: Plant[Any],
        *,
        kp: float = 50.0,
        kd: float = 10.0,
        alpha: float = 2.0,
        energy_gain: float = 5.0,
        variant: str = "atan",
        kick: float = 1.0,
        rate_scale: float = 1.0,
    ) -> None:
        super().__init__(plant)
        if variant not in self.VARIANTS:
            raise ValueError(f"variant must be one of {self.VARIANTS}, got {variant!r}")
        self.variant = variant
        self.kp = _positive("kp", kp, "1/s^2")
        self.kd = _positive("kd", kd, "1/s")
        self.alpha = _positive("alpha", alpha, "rad")
        ke = float(energy_gain)
        if not (ke > 0) or (variant == "energy" and not np.isfinite(ke)):
            raise ValueError(
                f"energy_gain must be > 0 (and finite for variant 'energy'), got {energy_gain!r}"
            )
        self.energy_gain = ke
        self.kick = _positive("kick", kick, "N m", allow_zero=True)
        self.rate_scale = _positive("rate_scale", rate_scale, "rad/s")
        up = plant.upright[None]
        self.top_energy = float(plant.energy(up)[0])
        self.bottom_energy = float(plant.energy(plant.hanging[None])[0])

    def outer_loop(self, x: FloatArray) -> FloatArray:
        """Desired elbow acceleration :math:`v_2` [rad/s^2], shape (n,)."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        th2 = wrap_angle(x[:, 1])
        e_err = self.plant.energy(x) - self.top_energy
        if self.variant == "atan":
            es = 0.5 * (self.top_energy - self.bottom_energy)
            scale = (
                np.ones_like(e_err)
                if np.all(np.isinf(self.energy_gain))
                else np.clip(-self.energy_gain * e_err / es, -1.0, 1.0)
            )
            th2_d = self.alpha * (2.0 / np.pi) * np.arctan(x[:, 2] / self.rate_scale) * scale
            return self.kp * (th2_d - th2) - self.kd * x[:, 3]  # type: ignore[no-any-return]
        return (  # type: ignore[no-any-return]
            -self.kp * th2 - self.kd * x[:, 3] + self.energy_gain * e_err * np.clip(x[:, 2], -1, 1)
        )

    def control(self, x: FloatArray) -> FloatArray:
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        f0, _, _ = _affine_split(self.plant, x, 3)
        M = self.plant.mass_matrix(x)  # type: ignore[attr-defined]
        b = -np.einsum("nij,nj->ni", M, f0[:, 2:4])
        m11, m12, m21, m22 = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
        v2 = self.outer_loop(x)
        tau = (m22 - m21 * m12 / m11) * v2 + b[:, 1] - m21 / m11 * b[:, 0]
        at_rest = (np.abs(x[:, 2]) <= _REST_TOL) & (np.abs(x[:, 3]) <= _REST_TOL)
        at_rest &= self.plant.energy(x) < self.top_energy - 1e-9
        tau = np.where(at_rest, self.kick, tau)
        return np.clip(tau, -self.plant.input_limit, self.plant.input_limit)  # type: ignore[no-any-return]

    def describe(self) -> dict[str, Any]:
        return {
            "controller": self.name,
            "variant": self.variant,
            "kp": self.kp,
            "kd": self.kd,
            "alpha": self.alpha,
            "energy_gain": self.energy_gain,
            "kick": self.kick,
        }
