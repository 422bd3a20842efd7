"""The disturbance scenarios of the SPEC: impulse, sensor noise, random start,
parameter mismatch, actuator imperfections, and their combination."""

from __future__ import annotations

import dataclasses
from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.plants.base import Plant, PlantParams
from hppo.types import FloatArray
from hppo.validation import require


def _normal_rows(rngs: Rngs, k: int) -> FloatArray:
    """One standard-normal draw of size ``k`` from each row's generator, shape (n, k)."""
    return np.stack([r.standard_normal(k) for r in rngs]) if len(rngs) else np.zeros((0, k))


def _uniform_rows(rngs: Rngs, k: int) -> FloatArray:
    """One U(-1, 1) draw of size ``k`` from each row's generator, shape (n, k)."""
    return np.stack([r.uniform(-1.0, 1.0, k) for r in rngs]) if len(rngs) else np.zeros((0, k))


#: the push's default size per plant [N on the cart / N m on the acrobot's shoulder]: the
#: paper's 5 N; for the acrobot (10 N m at the elbow) a push its balancers can absorb
IMPULSE_MAGNITUDE: dict[str, float] = {"cartpole": 5.0, "acrobot": 0.2}


class Impulse(Disturbance):
    """A push: a constant generalised force on one coordinate over a time window.

    For the cart–pole, coordinate 0 is the cart (a force [N]); for the acrobot
    it is the unactuated shoulder (a torque [N m]).  ``magnitude`` None: the
    plant's :data:`IMPULSE_MAGNITUDE` (known once bound).  The force is sampled at
    the start of each control period and held over it (like the input), so the
    momentum it adds is ``magnitude * duration`` when both window ends fall on
    control instants.
    """

    name: ClassVar[str] = "impulse"

    def __init__(
        self,
        magnitude: float | None = None,
        start: float = 5.0,
        duration: float = 0.1,
        coordinate: int = 0,
    ) -> None:
        super().__init__()
        require(magnitude is None or np.isfinite(magnitude),
                f"impulse.magnitude must be finite, got {magnitude}")  # fmt: skip
        require(start >= 0, f"impulse.start must be >= 0 s, got {start}")
        require(duration > 0, f"impulse.duration must be > 0 s, got {duration}")
        require(coordinate in (0, 1), f"impulse.coordinate must be 0 or 1, got {coordinate}")
        self._magnitude = None if magnitude is None else float(magnitude)
        self.start = float(start)
        self.duration = float(duration)
        self.coordinate = int(coordinate)

    @property
    def magnitude(self) -> float:
        """The push [N or N m]: as given, else the bound plant's default."""
        if self._magnitude is not None:
            return self._magnitude
        return IMPULSE_MAGNITUDE.get(self._nominal().name, 5.0)

    def force(self, t: FloatArray) -> FloatArray | None:
        t = np.asarray(t, dtype=np.float64)
        eps = 1e-9  # control instants are sums of dt: compare with a tolerance
        on = (t >= self.start - eps) & (t < self.start + self.duration - eps)
        w = np.zeros((t.shape[0], 2))
        w[:, self.coordinate] = np.where(on, self.magnitude, 0.0)
        return w

    def describe(self) -> dict[str, Any]:
        bound = self.plant is not None or self._magnitude is not None
        return {
            "disturbance": self.name,
            "magnitude": self.magnitude if bound else None,
            "start": self.start,
            "duration": self.duration,
            "coordinate": self.coordinate,
        }


def _per_kind(plant: Plant[Any] | None, names: tuple[str, ...],
              values: tuple[float, ...]) -> dict[str, float]:  # fmt: skip
    """Values by channel kind (angle, rate, position, velocity), without the position and
    velocity kinds once bound to a plant that has no such channel (the acrobot)."""
    out = dict(zip(names, values))
    if plant is not None and 2 * len(plant.angle_index) == plant.n_state:
        out = {k: v for k, v in out.items() if not k.startswith(("position", "velocity"))}
    return out


def _channel_vector(plant: Plant[Any], angle: float, rate: float, position: float,
                    velocity: float) -> FloatArray:  # fmt: skip
    """One value per state channel, by what the channel measures."""
    v = np.full(plant.n_state, position)
    v[list(plant.angle_index)] = angle
    coords = [i for i in range(plant.n_state) if i not in plant.rate_index]
    for c, r in zip(coords, plant.rate_index):  # the rate of coordinate c is channel r
        v[r] = rate if c in plant.angle_index else velocity
    return v


#: counts per revolution of the encoder behind the ``encoder`` sensor level (12 bit)
ENCODER_COUNTS = 4096
#: resolution of the cart's position encoder behind the ``encoder`` level [m]
POSITION_RESOLUTION = 1.0e-4
#: the named harsher level: the stds of earlier releases (angle, rate, position, velocity)
HARSH_STDS = (0.01, 0.05, 0.0, 0.0)
SENSOR_LEVELS: tuple[str, ...] = ("encoder", "harsh")


