"""Energy-shaping swing-up: Åström–Furuta's for the cart–pole, and the model inversion both use.

Spong's for the acrobot is in :mod:`hppo.controllers.acrobot_energy`.
Both are *swing-up* laws: they bring the plant close to upright and leave the
catch to a balancer.  The bench's full ``energy`` controller is a
:class:`~hppo.controllers.switched.SwitchedController` of one of these and an
LQR balancer.  Both invert the model, which is affine in the input: with
``f0 = f(x, 0)`` and ``g = f(x, 1) - f(x, 0)`` (from ``plant.dynamics``, using
the controller's own plant model), the input giving a desired acceleration
``a`` of the actuated coordinate is ``u = (a - f0) / g``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import positive

if TYPE_CHECKING:  # the compiled laws (numba): imported by the methods that run them
    from hppo.controllers.laws import Law


def affine_split(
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
        self.energy_gain = positive("energy_gain", energy_gain, "m/s^2")
        self.position_gain = positive("position_gain", position_gain, "1/s^2", allow_zero=True)
        self.velocity_gain = positive("velocity_gain", velocity_gain, "1/s", allow_zero=True)
        self.accel_limit = positive("accel_limit", accel_limit, "m/s^2")
        self.smoothing = positive("smoothing", smoothing, "rad/s", allow_zero=True)

    def pendulum_energy(self, x: FloatArray) -> FloatArray:
        """Pole energy about the pivot [J] (the cart's motion left out), shape (n,)."""
        p = self.plant.params
        x = np.atleast_2d(x)
        th, thd = x[:, 2], x[:, 3]
        return 0.5 * p.pole_inertia_pivot * thd**2 - p.polemass_length * p.gravity * np.cos(th)  # type: ignore[no-any-return]

    @property
    def upright_energy(self) -> float:
        r""":math:`E_\mathrm{up} = m_p g l` [J]."""
        p = self.plant.params
        return float(p.polemass_length * p.gravity)

    def law(self) -> Law:
        """The Åström–Furuta law compiled: its gains, the pole's inertia and the upright energy."""
        from hppo.controllers import laws

        p = self.plant.params
        g = [self.energy_gain, self.position_gain, self.velocity_gain, self.accel_limit,
             self.smoothing, float(p.pole_inertia_pivot), float(p.polemass_length),
             float(p.gravity), self.upright_energy]  # fmt: skip
        return laws.law_of(laws.ENERGY_CARTPOLE, g, self.plant)

    def desired_acceleration(self, x: FloatArray) -> FloatArray:
        """Saturated cart acceleration :math:`a` [m/s^2], shape (n,)."""
        from hppo.controllers import laws

        return laws.cartpole_acceleration_rows(self.law().gains, laws.states(x))  # type: ignore[no-any-return]

    def control(self, x: FloatArray) -> FloatArray:
        """The force :math:`F = (a - f_0(x)) / g(x)` within the limit.

        Compiled: :mod:`hppo.controllers.laws`.
        """
        from hppo.controllers.laws import control_rows

        return control_rows(self, x)

    def describe(self) -> dict[str, Any]:
        """The swing-up's gains and limits as plain data, for reports."""
        return {
            "controller": self.name,
            "energy_gain": self.energy_gain,
            "position_gain": self.position_gain,
            "velocity_gain": self.velocity_gain,
            "accel_limit": self.accel_limit,
            "smoothing": self.smoothing,
        }
