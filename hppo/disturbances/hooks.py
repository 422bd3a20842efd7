"""The per-period disturbance hooks of one batch row, compiled.

A disturbance's ``actuate``, ``force``, ``advanced`` and ``measure`` hooks
(:mod:`hppo.disturbances.base`) are batched numpy code; the compiled control
period (:mod:`hppo.envs.chain`) runs the same hooks for one row at a time
from a :class:`Hooks` record, built by :func:`hooks_of` from the state arrays
the scenarios keep (their per-row levels, buffers and pulse profiles, bound
once and changed in place by either path).  Each scenario says what it puts
in the record (:meth:`hppo.disturbances.base.Disturbance.hook_fields`); a
disturbance that does not (a user's own hook) has no record and runs through
Python.  Random numbers are drawn from the rows' own generators
(:mod:`hppo.rng`), in the order the numpy hooks draw them, so both paths give
the same numbers.

Per control period of a row: ``u = actuate(u_cmd)`` (the ``actuate`` ops in
the scenarios' order), ``w = force(t)``, the plant's step, ``advanced(x)``,
``y = measure(x)`` (the ``measure`` ops in order).
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo import rng
from hppo.plants import kernels
from hppo.types import FloatArray

#: ``actuate`` ops
ACTUATOR = 1
TORQUE_NOISE = 2
TORQUE_RESPONSE = 3
#: ``measure`` ops
DELAY = 1
NOISE = 2


class Hooks(NamedTuple):
    """A batch's disturbance as the compiled period reads it; arrays changed in place."""

    #: the ``actuate`` ops, in order of application
    actuate: np.ndarray
    #: :class:`~hppo.disturbances.Actuator`: saturation (fraction of the limit), noise std,
    #: delay in periods
    actuator: FloatArray
    #: its delay line (n, max(delay, 1)), a ring buffer read and written at ``actuator_head``
    actuator_buffer: FloatArray
    actuator_head: np.ndarray
    #: :class:`~hppo.disturbances.TorqueNoise`: per-row std (n,)
    torque_std: FloatArray
    #: :class:`~hppo.disturbances.TorqueResponse`: per-row k (n,) and the last input (n,)
    response_k: FloatArray
    response_last: FloatArray
    #: :class:`~hppo.disturbances.Impulse`: start, duration, coordinate, magnitude (or empty)
    impulse: FloatArray
    #: :class:`~hppo.disturbances.Pulses`: centres, widths, signed sizes (n, 2, p)
    pulse_mu: FloatArray
    pulse_sigma: FloatArray
    pulse_amp: FloatArray
    #: the ``measure`` ops, in order
    measure: np.ndarray
    #: :class:`~hppo.disturbances.SensorNoise`: std per channel, (1, 4) or (n, 4)
    noise_std: FloatArray
    #: :class:`~hppo.disturbances.MeasurementDelay`: history (n, L + 1, 4), write position,
    #: delay in periods, rows not yet filled (n,) each
    delay_buffer: FloatArray
    delay_at: np.ndarray
    delay_steps: np.ndarray
    delay_fresh: np.ndarray
    #: only the rates are delayed (``channels="rates"``), at these state indices
    delay_rates: np.ndarray
    #: whether any ``force`` hook acts
    has_forces: bool


_EMPTY: dict[str, Any] = {
    "actuate": np.zeros(0, dtype=np.int64),
    "actuator": np.zeros(3),
    "actuator_buffer": np.zeros((0, 1)),
    "actuator_head": np.zeros(0, dtype=np.int64),
    "torque_std": np.zeros(0),
    "response_k": np.zeros(0),
    "response_last": np.zeros(0),
    "impulse": np.zeros(0),
    "pulse_mu": np.zeros((0, 2, 0)),
    "pulse_sigma": np.zeros((0, 2, 0)),
    "pulse_amp": np.zeros((0, 2, 0)),
    "measure": np.zeros(0, dtype=np.int64),
    "noise_std": np.zeros((1, 4)),
    "delay_buffer": np.zeros((0, 1, 4)),
    "delay_at": np.zeros(0, dtype=np.int64),
    "delay_steps": np.zeros(0, dtype=np.int64),
    "delay_fresh": np.zeros(0, dtype=np.bool_),
    "delay_rates": np.zeros(0, dtype=np.int64),
    "has_forces": False,
}


