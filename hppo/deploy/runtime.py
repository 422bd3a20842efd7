"""The exported controller at run time: numpy and onnxruntime, nothing else of hppo's stack.

:func:`load` reads a folder written by ``hppo export`` (``controller.json``, and
``policy.onnx`` for PPO and the hybrid) and returns a :class:`DeployedController`:
call :meth:`~DeployedController.step` once per control period with the
measurement and apply the input it returns over the next period.  It keeps its
own estimator state, the policy's held action (the policy acts every
``action_repeat`` periods) and the switch's mode, exactly as the in-process
chain sensor -> estimator -> controller does (``hppo evaluate``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal

import numpy as np

from hppo.deploy.checks import DeployError, measurement
from hppo.deploy.estimators import Kalman, Passthrough
from hppo.deploy.plants import ARITHMETIC, Model, wrap
from hppo.deploy.policy import Policy
from hppo.deploy.schema import read

#: observations are clipped to this (as hppo's env does)
OBS_BOUND = 1e6


def as_action(u: float, limit: float) -> float:
    """An input as a controller's ``predict`` returns it.

    ``u / limit`` clipped to [-1, 1] (0 if not finite), as float32.
    """
    a = u / limit
    a = min(max(a, -1.0), 1.0) if math.isfinite(a) else 0.0
    return float(np.float32(a))


class Balancer:
    """The designed sliding mode, the paper's, or LQR, from ``controller.json``."""

    def __init__(self, spec: Mapping[str, Any], model: Model) -> None:
        self.kind = str(spec["kind"])
        self.model = model
        self.spec = dict(spec)
        if self.kind == "lqr":
            self.K = np.asarray(spec["K"], dtype=np.float64)
        elif self.kind == "smc_designed":
            self.c = np.asarray(spec["c"], dtype=np.float64)
            self.k, self.eta, self.phi = float(spec["k"]), float(spec["eta"]), float(spec["phi"])
            self.rho = float(spec["min_gain_ratio"])
        elif self.kind == "smc_paper":
            self.pairs = [tuple(p) for p in spec["pairs"]]
            self.lambdas = [float(v) for v in spec["lambdas"]]
            self.gains = [float(v) for v in spec["gains"]]
            self.weights = [float(v) for v in spec["weights"]]
            self.error_sign = float(spec["error_sign"])
            self.eta, self.phi = float(spec["eta"]), float(spec["phi"])
        else:
            raise DeployError(f"unknown balancer {self.kind!r} in controller.json")

    def control(self, x: np.ndarray) -> float:
        """The input [N or N m] for the state ``x`` (unclipped)."""
        e = self.model.error(x)
        if self.kind == "lqr":
            return float(-(e @ self.K))
        if self.kind == "smc_designed":
            s = float(e @ self.c)
            reach = self.eta * min(max(s / self.phi, -1.0), 1.0)
            f0 = self.model.derivatives(x, 0.0)
            g = self.model.derivatives(x, 1.0) - f0
            cf0, cg = float(f0 @ self.c), float(g @ self.c)
            cg = cg if cg >= self.rho else self.rho
            return -(cf0 + self.k * s + reach) / cg
        si = [
            self.error_sign * (e[r] + lam * e[a]) for (a, r), lam in zip(self.pairs, self.lambdas)
        ]
        s = sum(w * v for w, v in zip(self.weights, si))
        reach = self.eta * min(max(s / self.phi, -1.0), 1.0)
        return -sum(k * v for k, v in zip(self.gains, si)) - reach

    def act(self, x: np.ndarray) -> float:
        """The balancer's input for state ``x`` as an action (:func:`as_action`)."""
        return as_action(self.control(x), self.model.input_limit)


#: a state this close to rest gets the acrobot swing-up's kick (hppo's ``_REST_TOL``)
REST_TOL = 1e-9


