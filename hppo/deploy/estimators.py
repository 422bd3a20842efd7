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
    forces ``w``, which the model predicts with.
    """

    def __init__(self, spec: Mapping[str, Any], model: Model) -> None:
        self.model = model
        self.channels = [int(c) for c in spec["channels"]]
        self.M = np.asarray(spec["M"], dtype=np.float64)
        self.angles = [i for i, c in enumerate(self.channels) if c in model.angle_index]
        self.delay_steps = int(spec.get("delay_steps", 0))
        self.x = np.zeros(4)
        self.lag = np.zeros(4)  # the filter's estimate of the delayed state
        self.inputs = [0.0] * (self.delay_steps + 1)  # the last D + 1 inputs, oldest first
        self.w = (0.0, 0.0)  # the estimated generalised forces (a disturbance observer's)

    def reset(self, y: np.ndarray) -> None:
        """Start from the measurement ``y``: its measured channels, the others 0."""
        self.x = np.zeros(4)
        self.x[self.channels] = np.asarray(y, dtype=np.float64)[self.channels]
        self.lag = self.x.copy()
        self.inputs = [0.0] * (self.delay_steps + 1)
        self.w = (0.0, 0.0)

    def update(self, y: np.ndarray, u: float) -> None:
        """One period: predict with the model and input ``u``, correct with ``y`` (angles wrapped).

        A non-finite estimate (or a prediction whose arithmetic fails) restarts from the
        measurement, as hppo's filter does.
        """
        self.inputs = [*self.inputs[1:], float(u)]
        self.lag = self._corrected(y, self.inputs[0])
        self.x = self._ahead()

    def _ahead(self) -> np.ndarray:
        """The delayed estimate predicted through the inputs since (itself if that fails)."""
        x = self.lag
        try:
            for v in self.inputs[1:]:
                x = self.model.step(x, v, self.w)
                for i in self.model.angle_index:
                    x[i] = wrap(x[i])
        except ARITHMETIC:
            return self.lag
        return x if np.all(np.isfinite(x)) else self.lag

    def _corrected(self, y: np.ndarray, u: float) -> np.ndarray:
        """The delayed estimate predicted with ``u`` and corrected with ``y``."""
        try:
            prior = self.model.step(self.lag, u, self.w)
            nu = np.asarray(y, dtype=np.float64)[self.channels] - prior[self.channels]
            for i in self.angles:
                nu[i] = wrap(nu[i])
            post = np.r_[prior, self.w][: len(self.M)] + nu @ self.M.T
            for i in self.model.angle_index:
                post[i] = wrap(post[i])
        except ARITHMETIC:
            post = np.full(len(self.M), np.nan)
        if not np.all(np.isfinite(post)):  # restart from the measurement, as hppo does
            post = np.zeros(len(self.M))
            post[self.channels] = np.asarray(y, dtype=np.float64)[self.channels]
        if len(post) > 4:
            self.w = (float(post[4]), float(post[5]))
        return post[:4]

    def predict(self, u: float) -> None:
        """A period without a measurement: the model's prediction with input ``u``.

        The estimate is kept where the prediction fails or is not finite.
        """
        self.inputs = [*self.inputs[1:], float(u)]
        try:
            prior = self.model.step(self.lag, self.inputs[0], self.w)
        except ARITHMETIC:
            return
        if np.all(np.isfinite(prior)):
            self.lag = prior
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
