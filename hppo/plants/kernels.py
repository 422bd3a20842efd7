"""The plants' equations of motion and their integration step, compiled with numba.

A whole batched step — every row, every sub-step, angle wrapping and rate
clipping — is one call of a compiled loop.  :meth:`hppo.plants.base.Plant.step`
and each plant's ``dynamics`` call these kernels; the numpy integrators in
:mod:`hppo.plants.integrators` remain the generic reference they are tested
against.

What a step needs besides the states and inputs is one :class:`StepArgs`
record (:meth:`hppo.plants.base.Plant.step_args`; the records and the kernel ids
live in :mod:`hppo.plants.records`, without numba, and are re-exported here).
Parameters are a matrix of shape ``(1, k)`` (one plant for all rows) or ``(n, k)``
(one per row), columns in the order of the plant's parameter dataclass fields
(:meth:`hppo.plants.base.PlantParams.matrix`).  External generalised forces
are ``(n, 2)``, ignored unless ``Integration.has_forces``.

Records cross into compiled code as plain tuples (``tuple(record)``,
:meth:`StepArgs.plain`) and are rebuilt by name at the top of each compiled
entry point (``TaskConstants(*task)``, :func:`parts`): numba types a
NamedTuple argument on every call through a slower path than a plain tuple
(see ``benchmarks/README.md``, "Measurement history").  Inside compiled code
every field is read by name; records holding arrays are taken apart once
per call, outside the row loop.

The kernels (and the episode loops of :mod:`hppo.envs.stepping` built on
them) are compiled on first use and cached on disk (``cache=True``): the
compile happens once per machine, later processes load the cache.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.plants.records import (  # noqa: F401  (re-exported: hppo.plants.kernels.ACROBOT, ...)
    ACROBOT,
    CARTPOLE,
    COULOMB_SLOPE,
    Integration,
    StepArgs,
)
from hppo.types import FloatArray

TWO_PI = 2.0 * math.pi


@njit(cache=True, inline="always")
def parts(args: tuple[Any, ...]) -> tuple[FloatArray, FloatArray, Integration]:
    """A :meth:`StepArgs.plain` as (params, forces, :class:`Integration`), once per call."""
    a = StepArgs(*args)
    return a.params, a.forces, Integration(*a.integration)


@njit(cache=True, inline="always")
def _cartpole(
    s0: float, s1: float, s2: float, s3: float, u: float, P: FloatArray, r: int, w0: float,
    w1: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Cart-pole derivatives (see :mod:`hppo.plants.cartpole`) with parameters ``P[r]``."""
    mc, mp, length, inertia = P[r, 0], P[r, 1], P[r, 2], P[r, 3]
    g, bx, bth = P[r, 4], P[r, 5], P[r, 6]
    s, c = math.sin(s2), math.cos(s2)
    ml = mp * length
    m11 = mc + mp
    m12 = ml * c
    m22 = inertia + mp * length**2
    f1 = u - bx * s1 + ml * s3**2 * s + w0
    f2 = -bth * s3 - ml * g * s + w1
    det = m11 * m22 - m12 * m12
    return s1, (m22 * f1 - m12 * f2) / det, s3, (m11 * f2 - m12 * f1) / det