class SwingUp:
    """The energy swing-up (:mod:`hppo.controllers.energy`) of each plant.

    The acrobot's through collocated partial feedback linearisation (variants hybrid,
    xin_kaneda, atan, energy), the pendubot's likewise of its shoulder
    (:mod:`hppo.controllers.pendubot_energy`), the cart-pole's Åström–Furuta law.
    """

    def __init__(self, spec: Mapping[str, Any], model: Model) -> None:
        self.kind = str(spec["kind"])
        if self.kind not in ("energy_acrobot", "energy_cartpole", "energy_pendubot"):
            raise DeployError(f"unknown swing-up {self.kind!r} in controller.json")
        self.variant = str(spec.get("variant", ""))
        self.s: dict[str, float] = {k: float(v) for k, v in spec.items()
                                    if k not in ("kind", "variant")}  # fmt: skip
        self.model = model

    def _split(self, x: np.ndarray, index: int) -> tuple[np.ndarray, float, float]:
        f0 = self.model.derivatives(x, 0.0)
        f1 = self.model.derivatives(x, 1.0)
        return f0, float(f0[index]), float(f1[index] - f0[index])

    def control(self, x: np.ndarray) -> float:
        """The swing-up's input [N or N m] for state ``x``, within the input limit."""
        s, lim = self.s, self.model.input_limit
        if self.kind == "energy_cartpole":
            z = float(x[3]) * math.cos(float(x[2]))
            sg = math.tanh(z / s["smoothing"]) if s["smoothing"] > 0 else float(np.sign(z))
            sg = 1.0 if abs(z) <= REST_TOL else sg
            e = 0.5 * s["pole_inertia_pivot"] * float(x[3]) ** 2 - s["upright_energy"] * math.cos(
                float(x[2]))  # fmt: skip
            a = (s["energy_gain"] * (e - s["upright_energy"]) / s["upright_energy"] * sg
                 - s["position_gain"] * float(x[0]) - s["velocity_gain"] * float(x[1]))  # fmt: skip
            a = min(max(a, -s["accel_limit"]), s["accel_limit"])
            _, f0, g = self._split(x, 1)
            return min(max((a - f0) / g, -lim), lim)
        if self.kind == "energy_pendubot":
            e_err = self.model.energy(x) - s["top_energy"]
            v1 = (-s["kp"] * wrap(float(x[0]) - math.pi) - s["kd"] * float(x[2])
                  + s["energy_gain"] * e_err * float(x[3]))  # fmt: skip
            _, f01, g1 = self._split(x, 2)
            return float(min(max((v1 - f01) / g1, -lim), lim))
        f0v, f02, g2 = self._split(x, 3)
        M = self.model.mass_matrix(x)
        b = -(M @ f0v[2:4])
        m11, m12, m21, m22 = M[0, 0], M[0, 1], M[1, 0], M[1, 1]
        energy = self.model.energy(x)
        e_err = energy - s["top_energy"]
        th2 = wrap(float(x[1]))

        def atan_v2() -> float:
            es = 0.5 * (s["top_energy"] - s["bottom_energy"])
            scale = 1.0 if math.isinf(s["energy_gain"]) else min(max(
                -s["energy_gain"] * e_err / es, -1.0), 1.0)  # fmt: skip
            th2_d = s["alpha"] * (2.0 / math.pi) * math.atan(float(x[2]) / s["rate_scale"]) * scale
            return s["kp"] * (th2_d - th2) - s["kd"] * float(x[3])

        def xk_v2() -> float:
            pd = s["xk_kv"] * float(x[3]) + s["xk_kp"] * th2
            return (f02 * e_err - g2 * pd) / (e_err + s["xk_kd"] * g2)

        variant = self.variant
        if variant == "atan":
            v2 = atan_v2()
        elif variant == "xin_kaneda":
            v2 = xk_v2()
        elif variant == "hybrid":
            use_xk = energy < s["pump_energy"] or energy > s["excess_energy"]
            v2 = xk_v2() if use_xk else atan_v2()
        else:
            v2 = (-s["kp"] * th2 - s["kd"] * float(x[3])
                  + s["energy_gain"] * e_err * min(max(float(x[2]), -1.0), 1.0))  # fmt: skip
        tau = (m22 - m21 * m12 / m11) * v2 + b[1] - m21 / m11 * b[0]
        rest = abs(float(x[2])) <= REST_TOL and abs(float(x[3])) <= REST_TOL
        if rest and energy < s["top_energy"] - 1e-9:
            tau = s["kick"]
        return float(min(max(tau, -lim), lim))

    def act(self, x: np.ndarray) -> float:
        """The swing-up's input for state ``x`` as an action (:func:`as_action`)."""
        return as_action(self.control(x), self.model.input_limit)