def hooks_of(disturbance: Any) -> Hooks | None:
    """The :class:`Hooks` of a bound disturbance, or None if it has no compiled form.

    A ``combined`` one's parts are merged in their order; None if a part has no compiled
    form or two parts would share a field.
    """
    parts = getattr(disturbance, "parts", None) or [disturbance]
    fields: dict[str, Any] = {}
    actuate: list[int] = []
    measure: list[int] = []
    forces = False
    for p in parts:
        f = p.compiled_fields()
        if f is None:
            return None
        f = dict(f)
        actuate += f.pop("actuate", [])
        measure += f.pop("measure", [])
        forces = forces or bool(f.pop("has_forces", False))
        if set(f) & set(fields):
            return None
        fields.update(f)
    if len(set(actuate)) != len(actuate) or len(set(measure)) != len(measure):
        return None
    ops = {"actuate": np.array(actuate, dtype=np.int64),
           "measure": np.array(measure, dtype=np.int64), "has_forces": forces}  # fmt: skip
    return Hooks(**{**_EMPTY, **fields, **ops})


@njit(cache=True, inline="always")
def actuate_row(
    ops: np.ndarray, actuator: FloatArray, buffer: FloatArray, head: np.ndarray,
    torque_std: FloatArray, response_k: FloatArray, response_last: FloatArray, i: int,
    u: float, limit: float, d_fn: int, u_fn: int, state: int,
) -> float:  # fmt: skip  # pragma: no cover - compiled
    """The input the plant receives in row ``i`` from the commanded ``u`` (``actuate``).

    The arrays are :class:`Hooks`' fields of the same names (``ops``: ``Hooks.actuate``).

    Compiled code passes a record's arrays one by one: a record of arrays passed to a
    function costs a reference count increment and decrement of each, per call.
    """
    for op in ops:
        if op == ACTUATOR:
            sat, noise, delay = actuator[0], actuator[1], int(actuator[2])
            if delay:
                k = head[i]
                out = buffer[i, k]
                buffer[i, k] = u
                head[i] = (k + 1) % delay
                u = out
            if noise != 0.0:
                u = u + noise * rng.standard_normal(d_fn, u_fn, state)
            lim = sat * limit
            u = kernels.clip(u, -lim, lim)
        elif op == TORQUE_NOISE:
            u = u + torque_std[i] * rng.standard_normal(d_fn, u_fn, state)
        elif op == TORQUE_RESPONSE:
            last = response_last[i]
            last = kernels.clip(last + response_k[i] * (u - last), -limit, limit)
            response_last[i] = last
            u = last
    return u


@njit(cache=True, inline="always")
def impulse_force(imp: FloatArray, t: float) -> tuple[float, float]:  # pragma: no cover
    """The push at time ``t`` (:class:`~hppo.disturbances.Impulse`), per coordinate."""
    eps = 1e-9  # control instants are sums of dt: compare with a tolerance
    on = t >= imp[0] - eps and t < imp[0] + imp[1] - eps
    f = imp[3] if on else 0.0
    return (f, 0.0) if imp[2] == 0.0 else (0.0, f)