@njit(cache=True, inline="always")
def _acrobot(
    th1: float, th2: float, d1t: float, d2t: float, u: float, P: FloatArray, r: int, w0: float,
    w1: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """Acrobot derivatives (see :mod:`hppo.plants.acrobot`) with parameters ``P[r]``.

    Spong's "book" form (as Gymnasium's Acrobot-v1): the first row of
    ``M qdd = f`` solved for ``qdd1`` and substituted into the second.  The
    rotor inertia ``Ir`` adds constants to ``M`` and Coulomb friction
    ``cf atan(COULOMB_SLOPE qdot)`` to the joint torques; at their default 0
    the rotor terms add exact zeros and the friction's ``atan`` is skipped, so the
    presets without them are unchanged bit for bit.
    """
    m1, m2, l1, lc1, lc2 = P[r, 0], P[r, 1], P[r, 2], P[r, 4], P[r, 5]
    i1, i2, g, b1, b2 = P[r, 6], P[r, 7], P[r, 8], P[r, 9], P[r, 10]
    cf1, cf2, ir, gr = P[r, 11], P[r, 12], P[r, 13], P[r, 14]
    # atan only where there is Coulomb friction: it costs about a third of a derivative
    fc1 = cf1 * math.atan(COULOMB_SLOPE * d1t) if cf1 != 0.0 else 0.0
    fc2 = cf2 * math.atan(COULOMB_SLOPE * d2t) if cf2 != 0.0 else 0.0
    tau1 = -b1 * d1t - fc1 + w0
    tau2 = u - b2 * d2t - fc2 + w1
    c2, s2 = math.cos(th2), math.sin(th2)
    h = m2 * l1 * lc2
    d1 = m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + i1 + i2 + (1.0 + gr * gr) * ir
    d2 = m2 * (lc2**2 + l1 * lc2 * c2) + i2 - gr * ir
    d22 = m2 * lc2**2 + i2 + gr * gr * ir
    phi2 = m2 * lc2 * g * math.sin(th1 + th2)
    phi1 = (
        -h * d2t**2 * s2
        - 2 * h * d2t * d1t * s2
        + (m1 * lc1 + m2 * l1) * g * math.sin(th1)
        + phi2
        - tau1
    )
    dd2 = (tau2 + d2 / d1 * phi1 - h * d1t**2 * s2 - phi2) / (d22 - d2**2 / d1)
    dd1 = -(d2 * dd2 + phi1) / d1
    return d1t, d2t, dd1, dd2


@njit(cache=True, inline="always")
def _f(
    kind: int, s0: float, s1: float, s2: float, s3: float, u: float, P: FloatArray, r: int,
    w0: float, w1: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """The plant's derivatives with parameter row ``P[r]``."""
    if kind == CARTPOLE:
        return _cartpole(s0, s1, s2, s3, u, P, r, w0, w1)
    return _acrobot(s0, s1, s2, s3, u, P, r, w0, w1)


@njit(cache=True, inline="always")
def wrap(a: float) -> float:
    """Wrap to (-pi, pi] exactly as :func:`hppo.plants.base.wrap_angle`."""
    return math.pi - np.mod(math.pi - a, TWO_PI)


@njit(cache=True, inline="always")
def clip(a: float, lo: float, hi: float) -> float:  # pragma: no cover - compiled
    """``np.clip`` of a scalar (NaN stays NaN)."""
    if a != a:
        return a
    return min(max(a, lo), hi)


@njit(cache=True, inline="always")
def clamp(a: float, lim: float) -> float:
    """``a`` clipped to [-lim, lim]."""
    return min(max(a, -lim), lim)


@njit(cache=True, inline="always")
def errors_and_verticality(
    kind: int, s0: float, s1: float, s2: float, s3: float
) -> tuple[float, float, float]:
    """Wrapped angle errors from upright (e1, e2; e2 = 0 for the cart-pole) and verticality.

    Verticality: ``-cos th`` (cart-pole); ``(-cos th1 - cos(th1 + th2)) / 2``
    (acrobot, paper eq. 14 with the sign fixed).
    """
    if kind == CARTPOLE:
        return wrap(s2 - math.pi), 0.0, -math.cos(s2)
    return wrap(s0 - math.pi), wrap(s1), (-math.cos(s0) - math.cos(s0 + s1)) / 2.0


@njit(cache=True)
def errors_rows(kind: int, x: FloatArray) -> tuple[FloatArray, FloatArray]:  # pragma: no cover
    """:func:`errors_and_verticality` of every row: errors (n, 2), verticality (n,)."""
    n = x.shape[0]
    err = np.empty((n, 2))
    vert = np.empty(n)
    for i in range(n):
        err[i, 0], err[i, 1], vert[i] = errors_and_verticality(
            kind, x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        )
    return err, vert


@njit(cache=True)
def derivatives(
    kind: int, x: FloatArray, u: FloatArray, P: FloatArray, W: FloatArray, has_w: bool
) -> FloatArray:  # pragma: no cover - compiled
    """``dx/dt`` of every row: ``x`` (n, 4), ``u`` (n,), ``P`` (1 or n, k)."""
    n = x.shape[0]
    out = np.empty((n, 4))
    per_row = P.shape[0] > 1
    for i in range(n):
        r = i if per_row else 0
        w0 = W[i, 0] if has_w else 0.0
        w1 = W[i, 1] if has_w else 0.0
        a = _f(kind, x[i, 0], x[i, 1], x[i, 2], x[i, 3], u[i], P, r, w0, w1)
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = a
    return out


@njit(cache=True, inline="always")
def _substep(
    m: Integration, P: FloatArray, r: int, s0: float, s1: float, s2: float, s3: float, ui: float,
    w0: float, w1: float, h: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """One explicit Euler or classical RK4 step of length ``h`` with parameters ``P[r]``."""
    k = m.kind
    a0, a1, a2, a3 = _f(k, s0, s1, s2, s3, ui, P, r, w0, w1)
    if m.euler:
        return s0 + h * a0, s1 + h * a1, s2 + h * a2, s3 + h * a3
    h2 = h / 2.0
    h6 = h / 6.0
    b0, b1, b2, b3 = _f(k, s0 + h2 * a0, s1 + h2 * a1, s2 + h2 * a2, s3 + h2 * a3, ui, P, r, w0, w1)
    c0, c1, c2, c3 = _f(k, s0 + h2 * b0, s1 + h2 * b1, s2 + h2 * b2, s3 + h2 * b3, ui, P, r, w0, w1)
    d0, d1, d2, d3 = _f(k, s0 + h * c0, s1 + h * c1, s2 + h * c2, s3 + h * c3, ui, P, r, w0, w1)
    return (
        s0 + h6 * (a0 + 2 * b0 + 2 * c0 + d0),
        s1 + h6 * (a1 + 2 * b1 + 2 * c1 + d1),
        s2 + h6 * (a2 + 2 * b2 + 2 * c2 + d2),
        s3 + h6 * (a3 + 2 * b3 + 2 * c3 + d3),
    )


@njit(cache=True, inline="always")
def advance(
    m: Integration, P: FloatArray, W: FloatArray, i: int, s0: float, s1: float, s2: float,
    s3: float, ui: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """One control period of row ``i``'s state ``(s0, s1, s2, s3)`` with input ``ui`` held.

    Row ``i``'s parameters ``P`` (or the only row) and forces ``W`` (if
    ``m.has_forces``), as :func:`parts` gives them; see :func:`step`.
    """
    w0 = W[i, 0] if m.has_forces else 0.0
    w1 = W[i, 1] if m.has_forces else 0.0
    return advance_forced(m, P, i, s0, s1, s2, s3, ui, w0, w1)


@njit(cache=True, inline="always")
def advance_forced(
    m: Integration, P: FloatArray, i: int, s0: float, s1: float, s2: float, s3: float,
    ui: float, w0: float, w1: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """:func:`advance` with the row's generalised forces ``(w0, w1)`` given (held over the
    period); ``m.has_forces`` is not read."""
    r = i if P.shape[0] > 1 else 0
    h = m.dt / m.substeps
    for _ in range(m.substeps):
        s0, s1, s2, s3 = _substep(m, P, r, s0, s1, s2, s3, ui, w0, w1, h)
    if m.kind == CARTPOLE:
        s2 = wrap(s2)
        if m.clip_rates:
            s1, s3 = clamp(s1, m.rate_limit_1), clamp(s3, m.rate_limit_2)
    else:
        s0, s1 = wrap(s0), wrap(s1)
        if m.clip_rates:
            s2, s3 = clamp(s2, m.rate_limit_1), clamp(s3, m.rate_limit_2)
    return s0, s1, s2, s3


@njit(cache=True)
def step(x: FloatArray, u: FloatArray, args: tuple[Any, ...]) -> FloatArray:  # pragma: no cover
    """One control period of every row with ``u`` (n,) held; ``args``: :meth:`StepArgs.plain`.

    ``substeps`` equal steps of RK4 (or explicit Euler), then the angles
    wrapped to (-pi, pi] and, if ``clip_rates``, the two rates clipped.
    Cart-pole state (x, x_dot, theta, theta_dot): angle 2, rates 1 and 3;
    acrobot (theta1, theta2, rates): angles 0, 1, rates 2, 3.
    """
    P, W, m = parts(args)
    n = x.shape[0]
    out = np.empty((n, 4))
    for i in range(n):
        out[i, 0], out[i, 1], out[i, 2], out[i, 3] = advance(
            m, P, W, i, x[i, 0], x[i, 1], x[i, 2], x[i, 3], u[i]
        )
    return out


@njit(cache=True, inline="always")
def seen(
    kind: int, s0: float, s1: float, s2: float, s3: float, bound: float
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """The state a controller reads from the observation of ``(s0, s1, s2, s3)``.

    :func:`observe` (float32, every entry clipped to +-``bound``), then
    :func:`from_obs` of it: angles through ``atan2`` of their float32 cosine and
    sine, the other channels rounded to float32.  What ``controller.predict(obs)``
    sees of a state, in one step.
    """
    f32 = np.float32
    if kind == CARTPOLE:
        c, s = np.float64(f32(math.cos(s2))), np.float64(f32(math.sin(s2)))
        return (np.float64(f32(clamp(s0, bound))), np.float64(f32(clamp(s1, bound))),
                math.atan2(s, c), np.float64(f32(clamp(s3, bound))))  # fmt: skip
    c1, n1 = np.float64(f32(math.cos(s0))), np.float64(f32(math.sin(s0)))
    c2, n2 = np.float64(f32(math.cos(s1))), np.float64(f32(math.sin(s1)))
    return (math.atan2(n1, c1), math.atan2(n2, c2), np.float64(f32(clamp(s2, bound))),
            np.float64(f32(clamp(s3, bound))))  # fmt: skip


@njit(cache=True)
def from_obs(kind: int, obs: FloatArray) -> FloatArray:  # pragma: no cover - compiled
    """States (n, 4) from observations (float64 of them): the inverse of :func:`observe`,
    angles through ``atan2``."""
    n = obs.shape[0]
    out = np.empty((n, 4))
    for i in range(n):
        o = obs[i]
        if kind == CARTPOLE:
            out[i, 0], out[i, 1], out[i, 2], out[i, 3] = o[0], o[1], math.atan2(o[3], o[2]), o[4]
        else:
            out[i, 0], out[i, 1] = math.atan2(o[1], o[0]), math.atan2(o[3], o[2])
            out[i, 2], out[i, 3] = o[4], o[5]
    return out


@njit(cache=True)
def observe(kind: int, x: FloatArray, bound: float) -> np.ndarray:  # pragma: no cover - compiled
    """Observations float32 (angles as cos, sin), each entry clipped to +-``bound``.

    Cart-pole: (x, x_dot, cos th, sin th, th_dot); acrobot: (cos th1, sin th1,
    cos th2, sin th2, th1_dot, th2_dot).
    """
    n = x.shape[0]
    if kind == CARTPOLE:
        out = np.empty((n, 5), dtype=np.float32)
        for i in range(n):
            out[i, 0] = clamp(x[i, 0], bound)
            out[i, 1] = clamp(x[i, 1], bound)
            out[i, 2] = math.cos(x[i, 2])
            out[i, 3] = math.sin(x[i, 2])
            out[i, 4] = clamp(x[i, 3], bound)
        return out
    out = np.empty((n, 6), dtype=np.float32)
    for i in range(n):
        out[i, 0] = math.cos(x[i, 0])
        out[i, 1] = math.sin(x[i, 0])
        out[i, 2] = math.cos(x[i, 1])
        out[i, 3] = math.sin(x[i, 1])
        out[i, 4] = clamp(x[i, 2], bound)
        out[i, 5] = clamp(x[i, 3], bound)
    return out