def sensor_stds(level: str, dt: float) -> tuple[float, float, float, float]:
    r"""Standard deviations (angle, rate, position, velocity) of a named sensor level.

    ``encoder`` is what real sensors give: angles from a 12-bit encoder
    (:data:`ENCODER_COUNTS` counts per revolution, resolution
    :math:`q = 2\pi / 4096` rad), the cart's position from a linear encoder of
    :data:`POSITION_RESOLUTION`; the quantisation error is uniform over one
    count, so :math:`\sigma = q / \sqrt{12}`.  Rates and velocities are what a
    drive computes from those counts, a finite difference over one control
    period ``dt``: the difference of two independent quantisation errors,
    :math:`\sigma_{\dot q} = \sqrt 2\, \sigma_q / dt`.  (Real finite-difference
    noise is correlated from one period to the next; the model draws it white.)
    ``harsh`` is :data:`HARSH_STDS` (0.01 rad and 0.05 rad/s, no noise on the
    cart), the level of earlier releases, 20x the encoder's angle noise.

    >>> [round(v, 5) for v in sensor_stds("encoder", 0.01)]
    [0.00044, 0.06262, 3e-05, 0.00408]
    """
    if level == "harsh":
        return HARSH_STDS
    if level == "encoder":
        angle = 2.0 * np.pi / ENCODER_COUNTS / np.sqrt(12.0)
        position = POSITION_RESOLUTION / np.sqrt(12.0)
        fd = np.sqrt(2.0) / dt
        return (float(angle), float(angle * fd), float(position), float(position * fd))
    raise ValueError(f"sensor_noise.level must be one of {list(SENSOR_LEVELS)}, got {level!r}")


def default_sensor_std(plant: Plant[Any]) -> FloatArray:
    """Per-channel standard deviation (4,) of the ``encoder`` level on ``plant``.

    What an estimator is designed for when the scenario adds no sensor noise:
    the sensor a real rig has.
    """
    return _channel_vector(plant, *sensor_stds("encoder", plant.dt))


class SensorNoise(Disturbance):
    """Gaussian noise on each measured channel; the true state is untouched.

    ``level`` names a sensor (:func:`sensor_stds`: ``encoder``, the default,
    or ``harsh``), ``scale`` multiplies its standard deviations, and any of
    ``angle_std`` [rad], ``rate_std`` [rad/s], ``position_std`` [m] and
    ``velocity_std`` [m/s] given replaces the level's value for that channel
    kind (the last two only exist on the cart–pole).  The ``encoder`` rates
    depend on the plant's control period, so the values are known once the
    disturbance is bound to a plant (:attr:`stds`).
    """

    name: ClassVar[str] = "sensor_noise"
    _KINDS = ("angle_std", "rate_std", "position_std", "velocity_std")

    def __init__(
        self,
        level: str = "encoder",
        scale: float = 1.0,
        angle_std: float | None = None,
        rate_std: float | None = None,
        position_std: float | None = None,
        velocity_std: float | None = None,
    ) -> None:
        super().__init__()
        levels = list(SENSOR_LEVELS)
        require(level in levels, f"sensor_noise.level must be one of {levels}, got {level!r}")
        require(np.isfinite(scale) and scale >= 0, f"sensor_noise.scale must be >= 0, got {scale}")
        given = dict(zip(self._KINDS, (angle_std, rate_std, position_std, velocity_std)))
        for k, v in given.items():
            require(v is None or (np.isfinite(v) and v >= 0),
                    f"sensor_noise.{k} must be >= 0, got {v}")  # fmt: skip
        self.level = str(level)
        self.scale = float(scale)
        self._given = {k: float(v) for k, v in given.items() if v is not None}
        self.std = np.zeros(4)

    @property
    def stds(self) -> tuple[float, float, float, float]:
        """(angle, rate, position, velocity) standard deviations, once bound to a plant."""
        level = sensor_stds(self.level, self._nominal().dt)
        out = [self._given.get(k, self.scale * v) for k, v in zip(self._KINDS, level)]
        return (out[0], out[1], out[2], out[3])

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self.std = _channel_vector(plant, *self.stds)

    def measurement_std(self) -> FloatArray | None:
        return self.std.copy()

    def measure(self, x: FloatArray, rngs: Rngs) -> FloatArray:
        if not np.any(self.std):
            return x
        return x + _normal_rows(rngs, 4) * self.std  # a new array: x is not modified

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"disturbance": self.name, "level": self.level, "scale": self.scale}
        if self.plant is None:
            return d | self._given
        return d | _per_kind(self.plant, self._KINDS, self.stds)


