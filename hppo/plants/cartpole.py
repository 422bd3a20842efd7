r"""Cart–pole: a pole on a pivot on a cart driven by a horizontal force.

State ``(x, x_dot, theta, theta_dot)``; ``theta = 0`` hangs straight down,
counter-clockwise positive, upright is ``theta = pi``.  The pole's centre of
mass sits at ``(x + l sin theta, -l cos theta)``, so with inertia ``J`` about
its centre of mass the Euler–Lagrange equations are

.. math::

    (m_c + m_p)\ddot x + m_p l \ddot\theta\cos\theta - m_p l\dot\theta^2\sin\theta
        = F + w_x - b_x \dot x

    m_p l \ddot x\cos\theta + (J + m_p l^2)\ddot\theta + m_p g l\sin\theta
        = w_\theta - b_\theta\dot\theta

``J = 0`` is the paper's point mass; ``J = m_p l^2 / 3`` (a uniform rod of
half-length ``l``) is Gymnasium's CartPole-v1, whose angle is ``pi - theta``.
"""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from hppo.plants import records
from hppo.plants.base import PARAM_MAX, Plant, PlantParams, nonnegative, positive
from hppo.types import FloatArray, FloatLike


@dataclasses.dataclass(frozen=True)
class CartPoleParams(PlantParams):
    """Physical parameters of the cart–pole (SI units)."""

    cart_mass: FloatLike = dataclasses.field(default=1.0, metadata=positive("kg"))
    pole_mass: FloatLike = dataclasses.field(default=0.5, metadata=positive("kg"))
    #: distance from the pivot to the pole's centre of mass [m]
    pole_length: FloatLike = dataclasses.field(default=0.5, metadata=positive("m"))
    #: moment of inertia of the pole about its centre of mass [kg m^2]
    pole_inertia: FloatLike = dataclasses.field(default=0.0, metadata=nonnegative("kg m^2"))
    gravity: FloatLike = dataclasses.field(default=9.8, metadata=positive("m/s^2"))
    #: viscous friction of the cart on the track [N s/m]
    cart_friction: FloatLike = dataclasses.field(default=0.0, metadata=nonnegative("N s/m"))
    #: viscous friction of the pole's joint [N m s/rad]
    pole_friction: FloatLike = dataclasses.field(default=0.0, metadata=nonnegative("N m s/rad"))

    @property
    def total_mass(self) -> FloatLike:
        """Cart plus pole mass [kg]."""
        return self.cart_mass + self.pole_mass

    @property
    def polemass_length(self) -> FloatLike:
        """Pole mass times the pivot-to-centre-of-mass length [kg m]."""
        return self.pole_mass * self.pole_length

    @property
    def pole_inertia_pivot(self) -> FloatLike:
        """Moment of inertia of the pole about the pivot [kg m^2]."""
        return self.pole_inertia + self.pole_mass * self.pole_length**2


#: Presets: physical parameters plus actuator and integration settings.
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {
        "params": CartPoleParams(),
        "dt": 0.01,
        "integrator": "rk4",
        "input_limit": 20.0,
        "track_limit": 3.0,
    },
    "gymnasium": {
        "params": CartPoleParams(
            cart_mass=1.0, pole_mass=0.1, pole_length=0.5, pole_inertia=0.1 * 0.5**2 / 3.0
        ),
        "dt": 0.02,
        "integrator": "euler",
        "input_limit": 10.0,
        "track_limit": 2.4,
    },
}


