"""The plants' equations of motion and their integration step, compiled with numba.

The equations themselves are plain Python in :mod:`hppo.plants.equations` (which
:mod:`hppo.deploy` runs without numba), compiled here and inlined.  A whole batched
step — every row, every sub-step, angle wrapping and rate clipping — is one call of a
compiled loop.  :meth:`hppo.plants.base.Plant.step` and each plant's ``dynamics`` call
these kernels; the numpy integrators in :mod:`hppo.plants.integrators` remain the
generic reference they are tested against.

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
from hppo.plants import equations
from hppo.plants.records import (  # noqa: F401  (re-exported: hppo.plants.kernels.ACROBOT, ...)
    ACROBOT,
    CARTPOLE,
    COULOMB_SLOPE,
    PENDUBOT,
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


#: the equations of motion (:mod:`hppo.plants.equations`, plain Python), compiled: inlined
#: into every caller, so a change there must change the cache's key (``_numba_cache.SOURCES``)
_cartpole = njit(cache=True, inline="always")(equations.cartpole)
_acrobot = njit(cache=True, inline="always")(equations.acrobot)


@njit(cache=True, inline="always")
def _f(
    kind: int, s0: float, s1: float, s2: float, s3: float, u: float, P: FloatArray, r: int,
    w0: float, w1: float,
) -> tuple[float, float, float, float]:  # fmt: skip
    """The plant's derivatives with parameter row ``P[r]`` (columns in field order).

    The pendubot is the acrobot with no elbow torque and its input ``u`` added to the
    shoulder's generalised force.
    """
    if kind == CARTPOLE:
        return _cartpole(s0, s1, s2, s3, u, w0, w1, P[r, 0], P[r, 1], P[r, 2], P[r, 3],
                         P[r, 4], P[r, 5], P[r, 6])  # fmt: skip
    if kind == PENDUBOT:
        u, w0 = 0.0, w0 + u
    return _acrobot(s0, s1, s2, s3, u, w0, w1, P[r, 0], P[r, 1], P[r, 2], P[r, 3], P[r, 4],
                    P[r, 5], P[r, 6], P[r, 7], P[r, 8], P[r, 9], P[r, 10], P[r, 11], P[r, 12],
                    P[r, 13], P[r, 14])  # fmt: skip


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
    """:func:`advance` with the row's generalised forces ``(w0, w1)`` given.

    The forces are held over the period; ``m.has_forces`` is not read.
    """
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
    acrobot and pendubot (theta1, theta2, rates): angles 0, 1, rates 2, 3.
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
    """States (n, 4) from observations (float64 of them): the inverse of :func:`observe`.

    Angles through ``atan2``.
    """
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
