r"""Estimators: what a controller is told about the state, from what the sensors measured.

An estimator keeps one estimate per batch row.  Once per control period the
batch tells it the input commanded over the period that just ended and the
measurement at its end (:meth:`Estimator.update`); at an episode start, the
first measurement (:meth:`Estimator.reset_rows`).  Controllers then see
:meth:`Estimator.estimate` instead of the measurement.

- :class:`Estimator` (``none``): the controller sees the measurement itself,
  every channel, noise included.
- :class:`KalmanFilter` (``kalman``): a stationary Kalman filter whose gain is
  designed with python-control on the plant's linearisation about upright,
  discretised at the control period, with the sensor's noise covariance; the
  *nonlinear* plant model predicts.  The sensor model (``measured``) says which
  channels it uses: ``positions`` (the angles and the cart's position, as
  encoders give them; the rates are estimated) or ``all``.

The filter, per row and period (:math:`\ominus`: angles wrapped to (-pi, pi]):

.. math::

    \hat x_k^- = f_d(\hat x_{k-1}, u_{k-1}),\qquad
    \hat x_k = \hat x_k^- + M\,(y_k \ominus C \hat x_k^-)

with :math:`f_d` one control period of the controller's plant model (RK4, input
held) and :math:`M` from :func:`hppo.controllers.linear.kalman_design`.
Process noise: a random generalised acceleration held over each period on every
coordinate, standard deviation ``process_std`` — what the model does not know
(parameter errors, friction, pushes).

With ``disturbance_std > 0`` the filter is also a **disturbance observer** (the paper's
future work: a model-based observer of what its model leaves out): it estimates the two
generalised forces ``w`` on the joints (the cart–pole: the cart's force and the pole's
torque) as a random walk whose rate has standard deviation ``disturbance_std`` held over
each period, designed on the linearisation augmented with them,

.. math::

    \frac{d}{dt}\begin{bmatrix} x \\ w \end{bmatrix}
    = \begin{bmatrix} A & F \\ 0 & 0 \end{bmatrix}
      \begin{bmatrix} x \\ w \end{bmatrix} + \dots,\qquad
    F = \partial \dot x / \partial w,

and predicts with them (:mod:`hppo.estimation.filtering`): a push, friction or a
parameter error then moves the force estimate instead of the rate estimate.

The compiled filter (:mod:`hppo.estimation.filtering`, numba) is imported by the methods
that run it, so building an estimator, and checking its settings, needs numpy only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.linear import c2d, kalman_design
from hppo.plants.base import Plant
from hppo.plants.records import Integration
from hppo.types import FloatArray
from hppo.validation import require

if TYPE_CHECKING:  # the compiled filter (numba): imported by the methods that run it
    from hppo.estimation.filtering import Filter

#: sensor models: which channels the filter reads
MEASURED: tuple[str, ...] = ("positions", "all")
#: the smallest measurement standard deviation a filter is designed with (keeps R > 0)
STD_FLOOR = 1e-6
#: the largest process noise a Kalman filter is designed with (larger overflows its design)
MAX_PROCESS_STD = 1e6
#: which joints' generalised forces a disturbance observer estimates: both, or the one the
#: motor does not drive
DISTURBANCE_JOINTS: tuple[str, ...] = ("all", "passive")
#: the longest measurement delay a filter is built to predict through [s]
MAX_DELAY = 1.0
#: a bank of delays (``KalmanFilter(delays=...)``): how long its members' innovations are
#: remembered [s], and how much smaller another member's score must be to be told instead
DELAY_MEMORY = 2.0
DELAY_SWITCH = 0.5


class Estimator:
    """No estimator: controllers see the measurement (every channel, with its noise).

    The batch skips this one entirely (it measures lazily when observing);
    :meth:`update` and :meth:`estimate` still make it a working estimator
    for code that drives one directly.
    """

    name: ClassVar[str] = "none"
    #: the batch may skip it: the estimate is the measurement
    passthrough: ClassVar[bool] = True

    def __init__(self) -> None:
        self.plant: Plant[Any] | None = None
        self.n = 0
        self.x_hat = np.zeros((0, 4))

    def bind(self, plant: Plant[Any], n: int, sensor_std: FloatArray) -> None:
        """Design for the controller's ``plant`` model and a sensor of ``sensor_std`` (4,)."""
        self.plant = plant
        self.n = n
        self.x_hat = np.tile(plant.hanging, (n, 1))

    def reset_rows(self, rows: np.ndarray, y: FloatArray) -> None:
        """New episodes in ``rows``; ``y`` (len(rows), 4) is their first measurement."""
        self.x_hat[rows] = y

    def update(self, rows: np.ndarray, y: FloatArray, u: FloatArray) -> None:
        """A period ended in ``rows``: ``u`` (k,) was commanded over it, ``y`` measured after."""
        self.x_hat[rows] = y

    def estimate(self, rows: np.ndarray | None = None) -> FloatArray:
        """The estimates (n, 4), or those of ``rows``."""
        return self.x_hat.copy() if rows is None else self.x_hat[rows]

    def told_delays(self) -> FloatArray | None:
        """The delay [s] each row's estimate assumes now: a bank's told member's; else None."""
        return None

    def filter(self) -> Filter | None:
        """The estimator as the compiled control period reads it, or None (Python only).

        The record is :class:`hppo.estimation.filtering.Filter`.
        """
        if type(self).update is not Estimator.update:
            return None
        from hppo.estimation import filtering
        from hppo.estimation.filtering import Filter

        return Filter(kind=filtering.MEASUREMENT, x_hat=self.x_hat, lag=self.x_hat,
                      inputs=np.zeros((len(self.x_hat), 1)), forces=np.zeros((0, 2)),
                      gain=np.zeros((4, 0)),
                      channels=np.zeros(0, dtype=np.int64), angles=np.zeros(0, dtype=np.bool_),
                      delays=np.zeros(1, dtype=np.int64), scores=np.zeros((0, 1)),
                      current=np.zeros(0, dtype=np.int64), select=np.zeros(2),
                      params=np.zeros((1, 1)), integration=tuple(_NO_STEP))  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """The estimator's name as plain data, for reports."""
        return {"estimator": self.name}


