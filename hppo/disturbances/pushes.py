"""Pushes (the ``force`` hook): generalised external forces on the plant's coordinates.

:class:`Impulse` is one constant push over a window; :class:`Pulses` are random Gaussian
torque pulses, each episode its own profile (RealAIGym's perturbation test).  The compiled
pulse forces (:mod:`hppo.disturbances.hooks`, numba) are imported where they run, so
building a push, and checking its settings, needs numpy only.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np

from hppo.disturbances.base import Disturbance, Rngs
from hppo.disturbances.common import _span
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import require

#: the push's default size per plant [N on the cart / N m on the acrobot's shoulder]: the
#: paper's 5 N; for the acrobot (10 N m at the elbow) a push its balancers can absorb; for
#: the pendubot (its actuated shoulder pushed) 1 N m: LQR and the designed SMC held 20 of 20
#: balance episodes from seed 100 under it (task.angle_limit=20), 2 N m defeats the SMC
IMPULSE_MAGNITUDE: dict[str, float] = {"cartpole": 5.0, "acrobot": 0.2, "pendubot": 1.0}


class Impulse(Disturbance):
    """A push: a constant generalised force on one coordinate over a time window.

    For the cart–pole, coordinate 0 is the cart (a force [N]); for the acrobot
    it is the unactuated shoulder (a torque [N m]), for the pendubot its actuated one.
    ``magnitude`` None: the plant's :data:`IMPULSE_MAGNITUDE` (known once bound).  The
    force is sampled at the start of each control period and held over it (like the
    input), so the momentum it adds is ``magnitude * duration`` when both window ends
    fall on control instants.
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
        """The compiled record's push: start, duration, coordinate and magnitude; forces on."""
        imp = [self.start, self.duration, float(self.coordinate), self.magnitude]
        return {"impulse": np.array(imp), "has_forces": True}

    def force(self, t: FloatArray) -> FloatArray | None:
        """The push on its coordinate while ``t`` is in ``[start, start + duration)``, else 0."""
        t = np.asarray(t, dtype=np.float64)
        eps = 1e-9  # control instants are sums of dt: compare with a tolerance
        on = (t >= self.start - eps) & (t < self.start + self.duration - eps)
        w = np.zeros((t.shape[0], 2))
        w[:, self.coordinate] = np.where(on, self.magnitude, 0.0)
        return w

    def describe(self) -> dict[str, Any]:
        """Name, ``magnitude`` (None if not given, until bound), window and coordinate."""
        bound = self.plant is not None or self._magnitude is not None
        return {
            "disturbance": self.name,
            "magnitude": self.magnitude if bound else None,
            "start": self.start,
            "duration": self.duration,
            "coordinate": self.coordinate,
        }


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
        """Attach to ``plant`` for ``n`` rows, no pulse yet (centres at infinity)."""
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
        """New episodes in ``rows``: each draws its pulse :meth:`profile` from its generator."""
        for i, r in zip(rows, rngs):
            self.mu[i], self.sigma[i], self.amp[i] = self.profile(r)
        return x0

    def force(self, t: FloatArray) -> FloatArray | None:
        """Every row's pulses summed on each coordinate at times ``t`` (compiled), shape (n, 2)."""
        t = np.ascontiguousarray(t, dtype=np.float64)
        from hppo.disturbances import hooks

        return hooks.pulse_forces(t, self.mu, self.sigma, self.amp)  # type: ignore[no-any-return]

    def hook_fields(self) -> dict[str, Any]:
        """The compiled record's pulse centres, widths and sizes per row; forces on."""
        return {"pulse_mu": self.mu, "pulse_sigma": self.sigma, "pulse_amp": self.amp,
                "has_forces": True}  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """Name and the pulses' settings as plain data, for reports."""
        return {"disturbance": self.name, "per_coordinate": self.per_coordinate,
                "min_gap": self.min_gap, "width": list(self.width),
                "amplitude": list(self.amplitude), "horizon": self.horizon}  # fmt: skip
