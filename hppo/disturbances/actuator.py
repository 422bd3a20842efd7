"""The actuator (the ``actuate`` hook): what the plant receives of the commanded input.

:class:`Actuator` lowers the saturation, adds noise and holds the command back whole
control periods; :class:`TorqueNoise` and :class:`TorqueResponse` are RealAIGym's
torque-noise and torque-responsiveness tests, their levels one, one per row, or drawn per
episode.  The compiled hooks (:mod:`hppo.disturbances.hooks`, numba) are imported by the
methods that use them, so building an actuator, and checking its settings, needs numpy
only.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.common import (
    _draw_levels,
    _level_range,
    _levels,
    _normal_rows,
    _per_row,
    _plain,
)
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import require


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
        """Attach to ``plant`` for ``n`` rows, with an empty delay line per row."""
        super().bind(plant, n)
        self._buffer = np.zeros((n, max(self.delay_steps, 1)))
        self._head = np.zeros(n, dtype=np.int64)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """Empty the delay lines of ``rows`` (zeros until their first command comes out)."""
        self._buffer[rows] = 0.0
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """The command ``delay_steps`` periods old, plus noise, clipped to the lowered limit.

        The delay lines of ``rows`` take in ``u``; the noise is drawn from each row's generator;
        the limit is ``saturation`` times the plant's input limit.
        """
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
        """The compiled ``actuate`` op and its arrays: delay lines, their heads, the settings."""
        from hppo.disturbances import hooks

        return {"actuate": [hooks.ACTUATOR], "actuator_buffer": self._buffer,
                "actuator_head": self._head,
                "actuator": np.array([self.saturation, self.noise_std,
                                      float(self.delay_steps)])}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """Name, ``saturation``, ``noise_std`` and ``delay_steps`` as plain data, for reports."""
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
        """Attach to ``plant`` for ``n`` rows, each row's ``std`` set (one value, or its own)."""
        super().bind(plant, n)
        self._std = _per_row(self.std, n, "torque_noise.std")

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """New episodes in ``rows``: with ``std_range``, each draws its ``std`` (its generator)."""
        if self.std_range is not None and len(rows):
            self._std[rows] = _draw_levels(self.std_range, rngs)
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """The commanded ``u`` plus Gaussian noise of each row's ``std``, not clipped here."""
        u = np.asarray(u, dtype=np.float64).reshape(-1, 1)
        std = self._std if rows is None else self._std[rows]
        return u + std[:, None] * _normal_rows(rngs, 1)

    def hook_fields(self) -> dict[str, Any]:
        """The compiled ``actuate`` op and its array: each row's ``std``."""
        from hppo.disturbances import hooks

        return {"actuate": [hooks.TORQUE_NOISE], "torque_std": self._std}

    def describe(self) -> dict[str, Any]:
        """Name and ``std`` (or ``std_range``) as plain data, for reports."""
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
        """Attach to ``plant`` for ``n`` rows, each row's ``k`` set and its last input 0."""
        super().bind(plant, n)
        self._k = _per_row(self.k, n, "torque_response.k")
        self._last = np.zeros(n)

    def reset_rows(self, rows: np.ndarray, x0: FloatArray, rngs: Rngs) -> FloatArray:
        """New episodes in ``rows``: last input 0; with ``k_range``, each draws its ``k``."""
        self._last[rows] = 0.0
        if self.k_range is not None and len(rows):
            self._k[rows] = _draw_levels(self.k_range, rngs)
        return x0

    def actuate(self, u: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        """``u_prev + k (u - u_prev)`` within the plant's input limit; it becomes ``u_prev``."""
        u = np.asarray(u, dtype=np.float64).reshape(-1)
        idx = slice(None) if rows is None else np.asarray(rows)
        lim = self._nominal().input_limit
        last = self._last[idx]
        last = np.clip(last + self._k[idx] * (u - last), -lim, lim)
        self._last[idx] = last
        return last.reshape(-1, 1)

    def hook_fields(self) -> dict[str, Any]:
        """The compiled ``actuate`` op and its arrays: each row's ``k`` and last input."""
        from hppo.disturbances import hooks

        return {"actuate": [hooks.TORQUE_RESPONSE], "response_k": self._k,
                "response_last": self._last}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """Name and ``k`` (or ``k_range``) as plain data, for reports."""
        if self.k_range is not None:
            return {"disturbance": self.name, "k_range": list(self.k_range)}
        return {"disturbance": self.name, "k": _plain(self.k)}