_NO_STEP = Integration(kind=0, has_forces=False, dt=1.0, substeps=1, euler=True,
                       clip_rates=False, rate_limit_1=0.0, rate_limit_2=0.0)  # fmt: skip


class KalmanFilter(Estimator):
    """Stationary Kalman filter, nonlinear predictor (see the module docstring).

    Parameters
    ----------
    measured : {"positions", "all"}
        The sensor model: the channels the filter reads.  ``positions``: angles
        (and the cart's position); rates come from the filter.
    process_std : float
        Standard deviation of the process noise, a generalised acceleration
        held over each period on every coordinate [rad/s^2 or m/s^2].
    disturbance_std : float
        0 (default): no disturbance model.  > 0: the filter also estimates the generalised
        forces on the joints (a disturbance observer), modelled as a random walk whose rate
        of change, held over each period, has this standard deviation [N m/s or N/s].
    delay : float
        The measurement delay the filter assumes [s], rounded to whole control periods
        ``D``: it filters the state ``D`` periods ago and tells the controller that state
        predicted through the inputs commanded since (:mod:`hppo.estimation.filtering`).
        0: the filter of the equations above.
    delays : sequence of float, optional
        Instead of ``delay``, a bank: one such filter per assumed delay [s], each with its
        own estimate, fed the same measurements; the controller is told the member whose
        recent innovations are smallest (at first the first listed), so a filter designed
        once follows a delay it does not know (:mod:`hppo.estimation.filtering`).
    delay_memory : float
        A bank's memory of its members' innovations [s] (their squares forgotten with this
        time constant).
    delay_switch : float
        A bank tells another member once its score is below this fraction of the told
        member's, in (0, 1] (1: the least score at once).

    Attributes (after :meth:`bind`)
    -------------------------------
    M : ndarray (4, p), or (6, p) with a disturbance model
        Gain on the innovation of the ``p`` measured channels (the forces' in the last rows;
        a force it does not estimate has a row of zeros).
    P : ndarray (4 + k, 4 + k)
        Stationary covariance of the predicted state and the ``k`` forces it estimates
        (:meth:`force_joints`; 0 without a disturbance model).
    poles : ndarray (4 + k,)
        Estimator poles, eigenvalues of ``(I - M C) A_d`` of that design.
    forces : ndarray (n, 2 K)
        The estimated generalised forces of each row, a bank's ``K`` members' pairs one
        after another (zeros without a disturbance model).
    current : ndarray (n,)
        Which member of the bank each row's estimate is (0 for one filter).
    """

    name: ClassVar[str] = "kalman"
    passthrough: ClassVar[bool] = False

    def __init__(self, measured: str = "positions", process_std: float = 1.0,
                 delay: float = 0.0, disturbance_std: float = 0.0,
                 disturbance_joints: str = "all", delays: Sequence[float] | None = None,
                 delay_memory: float = DELAY_MEMORY,
                 delay_switch: float = DELAY_SWITCH) -> None:  # fmt: skip
        super().__init__()
        require(disturbance_joints in DISTURBANCE_JOINTS, "estimator.disturbance_joints must be "
                f"one of {list(DISTURBANCE_JOINTS)}, got {disturbance_joints!r}")  # fmt: skip
        self.disturbance_joints = disturbance_joints
        require(np.isfinite(disturbance_std) and 0.0 <= disturbance_std <= MAX_PROCESS_STD,
                f"estimator.disturbance_std must be between 0 (no disturbance observer) and "
                f"{MAX_PROCESS_STD:g}, got {disturbance_std}")  # fmt: skip
        self.disturbance_std = float(disturbance_std)
        self.forces = np.zeros((0, 2))
        require(delays is None or delay == 0, "estimator.delay and estimator.delays: give one "
                "(delays: a bank of filters, one per assumed delay)")  # fmt: skip
        bank = [float(delay)] if delays is None else _delays(delays)
        for d in bank:
            require(np.isfinite(d) and 0.0 <= d <= MAX_DELAY, "estimator.delay"
                    f"{'' if delays is None else 's'} must be between 0 and {MAX_DELAY:g} s, "
                    f"got {d if delays is None else list(delays)}")  # fmt: skip
        require(len(set(bank)) == len(bank),
                f"estimator.delays must differ from one another, got {bank}")  # fmt: skip
        require(np.isfinite(delay_memory) and delay_memory > 0,
                f"estimator.delay_memory must be > 0 s, got {delay_memory}")  # fmt: skip
        require(np.isfinite(delay_switch) and 0 < delay_switch <= 1,
                f"estimator.delay_switch must be in (0, 1], got {delay_switch}")  # fmt: skip
        #: the assumed delays [s]: one, or a bank's (its first told at the start)
        self.delays = tuple(bank)
        self.delay = self.delays[0]
        self.delay_memory = float(delay_memory)
        self.delay_switch = float(delay_switch)
        self.delay_steps = 0
        self.bank_steps: tuple[int, ...] = (0,)
        self._lag = np.zeros((0, 4))
        self._inputs = np.zeros((0, 1))
        self.current = np.zeros(0, dtype=np.int64)
        self._scores = np.zeros((0, 1))
        self._select = np.zeros(2)
        self._inv_std = np.zeros(0)
        require(measured in MEASURED, f"estimator.measured must be one of {list(MEASURED)}, "
                f"got {measured!r}")  # fmt: skip
        require(np.isfinite(process_std) and process_std > 0,
                f"estimator.process_std must be > 0, got {process_std}")  # fmt: skip
        # larger, the filter's design overflows (1e308)
        require(process_std <= MAX_PROCESS_STD, "estimator.process_std must be at most "
                f"{MAX_PROCESS_STD:g}, got {process_std!r}")  # fmt: skip
        self.measured = measured
        self.process_std = float(process_std)
        self.channels = np.zeros(0, dtype=np.int64)
        self.sensor_std = np.zeros(4)
        self.M = np.zeros((4, 0))
        self.P = np.zeros((4, 4))
        self.poles = np.zeros(4, dtype=complex)
        self._angles = np.zeros(0, dtype=bool)
        self._args: tuple[Any, ...] = ()

    def design(self, plant: Plant[Any], sensor_std: FloatArray) -> None:
        """The gain for ``plant``'s linearisation at upright and the sensor's noise."""
        n = plant.n_state
        rates = list(plant.rate_index)
        if self.measured == "all":
            self.channels = np.arange(n)
        else:
            self.channels = np.array([i for i in range(n) if i not in rates])
        joints = self.force_joints(plant)
        k = len(joints)
        A = observer_model(plant, joints)[0]
        G = np.zeros((n, len(rates)))
        G[rates, np.arange(len(rates))] = 1.0
        stds = [self.process_std] * len(rates)
        if k:  # the forces' own noise: each a random walk
            G = np.block([[G, np.zeros((n, k))], [np.zeros((k, len(rates))), np.eye(k)]])
            stds += [self.disturbance_std] * k
        Ad, Gd = c2d(A, G, plant.dt)  # the noise held over each period, like the input
        C = np.eye(len(A))[self.channels]
        std = np.maximum(np.asarray(sensor_std, dtype=np.float64)[self.channels], STD_FLOOR)
        self.sensor_std = np.asarray(sensor_std, dtype=np.float64).copy()
        QN = np.diag(np.square(stds))
        self._inv_std = 1.0 / std
        M, self.P, self.poles = kalman_design(Ad, Gd, C, QN, np.diag(std**2))
        if k:  # the compiled filter reads both forces' rows: a joint left out keeps 0
            self.M = np.zeros((n + 2, len(self.channels)))
            self.M[:n] = M[:n]
            self.M[n + np.asarray(joints)] = M[n:]
        else:
            self.M = M
        self._angles = np.isin(self.channels, plant.angle_index)

    def force_joints(self, plant: Plant[Any]) -> list[int]:
        """The joints whose generalised force the observer estimates (none without one)."""
        if self.disturbance_std == 0:
            return []
        if self.disturbance_joints == "all":
            return [0, 1]
        return [1 - int(getattr(plant, "input_joint", 0))]  # the cart-pole's force: the cart's

    def bind(self, plant: Plant[Any], n: int, sensor_std: FloatArray) -> None:
        """Design the gain for ``plant`` and ``sensor_std`` (:meth:`design`), and the predictor."""
        super().bind(plant, n, sensor_std)
        self.design(plant, sensor_std)
        # the predictor's step: the model's parameters, no external forces
        self._args = plant.step_args(1).plain()
        steps = tuple(round(d / plant.dt) for d in self.delays)
        require(len(set(steps)) == len(steps), f"estimator.delays {list(self.delays)} s are "
                f"not all different in whole control periods of {plant.dt:g} s: make them "
                "differ by a period at least")  # fmt: skip
        self.bank_steps, self.delay_steps = steps, steps[0]
        k = len(steps)
        single = k == 1 and steps[0] == 0
        self._lag = self.x_hat if single else np.tile(self.x_hat, (1, k))
        self._inputs = np.zeros((n, max(steps) + 1))
        self.forces = np.zeros((n, 2 * k))
        self._scores = np.zeros((n, k))
        self.current = np.zeros(n, dtype=np.int64)
        self._select = np.r_[np.exp(-plant.dt / self.delay_memory), self.delay_switch,
                             self._inv_std]  # fmt: skip

    def reset_rows(self, rows: np.ndarray, y: FloatArray) -> None:
        """New episodes in ``rows``: the measured channels of ``y``, the others 0 (forces 0)."""
        x = np.zeros((len(np.atleast_1d(rows)), 4))
        x[:, self.channels] = np.asarray(y)[:, self.channels]
        self.x_hat[rows] = x
        self._lag[rows] = np.tile(x, (1, len(self.bank_steps)))
        self._inputs[rows] = 0.0
        self.forces[rows] = 0.0
        self._scores[rows] = 0.0
        self.current[rows] = 0

    def update(self, rows: np.ndarray, y: FloatArray, u: FloatArray) -> None:
        """Predict and correct ``rows``.

        Compiled: :func:`hppo.estimation.filtering.kalman_rows`; a diverged row restarts
        from its measurement rather than poisoning the controller.
        """
        f = self.filter()
        assert f is not None and self.plant is not None, "bind() first"
        rows = np.atleast_1d(np.asarray(rows, dtype=np.int64))
        y = np.ascontiguousarray(np.asarray(y, dtype=np.float64).reshape(len(rows), 4))
        u = np.ascontiguousarray(np.asarray(u, dtype=np.float64).reshape(len(rows)))
        from hppo.estimation import filtering

        filtering.kalman_rows(tuple(f), rows, y, u)

    def told_delays(self) -> FloatArray | None:
        """A bank's told member's delay [s] per row (n,); None for a single filter."""
        if len(self.delays) == 1:
            return None
        return np.asarray(self.delays)[self.current]  # type: ignore[no-any-return]

    def filter(self) -> Filter | None:
        """The filter's gain, channels and predictor as compiled code reads them, or None.

        None when a subclass changed :meth:`update` (it then runs through Python).
        """
        if type(self).update is not KalmanFilter.update:
            return None
        args = self._args
        from hppo.estimation import filtering
        from hppo.estimation.filtering import Filter

        return Filter(kind=filtering.KALMAN, x_hat=self.x_hat, lag=self._lag,
                      inputs=self._inputs, forces=self.forces,
                      gain=np.ascontiguousarray(self.M, dtype=np.float64),
                      channels=np.ascontiguousarray(self.channels, dtype=np.int64),
                      angles=np.ascontiguousarray(self._angles, dtype=np.bool_),
                      delays=np.asarray(self.bank_steps, dtype=np.int64), scores=self._scores,
                      current=self.current, select=self._select,
                      params=args[0], integration=args[2])  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """Name, ``measured``, ``process_std`` and the sensor's design deviations, for reports."""
        out = {"estimator": self.name, "measured": self.measured,
               "process_std": self.process_std,
               "design_sensor_std": [float(v) for v in self.sensor_std]}  # fmt: skip
        if len(self.delays) > 1:
            out |= {"delay": list(self.delays), "delay_memory": self.delay_memory,
                    "delay_switch": self.delay_switch}  # fmt: skip
        elif self.delay > 0:
            out["delay"] = self.delay
        if self.disturbance_std > 0:
            out["disturbance_std"] = self.disturbance_std
            out["disturbance_joints"] = self.disturbance_joints
        return out


