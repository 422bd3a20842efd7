"""The disturbance scenarios of the SPEC: impulse, sensor noise, random start,
parameter mismatch, actuator imperfections, and their combination; and those of
RealAIGym's robustness protocol: torque noise, torque response, measurement
delay, Gaussian torque pulses and a true plant with other parameters.

Sizes given as arrays (one value per batch row) let one batch run every level
of a test; the sizes a user types are single values.  The compiled hooks
(:mod:`hppo.disturbances.hooks`, numba) are imported by the methods that use them,
so building a scenario, and checking its settings, needs numpy only."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from types import MappingProxyType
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


def _levels(name: str, value: Any, *, low: float = 0.0, high: float = np.inf,
            low_open: bool = False) -> FloatArray:  # fmt: skip
    """``value`` as a float array (0-d, or 1-d: one per row), every element checked in range."""
    v = np.asarray(value, dtype=np.float64)
    lo_ok = (v > low) if low_open else (v >= low)
    op = ">" if low_open else ">="
    rng = f"{op} {low:g}" + ("" if high == np.inf else f" and <= {high:g}")
    require(v.ndim <= 1 and bool(np.all(np.isfinite(v) & lo_ok & (v <= high))),
            f"{name} must be finite and {rng} (one value, or one per row), "
            f"got {value!r}")  # fmt: skip
    return v  # type: ignore[no-any-return]


def _per_row(v: FloatArray, n: int, name: str) -> FloatArray:
    """A 0-d or (n,) level as an (n,) array for a batch of ``n`` rows."""
    require(v.ndim == 0 or v.shape[0] == n,
            f"{name} has {v.size} values for a batch of {n} rows")  # fmt: skip
    return np.broadcast_to(v, (n,)).copy()


def _span(name: str, value: Any, *, low: float = 0.0, high: float = np.inf,
          low_open: bool = False) -> tuple[float, float]:  # fmt: skip
    """A ``[low, high]`` pair, both ends checked as a level (:func:`_levels`) and
    ``low <= high``."""
    pair = np.asarray(value, dtype=np.float64)
    require(pair.shape == (2,) and bool(pair[0] <= pair[1]),
            f"{name} must be [low, high] with low <= high, got {value!r}")  # fmt: skip
    _levels(name, pair.tolist(), low=low, high=high, low_open=low_open)
    return float(pair[0]), float(pair[1])


def _level_range(name: str, value: Any, *, low: float = 0.0, high: float = np.inf,
                 low_open: bool = False) -> tuple[float, float] | None:  # fmt: skip
    """A range of per-episode levels (:func:`_span`; None: not given)."""
    return None if value is None else _span(name, value, low=low, high=high, low_open=low_open)


def _draw_levels(span: tuple[float, float], rngs: Rngs) -> FloatArray:
    """One level per row, uniform in ``span``, from each row's generator."""
    lo, hi = span
    return np.array([lo + (hi - lo) * r.random() for r in rngs])


def _plain(v: FloatArray) -> Any:
    """A level for ``describe``: a float, or a list when it varies by row."""
    return float(v) if v.ndim == 0 else [float(a) for a in v]


#: the push's default size per plant [N on the cart / N m on the acrobot's shoulder]: the
#: paper's 5 N; for the acrobot (10 N m at the elbow) a push its balancers can absorb
IMPULSE_MAGNITUDE: dict[str, float] = {"cartpole": 5.0, "acrobot": 0.2}


#: what ``disturbance=robust`` (a ``combined`` with ``preset_parts: true``) adds per (plant,
#: preset) to its random start, parameter mismatch and sensor noise: components it lacks are
#: added, and fields a component leaves null take these values (:func:`preset_parts`).
#: ``realaigym``: the kinds of disturbance of RealAIGym's robustness protocol
#: (:mod:`hppo.evaluation.protocol`), each episode drawing its own level, so the policy
#: is trained on what it is scored on; the other presets add nothing.
ROBUST_PRESET_PARTS: dict[tuple[str, str], dict[str, dict[str, Any]]] = {
    ("acrobot", "realaigym"): {
        "torque_response": {"k_range": [0.3, 2.0]},
        "torque_noise": {"std_range": [0.0, 0.8]},
        "pulses": {"horizon": 20.0},
        "measurement_delay": {"delay_range": [0.0, 0.03]},
    },
}


