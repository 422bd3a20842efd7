"""The exported estimator at run time: the Kalman filter with the plant model, or none."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hppo.deploy.plants import ARITHMETIC, Model, wrap


class Kalman:
    """The stationary Kalman filter with the nonlinear model as predictor.

    As :class:`hppo.estimation.KalmanFilter`: ``x = f_d(x, u) + M (y - C f_d(x, u))``;
    with ``delay_steps`` ``D > 0`` the filter runs on the state ``D`` periods ago and the
    estimate is that state predicted through the ``D`` inputs commanded since.  A gain of
    six rows is a disturbance observer's: its last two correct the estimated generalised
    forces ``w``, which the model predicts with.  ``delay_steps`` a list: a bank of such
    filters, one per delay, the estimate the member's whose innovations, over
    ``design_sensor_std`` and forgotten with ``delay_memory`` [s], are smallest, changing
    when another's are below ``delay_switch`` times the told one's (the first at the start).
    """

    def __init__(self, spec: Mapping[str, Any], model: Model) -> None:
        self.model = model
        self.channels = [int(c) for c in spec["channels"]]
        self.M = np.asarray(spec["M"], dtype=np.float64)
        self.angles = [i for i, c in enumerate(self.channels) if c in model.angle_index]
        steps = spec.get("delay_steps", 0)
        self.bank = [int(d) for d in steps] if isinstance(steps, list) else [int(steps)]
        self.delay_steps = max(self.bank)
        std = np.asarray(spec.get("design_sensor_std", [1.0] * 4), dtype=np.float64)
        self.inv_std = 1.0 / np.maximum(std[self.channels], 1e-6)
        self.decay = float(np.exp(-model.dt / float(spec.get("delay_memory", 2.0))))
        self.switch = float(spec.get("delay_switch", 0.5))
        self.reset(np.zeros(4))

    def reset(self, y: np.ndarray) -> None:
        """Start from the measurement ``y``: its measured channels, the others 0."""
        self.x = np.zeros(4)
        self.x[self.channels] = np.asarray(y, dtype=np.float64)[self.channels]
        self.lags = [self.x.copy() for _ in self.bank]  # each member's delayed state
        self.inputs = [0.0] * (self.delay_steps + 1)  # the last max(D) + 1 inputs, oldest first
        self.ws = [(0.0, 0.0) for _ in self.bank]  # each member's generalised forces
        self.scores = [0.0] * len(self.bank)
        self.current = 0

    @property
    def lag(self) -> np.ndarray:
        """The told member's estimate of the delayed state."""
        return self.lags[self.current]

    @property
    def w(self) -> tuple[float, float]:
        """The told member's estimated generalised forces (a disturbance observer's)."""
        return self.ws[self.current]

    def update(self, y: np.ndarray, u: float) -> None:
        """One period: predict with the model and input ``u``, correct with ``y`` (angles wrapped).

        A non-finite estimate (or a prediction whose arithmetic fails) restarts from the
        measurement, as hppo's filter does.
        """
        self.inputs = [*self.inputs[1:], float(u)]
        last = len(self.inputs) - 1
        for k, d in enumerate(self.bank):
            self.lags[k], self.ws[k], nu = self._corrected(k, y, self.inputs[last - d])
            if len(self.bank) > 1:
                s = float(np.sum((nu * self.inv_std) ** 2))
                self.scores[k] = self.decay * self.scores[k] + (s if np.isfinite(s) else 1e300)
        if len(self.bank) > 1:
            best = int(np.argmin(self.scores))
            if self.scores[best] < self.switch * self.scores[self.current]:
                self.current = best
        self.x = self._ahead()

    def _ahead(self) -> np.ndarray:
        """The told delayed estimate predicted through the inputs since (itself if that fails)."""
        x, d = self.lag, self.bank[self.current]
        try:
            for v in self.inputs[len(self.inputs) - d :]:
                x = self.model.step(x, v, self.w)
                for i in self.model.angle_index:
                    x[i] = wrap(x[i])
        except ARITHMETIC:
            return self.lag
        return x if np.all(np.isfinite(x)) else self.lag

    def _corrected(self, k: int, y: np.ndarray,
                   u: float) -> tuple[np.ndarray, tuple[float, float], np.ndarray]:  # fmt: skip
        """Member ``k``'s delayed estimate predicted with ``u`` and corrected with ``y``.

        Also its forces and its innovation (NaN where the prediction failed).
        """
        w = self.ws[k]
        nu = np.full(len(self.channels), np.nan)
        try:
            prior = self.model.step(self.lags[k], u, w)
            nu = np.asarray(y, dtype=np.float64)[self.channels] - prior[self.channels]
            for i in self.angles:
                nu[i] = wrap(nu[i])
            post = np.r_[prior, w][: len(self.M)] + nu @ self.M.T
            for i in self.model.angle_index:
                post[i] = wrap(post[i])
        except ARITHMETIC:
            post = np.full(len(self.M), np.nan)
        if not np.all(np.isfinite(post)):  # restart from the measurement, as hppo does
            post = np.zeros(len(self.M))
            post[self.channels] = np.asarray(y, dtype=np.float64)[self.channels]
        if len(post) > 4:
            w = (float(post[4]), float(post[5]))
        return post[:4], w, nu

    def predict(self, u: float) -> None:
        """A period without a measurement: the model's prediction with input ``u``.

        Each member's estimate is kept where its prediction fails or is not finite; the
        scores do not change.
        """
        self.inputs = [*self.inputs[1:], float(u)]
        last = len(self.inputs) - 1
        for k, d in enumerate(self.bank):
            try:
                prior = self.model.step(self.lags[k], self.inputs[last - d], self.ws[k])
            except ARITHMETIC:
                continue
            if np.all(np.isfinite(prior)):
                self.lags[k] = prior
        self.x = self._ahead()


class Passthrough:
    """No estimator: the controller sees the measurement."""

    def __init__(self) -> None:
        self.x = np.zeros(4)

    def reset(self, y: np.ndarray) -> None:
        """Start from the measurement ``y`` (a copy)."""
        self.x = np.asarray(y, dtype=np.float64).copy()

    def update(self, y: np.ndarray, u: float) -> None:
        """The estimate is the measurement ``y`` (a copy); ``u`` is not used."""
        self.x = np.asarray(y, dtype=np.float64).copy()

    def predict(self, u: float) -> None:
        """A period without a measurement: the estimate stays the last measurement."""