def _delays(delays: Any) -> list[float]:
    """A bank's delays as floats, or a one-line error naming what was given."""
    try:
        bank = [float(d) for d in delays]
    except (TypeError, ValueError):
        bank = []
    require(len(bank) >= 1 and not isinstance(delays, str), "estimator.delays must be a "
            f"list of delays [s], e.g. [0.01,0.02,0.03,0.04], got {delays!r}")  # fmt: skip
    return bank


def observer_model(plant: Plant[Any], joints: list[int]) -> tuple[FloatArray, FloatArray]:
    """``(A, B)`` of the upright linearisation with the forces on ``joints`` as more states.

    Each force is constant in the model (``dw/dt = 0``; the filter's noise moves it) and
    enters through :func:`force_matrix`; no joints: the plant's own ``A, B``.
    """
    A, B = plant.linearize("upright")
    k, n = len(joints), A.shape[0]
    if not k:
        return A, B
    A = np.block([[A, force_matrix(plant)[:, joints]], [np.zeros((k, n + k))]])
    return A, np.vstack([B, np.zeros((k, B.shape[1]))])


def force_matrix(plant: Plant[Any]) -> FloatArray:
    """``F = d(dx/dt)/dw`` (4, 2) at upright: how the two generalised forces move the state.

    Exact: the rates' accelerations are linear in ``w`` at a given state (``M(q)^-1 w``).
    """
    x = np.tile(plant.upright, (3, 1))
    w = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])
    f = plant.dynamics(0.0, x, np.zeros(3), plant.params, w)
    return np.asarray(f[1:] - f[0], dtype=np.float64).T


ESTIMATORS: dict[str, type[Estimator]] = {"none": Estimator, "kalman": KalmanFilter}
