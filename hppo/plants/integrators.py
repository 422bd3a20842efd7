"""Fixed-step integrators with the input held constant over a step (zero-order hold)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Literal

import numpy as np

from hppo.types import FloatArray

Dynamics = Callable[..., FloatArray]
Integrator = Literal["rk4", "euler"]
INTEGRATORS: tuple[str, ...] = ("rk4", "euler")


def rk4_step(
    f: Dynamics, t: float, x: FloatArray, u: FloatArray, p: Any, h: float, w: FloatArray | None
) -> FloatArray:
    """One classical Runge–Kutta step of length ``h`` with ``u`` and ``w`` held."""
    h2 = h / 2.0
    k1 = f(t, x, u, p, w)
    k2 = f(t + h2, x + h2 * k1, u, p, w)
    k3 = f(t + h2, x + h2 * k2, u, p, w)
    k4 = f(t + h, x + h * k3, u, p, w)
    return x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)  # type: ignore[no-any-return]


def euler_step(
    f: Dynamics, t: float, x: FloatArray, u: FloatArray, p: Any, h: float, w: FloatArray | None
) -> FloatArray:
    """One explicit Euler step ``x + h f(x)`` (Gymnasium CartPole's ``"euler"``)."""
    return x + h * f(t, x, u, p, w)  # type: ignore[no-any-return]


_STEPS = {"rk4": rk4_step, "euler": euler_step}


def integrate(
    f: Dynamics,
    t: float,
    x: FloatArray,
    u: FloatArray,
    p: Any,
    dt: float,
    *,
    method: str = "rk4",
    substeps: int = 1,
    w: FloatArray | None = None,
) -> FloatArray:
    """Advance ``x`` by ``dt`` in ``substeps`` equal steps of ``method``.

    Parameters
    ----------
    f : callable
        ``f(t, x, u, p, w)`` returning derivatives shaped like ``x``.
    x : ndarray, shape (n, 4)
        Batched states.
    u : ndarray, shape (n, 1)
        Input held over the whole interval.
    dt : float
        Interval length [s], > 0.
    method : {"rk4", "euler"}
    substeps : int
        Number of equal sub-steps, >= 1.
    w : ndarray, shape (n, 2), optional
        Generalised external forces held over the interval.
    """
    try:
        step = _STEPS[method]
    except KeyError:
        raise ValueError(f"integrator must be one of {INTEGRATORS}, got {method!r}") from None
    if dt <= 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    if substeps < 1:
        raise ValueError(f"substeps must be >= 1, got {substeps}")
    h = dt / substeps
    x = np.asarray(x, dtype=np.float64)
    for i in range(substeps):
        x = step(f, t + i * h, x, u, p, h, w)
    return x