class CartPole(Plant[CartPoleParams]):
    """Cart–pole plant with force limit, track limit and integration settings.

    Examples
    --------
    >>> plant = CartPole.from_preset("paper")
    >>> A, B = plant.linearize("upright")
    >>> A.shape, B.shape
    ((4, 4), (4, 1))
    """

    kernel: ClassVar[int] = records.CARTPOLE
    name: ClassVar[str] = "cartpole"
    state_names: ClassVar[tuple[str, ...]] = ("x", "x_dot", "theta", "theta_dot")
    angle_index: ClassVar[tuple[int, ...]] = (2,)
    rate_index: ClassVar[tuple[int, ...]] = (1, 3)
    input_name: ClassVar[str] = "force"
    input_unit: ClassVar[str] = "N"
    obs_names: ClassVar[tuple[str, ...]] = ("x", "x_dot", "cos_theta", "sin_theta", "theta_dot")

    def __init__(self, params: CartPoleParams, *, track_limit: float = 3.0, **kw: Any) -> None:
        super().__init__(params, **kw)
        if not (np.isfinite(track_limit) and track_limit > 0):
            raise ValueError(f"plant track_limit must be > 0 m, got {track_limit}")
        if track_limit > PARAM_MAX:
            raise ValueError(f"plant track_limit must be at most {PARAM_MAX:g} m, got "
                             f"{track_limit}")  # fmt: skip
        self.track_limit = float(track_limit)

    @classmethod
    def from_preset(cls, preset: str = "paper", **overrides: Any) -> CartPole:
        """Build from a named preset; ``overrides`` may set settings or parameter fields."""
        if preset not in PRESETS:
            raise ValueError(f"unknown cartpole preset {preset!r}; choose one of {sorted(PRESETS)}")
        spec = dict(PRESETS[preset])
        params: CartPoleParams = spec.pop("params")
        fields = {f.name for f in dataclasses.fields(CartPoleParams)}
        pchanges = {k: v for k, v in overrides.items() if k in fields}
        spec.update({k: v for k, v in overrides.items() if k not in fields})
        return cls(params.replace(**pchanges), preset=preset, **spec)

    def energy(self, x: FloatArray, params: CartPoleParams | None = None) -> FloatArray:
        """Total mechanical energy [J] of cart and pole (potential 0 at the pivot), shape (n,)."""
        p = self.params if params is None else params
        x = np.atleast_2d(x)
        xd, th, thd = x[:, 1], x[:, 2], x[:, 3]
        kin = (
            0.5 * p.total_mass * xd**2
            + p.polemass_length * xd * thd * np.cos(th)
            + 0.5 * p.pole_inertia_pivot * thd**2
        )
        return kin - p.polemass_length * p.gravity * np.cos(th)  # type: ignore[no-any-return]

    def momentum(self, x: FloatArray, params: CartPoleParams | None = None) -> FloatArray:
        """Generalised momenta ``(dT/dx_dot, dT/dtheta_dot)``, shape (n, 2)."""
        p = self.params if params is None else params
        x = np.atleast_2d(x)
        xd, c, thd = x[:, 1], np.cos(x[:, 2]), x[:, 3]
        px = p.total_mass * xd + p.polemass_length * thd * c
        pth = p.polemass_length * xd * c + p.pole_inertia_pivot * thd
        return np.stack([px, pth], axis=-1)

    def equilibria(self) -> dict[str, FloatArray]:
        """``hanging`` and ``upright``, the cart at the origin."""
        return {
            "hanging": np.array([0.0, 0.0, 0.0, 0.0]),
            "upright": np.array([0.0, 0.0, np.pi, 0.0]),
        }

    def linearize(
        self, x0: FloatArray | str = "upright", params: CartPoleParams | None = None
    ) -> tuple[FloatArray, FloatArray]:
        """Analytic ``A, B`` at an equilibrium ``(x, 0, k pi, 0)`` (or its name), ``u = 0``.

        Raises
        ------
        ValueError
            If ``x0`` is not such an equilibrium.
        """
        p = self.params if params is None else params
        if isinstance(x0, str):
            x0 = self.equilibria()[x0]
        x0 = np.asarray(x0, dtype=np.float64)
        if x0.shape != (4,) or abs(np.sin(x0[2])) > 1e-12 or np.any(x0[[1, 3]] != 0):
            raise ValueError(
                "cartpole linearize needs an equilibrium x0 = (x, 0, k*pi, 0) of shape (4,), "
                f"got {x0}"
            )
        c = np.cos(x0[2])
        ml = p.polemass_length
        M = np.array([[p.total_mass, ml * c], [ml * c, p.pole_inertia_pivot]], dtype=float)
        Minv = np.linalg.inv(M)
        dG = np.array([[0.0, 0.0], [0.0, ml * p.gravity * c]])
        D = np.diag([p.cart_friction, p.pole_friction]).astype(float)
        Kq = -Minv @ dG  # d(qdd)/dq
        Kv = -Minv @ D  # d(qdd)/dq_dot
        bq = Minv @ np.array([1.0, 0.0])
        A = np.zeros((4, 4))
        A[0, 1] = 1.0
        A[2, 3] = 1.0
        A[1, [0, 2]] = Kq[0]
        A[3, [0, 2]] = Kq[1]
        A[1, [1, 3]] = Kv[0]
        A[3, [1, 3]] = Kv[1]
        B = np.array([[0.0], [bq[0]], [0.0], [bq[1]]])
        return A, B

    def angle_errors(self, x: FloatArray) -> FloatArray:
        """Wrapped error of the pole angle from upright [rad], shape (n, 1)."""
        return self._errors_and_verticality(x)[0][:, :1]

    def verticality(self, x: FloatArray) -> FloatArray:
        """``-cos theta``: 1 upright, -1 hanging, shape (n,)."""
        return self._errors_and_verticality(x)[1]

    def describe(self) -> dict[str, Any]:
        """Parameters and settings as plain data (:meth:`Plant.describe`), with the track limit."""
        d = super().describe()
        d["track_limit"] = self.track_limit
        return d


def from_gymnasium_state(s: FloatArray) -> FloatArray:
    """Gymnasium CartPole-v1 state (upright 0, clockwise) to ours (hanging 0, CCW)."""
    s = np.atleast_2d(s)
    return np.stack([s[:, 0], s[:, 1], np.pi - s[:, 2], -s[:, 3]], axis=-1)