class Switch:
    """The hand-over rule: verticality (with a latch or a release level) or an LQR level set.

    With its hand-over (``handover`` [s], 0: at once): the factor ``carry`` by which the
    difference carried over at a switch shrinks each period.
    """

    def __init__(self, spec: Mapping[str, Any], model: Model) -> None:
        self.kind = str(spec["kind"])
        self.model = model
        h = float(spec.get("handover", 0.0))
        self.carry = float(np.exp(-model.dt / h)) if h > 0 else 0.0
        if self.kind == "verticality":
            self.threshold = float(spec["threshold"])
            self.release = None if spec["release"] is None else float(spec["release"])
            self.latch = bool(spec["latch"])
        elif self.kind == "levelset":
            self.P = np.asarray(spec["P"], dtype=np.float64)
            self.c = float(spec["c"])
            self.release_c = None if spec["release_c"] is None else float(spec["release_c"])
        else:
            raise DeployError(f"unknown switch {self.kind!r} in controller.json")

    def update(self, x: np.ndarray, balancing: bool) -> bool:
        """The new mode (True: balancing) for state ``x`` and the current mode ``balancing``."""
        if self.kind == "verticality":
            v = self.model.verticality(x)
            on = v > self.threshold
            if self.latch:
                return balancing or on
            assert self.release is not None
            return v >= self.release if balancing else on
        e = self.model.error(x)
        V = float(e @ self.P @ e)
        on = V < self.c
        if self.release_c is None:
            return balancing or on
        return V <= self.release_c if balancing else on


#: what :meth:`DeployedController.step` does with a measurement :func:`measurement` refuses
ON_BAD_MEASUREMENT = ("raise", "zero")


def _safe(law: Balancer | SwingUp, x: np.ndarray) -> float:
    """``law.act(x)``, or 0 where its arithmetic fails (see :data:`ARITHMETIC`)."""
    try:
        return law.act(x)
    except ARITHMETIC:
        return 0.0