@njit(cache=True, inline="always")
def pulse_force(
    mu: FloatArray, sigma: FloatArray, amp: FloatArray, i: int, t: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """Row ``i``'s Gaussian pulses at time ``t`` (:class:`~hppo.disturbances.Pulses`)."""
    w = [0.0, 0.0]
    for c in range(2):
        s = 0.0
        for j in range(mu.shape[2]):
            dt = t - mu[i, c, j]
            s += amp[i, c, j] * math.exp(-(dt**2) / (2.0 * sigma[i, c, j] ** 2))
        w[c] = s
    return w[0], w[1]


@njit(cache=True)
def pulse_forces(
    t: FloatArray, mu: FloatArray, sigma: FloatArray, amp: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    """:func:`pulse_force` of every row at its time ``t[i]``, shape (n, 2)."""
    out = np.empty((t.shape[0], 2))
    for i in range(t.shape[0]):
        out[i, 0], out[i, 1] = pulse_force(mu, sigma, amp, i, t[i])
    return out


@njit(cache=True, inline="always")
def force_row(
    impulse: FloatArray, mu: FloatArray, sigma: FloatArray, amp: FloatArray, i: int, t: float
) -> tuple[float, float]:  # pragma: no cover - compiled
    """The generalised forces on row ``i`` at time ``t`` [s] (``force``, parts summed)."""
    w0 = w1 = 0.0
    if impulse.shape[0]:
        a, b = impulse_force(impulse, t)
        w0, w1 = w0 + a, w1 + b
    if mu.shape[0]:
        a, b = pulse_force(mu, sigma, amp, i, t)
        w0, w1 = w0 + a, w1 + b
    return w0, w1


@njit(cache=True, inline="always")
def _fill(
    buf: FloatArray, at: np.ndarray, fresh: np.ndarray, i: int, s0: float, s1: float,
    s2: float, s3: float,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """A delay line not yet filled since its episode start: every slot holds ``s``."""
    if fresh[i]:
        for k in range(buf.shape[1]):
            buf[i, k, 0], buf[i, k, 1], buf[i, k, 2], buf[i, k, 3] = s0, s1, s2, s3
        at[i] = 0
        fresh[i] = False


@njit(cache=True, inline="always")
def advanced_row(
    buf: FloatArray, at: np.ndarray, fresh: np.ndarray, i: int, s0: float, s1: float, s2: float,
    s3: float,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """Row ``i``'s period ended in true state ``s`` (``advanced``: a delay line keeps it).

    The arrays are ``Hooks.delay_buffer``, ``delay_at``, ``delay_fresh``.
    """
    if buf.shape[0] == 0:
        return
    _fill(buf, at, fresh, i, s0, s1, s2, s3)
    k = (at[i] + 1) % buf.shape[1]
    at[i] = k
    buf[i, k, 0], buf[i, k, 1], buf[i, k, 2], buf[i, k, 3] = s0, s1, s2, s3


@njit(cache=True, inline="always")
def measure_row(
    ops: np.ndarray, noise_std: FloatArray, buf: FloatArray, at: np.ndarray, steps: np.ndarray,
    fresh: np.ndarray, rates: np.ndarray, i: int, s0: float, s1: float, s2: float, s3: float,
    d_fn: int, u_fn: int, state: int,
) -> tuple[float, float, float, float]:  # fmt: skip  # pragma: no cover - compiled
    """What the sensors report of row ``i``'s state ``s`` (``measure``, ops in order).

    The arrays are :class:`Hooks`' ``measure``, ``noise_std`` and ``delay_*`` fields.
    """
    y = [s0, s1, s2, s3]
    for op in ops:
        if op == DELAY:
            _fill(buf, at, fresh, i, y[0], y[1], y[2], y[3])
            k = (at[i] - steps[i]) % buf.shape[1]
            if rates.shape[0] == 0:
                for c in range(4):
                    y[c] = buf[i, k, c]
            else:
                for c in rates:
                    y[c] = buf[i, k, c]
        elif op == NOISE:
            r = i if noise_std.shape[0] > 1 else 0
            for c in range(4):
                y[c] = y[c] + rng.standard_normal(d_fn, u_fn, state) * noise_std[r, c]
    return y[0], y[1], y[2], y[3]
