"""The sensor (the ``measure`` hook; ``advanced`` for a delay): what the controller sees.

What the controller sees of the true state, which stays untouched.

The named sensor levels (:func:`sensor_stds`: a real rig's encoders, or the harsher level
of earlier releases) and what an estimator is designed for (:func:`default_sensor_std`);
:class:`SensorNoise`, Gaussian noise on the measured channels; :class:`MeasurementDelay`,
the state of some control periods ago.  The compiled hooks (:mod:`hppo.disturbances.hooks`,
numba) are imported by the methods that use them, so building a sensor, and checking its
settings, needs numpy only.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.common import (
    _channel_vector,
    _draw_levels,
    _level_range,
    _levels,
    _normal_rows,
    _per_kind,
    _per_row,
    _plain,
)
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import require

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
        """(angle, rate, position, velocity) standard deviations, once bound to a plant.

        Floats, or (n,) arrays for the values given per row.
        """
        level = sensor_stds(self.level, self._nominal().dt)
        out = [self._given.get(k, self.scale * v) for k, v in zip(self._KINDS, level)]
        return tuple(float(v) if np.ndim(v) == 0 else v for v in out)  # type: ignore[return-value]

    def bind(self, plant: Plant[Any], n: int) -> None:
        """Attach to ``plant`` for ``n`` rows: each channel's standard deviation (per row)."""
        super().bind(plant, n)
        if not self.per_row:
            self.std = _channel_vector(plant, *self.stds)
            return
        cols = [_per_row(np.asarray(v, dtype=np.float64), n, f"sensor_noise.{k}")
                for k, v in zip(self._KINDS, self.stds)]  # fmt: skip
        self.std = np.stack([_channel_vector(plant, *row) for row in zip(*cols)])

    def measurement_std(self) -> FloatArray | None:
        """The noise's standard deviations (4,), or None if given per row (design: ``encoder``)."""
        return None if self.per_row else self.std.copy()

    def hook_fields(self) -> dict[str, Any]:
        """The compiled ``measure`` op and its standard deviations; nothing when they are all 0."""
        if not np.any(self.std):
            return {}
        from hppo.disturbances import hooks

        return {"measure": [hooks.NOISE], "noise_std": self.std.reshape(-1, 4)}

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """``x`` plus Gaussian noise from each row's generator, as a new array (``x`` unchanged)."""
        if not np.any(self.std):
            return x
        std = self.std if not self.per_row or rows is None else self.std[rows]
        return x + _normal_rows(rngs, 4) * std  # a new array: x is not modified

    def describe(self) -> dict[str, Any]:
        """Name, level, scale and standard deviations by channel kind (given ones until bound)."""
        d: dict[str, Any] = {"disturbance": self.name, "level": self.level, "scale": self.scale}
        if self.plant is None:
            return d | {k: _plain(v) for k, v in self._given.items()}
        stds = [v if np.ndim(v) == 0 else _plain(np.asarray(v)) for v in self.stds]
        return d | _per_kind(self.plant, self._KINDS, tuple(stds))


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
        """Attach to ``plant`` for ``n`` rows: each row's delay in whole periods and its history."""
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
        """New episodes in ``rows``: histories refilled at the first measurement; delays drawn.

        With ``delay_range``, each row draws its delay from its generator.
        """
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
        """Append the true states ``x`` the period of ``rows`` ended in to their histories."""
        rows = np.arange(self.n) if rows is None else np.asarray(rows)
        self._fill(x, rows)  # (a row stepped before it was ever measured)
        self._at[rows] = (self._at[rows] + 1) % self._buf.shape[1]
        self._buf[rows, self._at[rows]] = x

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """The states each row's delay ago (``channels="rates"``: only the rates held back)."""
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
        """The compiled ``measure`` op and its arrays: histories, their heads, delays, the rates."""
        rates = [] if self.channels == "all" else list(self._nominal().rate_index)
        from hppo.disturbances import hooks

        return {"measure": [hooks.DELAY], "delay_buffer": self._buf, "delay_at": self._at,
                "delay_steps": self.steps, "delay_fresh": self._fresh,
                "delay_rates": np.array(rates, dtype=np.int64)}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """Name, ``delay`` (or ``delay_range``) and ``channels`` as plain data, for reports."""
        if self.delay_range is not None:
            return {"disturbance": self.name, "delay_range": list(self.delay_range),
                    "channels": self.channels}  # fmt: skip
        return {"disturbance": self.name, "delay": _plain(self.delay), "channels": self.channels}