class DeployedController:
    """One exported controller, one plant: :meth:`step` per control period.

    Parameters
    ----------
    folder : str or Path
        A folder written by ``hppo export``; its ``controller.json`` is checked
        against :mod:`hppo.deploy.schema` (a :class:`DeployError` names the field).
    on_bad_measurement : {"raise", "zero"}
        What :meth:`step` does with a measurement that is not 4 finite numbers:
        ``"raise"`` (default) a :class:`DeployError`; ``"zero"`` returns the input 0
        for that period, the estimator predicting through it without a correction
        (the Kalman filter; no estimator keeps the last measurement) and the mode
        and the policy's held action unchanged.

    Attributes
    ----------
    dt : float
        The control period [s]: call :meth:`step` every ``dt``.
    input_limit : float
        |u| never exceeds it.
    mode : int
        0 swing-up (the policy), 1 balancing (hybrid); 0 for a single controller.
    estimate : ndarray (4,)
        The estimator's state estimate after the last measurement.
    """

    def __init__(self, folder: str | Path,
                 on_bad_measurement: Literal["raise", "zero"] = "raise") -> None:  # fmt: skip
        if on_bad_measurement not in ON_BAD_MEASUREMENT:
            raise DeployError(f"on_bad_measurement must be one of {ON_BAD_MEASUREMENT}, "
                              f"got {on_bad_measurement!r}")  # fmt: skip
        self.on_bad_measurement = on_bad_measurement
        folder = Path(folder)
        spec = read(folder)
        self.spec = spec
        self.model = Model(spec["plant"])
        self.dt = self.model.dt
        self.input_limit = self.model.input_limit
        est = spec["estimator"]
        self.estimator: Kalman | Passthrough = (
            Kalman(est, self.model) if est["kind"] == "kalman" else Passthrough()
        )
        self.kind = str(spec["controller"])
        self.policy = None
        if "policy" in spec:
            self.policy = Policy(folder / spec["policy"]["file"], int(spec["action_repeat"]),
                                 self.input_limit, int(spec["policy"]["obs_dim"]))  # fmt: skip
        self.balancer = Balancer(spec["balancer"], self.model) if "balancer" in spec else None
        self.swingup = SwingUp(spec["swingup"], self.model) if "swingup" in spec else None
        self.switch = Switch(spec["switch"], self.model) if "switch" in spec else None
        self.mode = 0
        self._started = False
        self._u = self._a = 0.0  # the input applied, and as an action (normalised)
        self._carried = 0.0  # the hand-over's difference still carried (normalised)

    def reset(self) -> None:
        """A new episode: the next :meth:`step` starts the estimator from its measurement."""
        self._started = False
        self.mode = 0
        self._u = self._a = 0.0
        self._carried = 0.0
        if self.policy is not None:
            self.policy.reset()

    @property
    def estimate(self) -> np.ndarray:
        """The estimator's state estimate after the last measurement, a copy (4,)."""
        return self.estimator.x.copy()

    def step(self, y: Any) -> float:
        """The input [N or N m] to apply over the next period, from the measurement ``y``.

        ``y``: the state's four channels (shape ``(4,)``, finite), as the sensor reports
        them, at the period's start.  The input is finite and within
        ``[-input_limit, input_limit]``; where a law's arithmetic fails (a zero divisor,
        an overflow) or gives no finite input, it is 0.

        Raises
        ------
        DeployError
            For a measurement that is not 4 finite numbers (unless
            ``on_bad_measurement="zero"``).
        """
        with np.errstate(all="ignore"):  # what is not finite is handled below
            try:
                y = measurement(y)
            except DeployError:
                if self.on_bad_measurement == "raise":
                    raise
                if self._started:
                    self.estimator.predict(self._u)
                self._u = self._a = 0.0
                return self._u
            first = not self._started
            if first:
                self.estimator.reset(y)
                self._started = True
            else:
                self.estimator.update(y, self._u)
            obs = self.model.observe(self.estimator.x, OBS_BOUND)
            x = self.model.state_from_obs(obs)
            was = self.mode
            if self.switch is not None:
                self.mode = int(self.switch.update(x, bool(self.mode)))
            a_s = 0.0
            if self.policy is not None:
                a_s = self.policy.act(obs)  # every period: the held action counts periods
            elif self.swingup is not None:
                a_s = _safe(self.swingup, x)
            swinging = self.policy is not None or self.swingup is not None
            if self.balancer is not None and (not swinging or self.mode == 1):
                a = as_action(_safe(self.balancer, x), 1.0)
                if self.switch is not None and self.switch.carry:  # the hand-over
                    if self.mode and not was and not first:
                        self._carried = self._a - a
                    a, self._carried = a + self._carried, self._carried * self.switch.carry
            else:
                a = a_s
            self._a = as_action(a, 1.0)  # finite, in [-1, 1]
            self._u = self._a * self.input_limit
        return self._u


def load(folder: str | Path,
         on_bad_measurement: Literal["raise", "zero"] = "raise") -> DeployedController:  # fmt: skip
    """The controller exported into ``folder`` by ``hppo export`` (:class:`DeployedController`).

    Raises
    ------
    DeployError
        If the folder's ``controller.json`` or policy file is not as
        :mod:`hppo.deploy.schema` says (one line naming the field and the value).
    """
    return DeployedController(folder, on_bad_measurement)