def preset_parts(plant: Plant[Any], parts: dict[str, dict[str, Any]],
                 order: list[str]) -> dict[str, dict[str, Any]]:  # fmt: skip
    """``parts`` of a combined disturbance with the plant's :data:`ROBUST_PRESET_PARTS` merged
    in: a component given keeps every field it sets; in the order ``order`` (the components'
    order of application)."""
    extra = ROBUST_PRESET_PARTS.get((plant.name, str(plant.preset)), {})
    unknown = sorted(set(parts) - set(order))
    require(not unknown, f"combined: unknown component(s) {unknown}")
    merged = {k: {**extra.get(k, {}), **parts[k]} if k in parts else dict(extra[k])
              for k in order if k in parts or k in extra}  # fmt: skip
    return merged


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

    def hook_fields(self) -> dict[str, Any]:
        imp = [self.start, self.duration, float(self.coordinate), self.magnitude]
        return {"impulse": np.array(imp), "has_forces": True}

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
              values: tuple[Any, ...]) -> dict[str, Any]:  # fmt: skip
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
    kind (the last two only exist on the cart–pole); ``angle_std=0`` with a
    ``rate_std`` is noise on the rates only, RealAIGym's velocity-noise test.
    The ``encoder`` rates depend on the plant's control period, so the values
    are known once the disturbance is bound to a plant (:attr:`stds`).

    A given value may be an array, one per batch row; the estimator is then
    designed for the ``encoder`` sensor, as it is not told a test's noise level
    (:meth:`measurement_std` is None).
    """

    name: ClassVar[str] = "sensor_noise"
    _KINDS = ("angle_std", "rate_std", "position_std", "velocity_std")

    def __init__(
        self,
        level: str = "encoder",
        scale: float = 1.0,
        angle_std: Any = None,
        rate_std: Any = None,
        position_std: Any = None,
        velocity_std: Any = None,
    ) -> None:
        super().__init__()
        levels = list(SENSOR_LEVELS)
        require(level in levels, f"sensor_noise.level must be one of {levels}, got {level!r}")
        require(np.isfinite(scale) and scale >= 0, f"sensor_noise.scale must be >= 0, got {scale}")
        given = dict(zip(self._KINDS, (angle_std, rate_std, position_std, velocity_std)))
        self.level = str(level)
        self.scale = float(scale)
        self._given = {k: _levels(f"sensor_noise.{k}", v) for k, v in given.items()
                       if v is not None}  # fmt: skip
        self.per_row = any(v.ndim for v in self._given.values())
        self.std = np.zeros(4)

    @property
    def stds(self) -> tuple[Any, Any, Any, Any]:
        """(angle, rate, position, velocity) standard deviations, once bound to a plant
        (floats, or (n,) arrays for the values given per row)."""
        level = sensor_stds(self.level, self._nominal().dt)
        out = [self._given.get(k, self.scale * v) for k, v in zip(self._KINDS, level)]
        return tuple(float(v) if np.ndim(v) == 0 else v for v in out)  # type: ignore[return-value]

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        if not self.per_row:
            self.std = _channel_vector(plant, *self.stds)
            return
        cols = [_per_row(np.asarray(v, dtype=np.float64), n, f"sensor_noise.{k}")
                for k, v in zip(self._KINDS, self.stds)]  # fmt: skip
        self.std = np.stack([_channel_vector(plant, *row) for row in zip(*cols)])

    def measurement_std(self) -> FloatArray | None:
        return None if self.per_row else self.std.copy()

    def hook_fields(self) -> dict[str, Any]:
        if not np.any(self.std):
            return {}
        from hppo.disturbances import hooks

        return {"measure": [hooks.NOISE], "noise_std": self.std.reshape(-1, 4)}

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        if not np.any(self.std):
            return x
        std = self.std if not self.per_row or rows is None else self.std[rows]
        return x + _normal_rows(rngs, 4) * std  # a new array: x is not modified

    def describe(self) -> dict[str, Any]:
        d: dict[str, Any] = {"disturbance": self.name, "level": self.level, "scale": self.scale}
        if self.plant is None:
            return d | {k: _plain(v) for k, v in self._given.items()}
        stds = [v if np.ndim(v) == 0 else _plain(np.asarray(v)) for v in self.stds]
        return d | _per_kind(self.plant, self._KINDS, tuple(stds))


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
        #: the delay line per row, a ring buffer read and written at ``_head``
        self._buffer = np.zeros((0, 1))
        self._head = np.zeros(0, dtype=np.int64)

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self._buffer = np.zeros((n, max(self.delay_steps, 1)))
        self._head = np.zeros(n, dtype=np.int64)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        self._buffer[rows] = 0.0
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        u = np.asarray(u, dtype=np.float64).reshape(-1, 1)
        if self.delay_steps:
            idx = np.arange(self.n) if rows is None else np.asarray(rows)
            head = self._head[idx]
            out = self._buffer[idx, head][:, None]
            self._buffer[idx, head] = u[:, 0]
            self._head[idx] = (head + 1) % self.delay_steps
            u = out
        if self.noise_std:
            u = u + self.noise_std * _normal_rows(rngs, 1)
        lim = self.saturation * self._nominal().input_limit
        return np.clip(u, -lim, lim)

    def hook_fields(self) -> dict[str, Any]:
        from hppo.disturbances import hooks

        return {"actuate": [hooks.ACTUATOR], "actuator_buffer": self._buffer,
                "actuator_head": self._head,
                "actuator": np.array([self.saturation, self.noise_std,
                                      float(self.delay_steps)])}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        return {
            "disturbance": self.name,
            "saturation": self.saturation,
            "noise_std": self.noise_std,
            "delay_steps": self.delay_steps,
        }


class TorqueNoise(Disturbance):
    """Gaussian noise on the commanded input, before the actuator's limit clips it.

    ``std`` [N or N m]: one value, or one per row.  RealAIGym's torque-noise test.
    ``std_range`` ``[low, high]``: instead, every episode draws its own ``std``
    uniformly in it (from its row's generator, at its start): domain
    randomisation for training.
    """

    name: ClassVar[str] = "torque_noise"

    def __init__(self, std: Any = 0.5, std_range: Any = None) -> None:
        super().__init__()
        self.std = _levels("torque_noise.std", std)
        self.std_range = _level_range("torque_noise.std_range", std_range)
        self._std = np.zeros(0)

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self._std = _per_row(self.std, n, "torque_noise.std")

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        if self.std_range is not None and len(rows):
            self._std[rows] = _draw_levels(self.std_range, rngs)
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        u = np.asarray(u, dtype=np.float64).reshape(-1, 1)
        std = self._std if rows is None else self._std[rows]
        return u + std[:, None] * _normal_rows(rngs, 1)

    def hook_fields(self) -> dict[str, Any]:
        from hppo.disturbances import hooks

        return {"actuate": [hooks.TORQUE_NOISE], "torque_std": self._std}

    def describe(self) -> dict[str, Any]:
        if self.std_range is not None:
            return {"disturbance": self.name, "std_range": list(self.std_range)}
        return {"disturbance": self.name, "std": _plain(self.std)}


class TorqueResponse(Disturbance):
    """A motor that follows its command at a rate: ``u = u_prev + k (u_cmd - u_prev)``.

    ``u_prev`` is the input applied over the previous control period (0 at an
    episode's start), within the actuator's limit.  ``k`` < 1 lags, ``k`` > 1
    overshoots; one value, or one per row.  RealAIGym's torque-responsiveness test.
    ``k_range`` ``[low, high]``: instead, every episode draws its own ``k``
    uniformly in it (domain randomisation for training).
    """

    name: ClassVar[str] = "torque_response"

    def __init__(self, k: Any = 0.5, k_range: Any = None) -> None:
        super().__init__()
        self.k = _levels("torque_response.k", k, high=2.0, low_open=True)
        self.k_range = _level_range("torque_response.k_range", k_range, high=2.0,
                                    low_open=True)  # fmt: skip
        self._k = np.zeros(0)
        self._last = np.zeros(0)

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self._k = _per_row(self.k, n, "torque_response.k")
        self._last = np.zeros(n)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        self._last[rows] = 0.0
        if self.k_range is not None and len(rows):
            self._k[rows] = _draw_levels(self.k_range, rngs)
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        idx = slice(None) if rows is None else np.asarray(rows)
        lim = self._nominal().input_limit
        last = self._last[idx]
        last = np.clip(last + self._k[idx] * (u - last), -lim, lim)
        self._last[idx] = last
        return last.reshape(-1, 1)

    def hook_fields(self) -> dict[str, Any]:
        from hppo.disturbances import hooks

        return {"actuate": [hooks.TORQUE_RESPONSE], "response_k": self._k,
                "response_last": self._last}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        if self.k_range is not None:
            return {"disturbance": self.name, "k_range": list(self.k_range)}
        return {"disturbance": self.name, "k": _plain(self.k)}


#: which channels a measurement delay holds back
DELAYED: tuple[str, ...] = ("all", "rates")


class MeasurementDelay(Disturbance):
    """The sensors report the state of ``delay`` seconds ago.

    ``delay`` [s], one value or one per row, is held back in whole control
    periods, ``int(delay / dt)`` as RealAIGym counts them; before that much
    history exists the start state is reported.  ``channels``: ``all`` (angles
    and rates, their ``posvel``) or ``rates``.  ``delay_range`` ``[low, high]``:
    instead, every episode draws its own delay uniformly in it (domain
    randomisation for training).
    """

    name: ClassVar[str] = "measurement_delay"

    def __init__(self, delay: Any = 0.01, channels: str = "all", delay_range: Any = None) -> None:
        super().__init__()
        self.delay = _levels("measurement_delay.delay", delay, high=60.0)
        self.delay_range = _level_range("measurement_delay.delay_range", delay_range, high=60.0)
        require(channels in DELAYED,
                f"measurement_delay.channels must be one of {list(DELAYED)}, "
                f"got {channels!r}")  # fmt: skip
        self.channels = channels
        self.steps = np.zeros(0, dtype=np.int64)
        self._buf = np.zeros((0, 1, 4))
        self._at = np.zeros(0, dtype=np.int64)
        self._fresh = np.zeros(0, dtype=bool)

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self.steps = (_per_row(self.delay, n, "measurement_delay.delay") / plant.dt).astype(
            np.int64
        )
        longest = int(self.steps.max(initial=0))
        if self.delay_range is not None:
            longest = int(self.delay_range[1] / plant.dt)
        self._buf = np.zeros((n, longest + 1, plant.n_state))
        self._at = np.zeros(n, dtype=np.int64)
        self._fresh = np.ones(n, dtype=bool)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        self._fresh[rows] = True  # filled with the start state when first measured
        if self.delay_range is not None and len(rows):
            dt = self._nominal().dt
            self.steps[rows] = (_draw_levels(self.delay_range, rngs) / dt).astype(np.int64)
        return x0

    def _fill(self, x: FloatArray, rows: np.ndarray) -> None:
        new = self._fresh[rows]
        if new.any():
            self._buf[rows[new]] = np.asarray(x)[new][:, None, :]
            self._at[rows[new]] = 0
            self._fresh[rows[new]] = False

    def advanced(self, x: FloatArray, rows: np.ndarray | None = None) -> None:
        rows = np.arange(self.n) if rows is None else np.asarray(rows)
        self._fill(x, rows)  # (a row stepped before it was ever measured)
        self._at[rows] = (self._at[rows] + 1) % self._buf.shape[1]
        self._buf[rows, self._at[rows]] = x

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        rows = np.arange(self.n) if rows is None else np.asarray(rows)
        self._fill(x, rows)
        then = self._buf[rows, (self._at[rows] - self.steps[rows]) % self._buf.shape[1]]
        if self.channels == "all":
            return then
        y = np.array(x, dtype=np.float64, copy=True)
        rates = list(self._nominal().rate_index)
        y[:, rates] = then[:, rates]
        return y

    def hook_fields(self) -> dict[str, Any]:
        rates = [] if self.channels == "all" else list(self._nominal().rate_index)
        from hppo.disturbances import hooks

        return {"measure": [hooks.DELAY], "delay_buffer": self._buf, "delay_at": self._at,
                "delay_steps": self.steps, "delay_fresh": self._fresh,
                "delay_rates": np.array(rates, dtype=np.int64)}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        if self.delay_range is not None:
            return {"disturbance": self.name, "delay_range": list(self.delay_range),
                    "channels": self.channels}  # fmt: skip
        return {"disturbance": self.name, "delay": _plain(self.delay), "channels": self.channels}


class Pulses(Disturbance):
    """Random Gaussian torque pulses on every coordinate (RealAIGym's perturbation test).

    Each episode draws its own profile from its row's generator:
    ``per_coordinate`` pulses on each of the plant's two coordinates, their
    centres in ``(0, horizon)`` at least ``min_gap`` s apart from each other
    (all pulses, both coordinates) and from the start, widths ``sigma``
    uniform in ``width`` [s], sizes uniform in ``amplitude`` [N m or N] with a
    random sign.  Pulse ``j`` acts as ``a_j exp(-(t - mu_j)^2 / (2 sigma_j^2))``,
    sampled at each control period's start and held over it.
    """

    name: ClassVar[str] = "pulses"

    def __init__(self, per_coordinate: int = 3, min_gap: float = 1.0,
                 width: tuple[float, float] = (0.05, 0.1),
                 amplitude: tuple[float, float] = (0.5, 5.0),
                 horizon: float = 10.0) -> None:  # fmt: skip
        super().__init__()
        require(int(per_coordinate) == per_coordinate and per_coordinate >= 1,
                f"pulses.per_coordinate must be an integer >= 1, got {per_coordinate}")  # fmt: skip
        self.width = _span("pulses.width", width, low_open=True)
        self.amplitude = _span("pulses.amplitude", amplitude, low_open=True)
        k = 2 * int(per_coordinate)
        require(np.isfinite(horizon) and horizon > (k + 1) * min_gap and min_gap >= 0,
                f"pulses: {k} pulses {min_gap:g} s apart need pulses.horizon > "
                f"{(k + 1) * min_gap:g} s, got {horizon}")  # fmt: skip
        self.per_coordinate = int(per_coordinate)
        self.min_gap = float(min_gap)
        self.horizon = float(horizon)
        self.mu = self.sigma = self.amp = np.zeros((0, 2, self.per_coordinate))

    def bind(self, plant: Plant[Any], n: int) -> None:
        super().bind(plant, n)
        self.mu = np.full((n, 2, self.per_coordinate), np.inf)
        self.sigma = np.ones((n, 2, self.per_coordinate))
        self.amp = np.zeros((n, 2, self.per_coordinate))

    def profile(self, rng: np.random.Generator) -> tuple[FloatArray, FloatArray, FloatArray]:
        """One episode's pulses: centres, widths and signed sizes, each (2, per_coordinate)."""
        k, p = 2 * self.per_coordinate, self.per_coordinate
        room = (self.horizon - (k + 1) * self.min_gap) / k
        mu = np.cumsum(self.min_gap + rng.random(k) * room)
        rng.shuffle(mu)
        lo, hi = self.width
        sigma = lo + rng.random((2, p)) * (hi - lo)
        a_lo, a_hi = self.amplitude
        a = rng.uniform(-(a_hi - a_lo), a_hi - a_lo, size=(2, p))
        a += a_lo * np.where(a < 0, -1.0, 1.0)
        return mu.reshape(2, p), sigma, a

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        for i, r in zip(rows, rngs):
            self.mu[i], self.sigma[i], self.amp[i] = self.profile(r)
        return x0

    def force(self, t: FloatArray) -> FloatArray | None:
        t = np.ascontiguousarray(t, dtype=np.float64)
        from hppo.disturbances import hooks

        return hooks.pulse_forces(t, self.mu, self.sigma, self.amp)  # type: ignore[no-any-return]

    def hook_fields(self) -> dict[str, Any]:
        return {"pulse_mu": self.mu, "pulse_sigma": self.sigma, "pulse_amp": self.amp,
                "has_forces": True}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        return {"disturbance": self.name, "per_coordinate": self.per_coordinate,
                "min_gap": self.min_gap, "width": list(self.width),
                "amplitude": list(self.amplitude), "horizon": self.horizon}  # fmt: skip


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
        super().bind(plant, n)
        fields = {f.name for f in dataclasses.fields(plant.params)}
        unknown = sorted(set(self.values) - fields)
        require(not unknown, f"true_params.values: {unknown} are not {plant.name} parameters; "
                f"choose from {sorted(fields)}")  # fmt: skip
        changes = {k: _per_row(v, n, f"true_params.values.{k}") if v.ndim else float(v)
                   for k, v in self.values.items()}  # fmt: skip
        self._params = plant.params.replace(**changes)

    def params(self) -> PlantParams:
        if self._params is None:
            raise RuntimeError("true_params used before bind(plant, n)")
        return self._params

    def describe(self) -> dict[str, Any]:
        return {"disturbance": self.name, "values": {k: _plain(v) for k, v in self.values.items()}}


class Combined(Disturbance):
    """Several disturbances at once, applied in the order given."""

    name: ClassVar[str] = "combined"

    def __init__(self, parts: list[Disturbance]) -> None:
        super().__init__()
        require(len(parts) > 0, "combined needs at least one component")
        changing = [p.name for p in parts if "params" in p.overridden_hooks()]
        require(len(changing) <= 1,
                "combined may hold at most one scenario that changes the plant, "
                f"got {changing}")  # fmt: skip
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
            if "params" in p.overridden_hooks():
                return p.params()
        return self._nominal().params

    def force(self, t: FloatArray) -> FloatArray | None:
        ws = [w for w in (p.force(t) for p in self.parts) if w is not None]
        return sum(ws[1:], ws[0]) if ws else None

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        for p in self.parts:
            u = p.actuate(u, rngs, rows)
        return u

    def advanced(self, x: FloatArray, rows: np.ndarray | None = None) -> None:
        for p in self.parts:
            p.advanced(x, rows)

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        for p in self.parts:
            x = p.measure(x, rngs, rows)
        return x

    def measurement_std(self) -> FloatArray | None:
        stds = [s for s in (p.measurement_std() for p in self.parts) if s is not None]
        return np.sqrt(sum(s**2 for s in stds)) if stds else None  # independent noises add

    def describe(self) -> dict[str, Any]:
        return {"disturbance": self.name, "parts": [p.describe() for p in self.parts]}