class RandomInit(Disturbance):
    """Random start: uniform perturbations of every state channel around the task's start.

    Half-widths by channel kind: ``angle`` [rad], ``rate`` [rad/s],
    ``position`` [m], ``velocity`` [m/s].
    """

    name: ClassVar[str] = "random_init"

    def __init__(
        self, angle: float = 0.3, rate: float = 0.5, position: float = 0.5, velocity: float = 0.3
    ) -> None:
        super().__init__()
        for k, v in {"angle": angle, "rate": rate, "position": position,
                     "velocity": velocity}.items():  # fmt: skip
            require(np.isfinite(v) and v >= 0, f"random_init.{k} must be >= 0, got {v}")
        self.spreads = (float(angle), float(rate), float(position), float(velocity))
        self.spread = np.zeros(4)

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self.spread = _channel_vector(plant, *self.spreads)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        return x0 + _uniform_rows(rngs, 4) * self.spread

    def describe(self) -> dict[str, Any]:
        names = ("angle", "rate", "position", "velocity")
        return {"disturbance": self.name, **_per_kind(self.plant, names, self.spreads)}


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
    joint (and the cart) of the true plant [N m s/rad or N s/m].
    """

    name: ClassVar[str] = "param_mismatch"

    def __init__(self, error: float = 0.1, random: bool = True, friction: float = 0.02) -> None:
        super().__init__()
        require(0 <= error < 1, f"param_mismatch.error must be in [0, 1), got {error}")
        require(friction >= 0, f"param_mismatch.friction must be >= 0, got {friction}")
        self.error = float(error)
        self.random = bool(random)
        self.friction = float(friction)
        self._scales = np.ones((0, 2))
        self._params: PlantParams | None = None

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self._scales = np.full((n, 2), 1.0 + (0.0 if self.random else self.error))
        self._params = None

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        if self.random and len(rows):
            self._scales[rows] = 1.0 + self.error * _uniform_rows(rngs, 2)
            self._params = None
        return x0

    def params(self) -> PlantParams:
        if self._params is None:
            nominal = self._nominal().params
            sm, sl = self._scales[:, 0], self._scales[:, 1]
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
                    changes[f.name] = v + self.friction
            self._params = nominal.replace(**changes)
        return self._params

    def describe(self) -> dict[str, Any]:
        return {
            "disturbance": self.name,
            "error": self.error,
            "random": self.random,
            "friction": self.friction,
        }


class Actuator(Disturbance):
    """An imperfect actuator: lower saturation, Gaussian noise, a delay of whole steps.

    ``saturation`` is the usable fraction of the plant's input limit (1 = none);
    ``noise_std`` is in input units (N or N m); ``delay_steps`` holds the
    command back that many control periods (zeros before the first command).
    """

    name: ClassVar[str] = "actuator"

    def __init__(
        self, saturation: float = 0.8, noise_std: float = 0.5, delay_steps: int = 1
    ) -> None:
        super().__init__()
        require(0 < saturation <= 1, f"actuator.saturation must be in (0, 1], got {saturation}")
        require(noise_std >= 0, f"actuator.noise_std must be >= 0, got {noise_std}")
        require(
            int(delay_steps) == delay_steps and delay_steps >= 0,
            f"actuator.delay_steps must be an integer >= 0, got {delay_steps}",
        )
        self.saturation = float(saturation)
        self.noise_std = float(noise_std)
        self.delay_steps = int(delay_steps)
        self._buffer = np.zeros((0, 0))

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self._buffer = np.zeros((n, self.delay_steps))

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        self._buffer[rows] = 0.0
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs) -> FloatArray:
        u = np.asarray(u, dtype=np.float64).reshape(-1, 1)
        if self.delay_steps:
            out = self._buffer[:, :1].copy()
            self._buffer = np.concatenate([self._buffer[:, 1:], u], axis=1)
            u = out
        if self.noise_std:
            u = u + self.noise_std * _normal_rows(rngs, 1)
        lim = self.saturation * self._nominal().input_limit
        return np.clip(u, -lim, lim)

    def describe(self) -> dict[str, Any]:
        return {
            "disturbance": self.name,
            "saturation": self.saturation,
            "noise_std": self.noise_std,
            "delay_steps": self.delay_steps,
        }


class Combined(Disturbance):
    """Several disturbances at once, applied in the order given."""

    name: ClassVar[str] = "combined"

    def __init__(self, parts: list[Disturbance]) -> None:
        super().__init__()
        require(len(parts) > 0, "combined needs at least one component")
        names = [p.name for p in parts]
        require(names.count("param_mismatch") <= 1, "combined may hold at most one param_mismatch")
        self.parts = parts

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        for p in self.parts:
            p.bind(plant, n)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        for p in self.parts:
            x0 = p.reset_rows(rows, x0, rngs)
        return x0

    def params(self) -> PlantParams:
        for p in self.parts:
            if isinstance(p, ParamMismatch):
                return p.params()
        return self._nominal().params

    def force(self, t: FloatArray) -> FloatArray | None:
        ws = [w for w in (p.force(t) for p in self.parts) if w is not None]
        return sum(ws[1:], ws[0]) if ws else None

    def actuate(self, u: FloatArray, rngs: Rngs) -> FloatArray:
        for p in self.parts:
            u = p.actuate(u, rngs)
        return u

    def measure(self, x: FloatArray, rngs: Rngs) -> FloatArray:
        for p in self.parts:
            x = p.measure(x, rngs)
        return x

    def measurement_std(self) -> FloatArray | None:
        stds = [s for s in (p.measurement_std() for p in self.parts) if s is not None]
        return np.sqrt(sum(s**2 for s in stds)) if stds else None  # independent noises add

    def describe(self) -> dict[str, Any]:
        return {"disturbance": self.name, "parts": [p.describe() for p in self.parts]}
