r"""The control laws, compiled: one home for each formula.

Every classical controller's ``control(x)`` (LQR, both sliding-mode variants,
the energy swing-ups) is a function of one state here, compiled with numba; the
classes of :mod:`hppo.controllers` hold the gains, check them, document the law and
call these on their batch.  The episode loop that runs a whole control period in one
compiled call (:mod:`hppo.envs.chain`) calls the very same functions, so the two paths
compute every input bit for bit alike.  The switch rules are compiled the same way, in
:mod:`hppo.controllers.rules`.

A law crosses into compiled code as a :class:`Law` record: a kind, a float
vector of its gains (layout per kind below) and its plant model.  ``HELD`` is the
law of a policy evaluated outside (PPO): its input is given per row, held over a
block of control periods.

Gains by kind (``g``):

- ``LQR``: ``K`` (4), ``u = -K e``;
- ``SMC_PAPER``: ``eta, phi, error_sign, n_pairs``, then per angle
  ``angle index, rate index, lambda, K, alpha``;
- ``SMC_DESIGNED``: ``eta, phi, k, min_gain_ratio, c`` (4);
- ``ENERGY_CARTPOLE``: ``energy_gain, position_gain, velocity_gain,
  accel_limit, smoothing, pole_inertia_pivot, polemass_length, gravity,
  upright_energy``;
- ``ENERGY_ACROBOT``: ``variant, kp, kd, alpha, energy_gain, kick,
  rate_scale, xk_kd, xk_kp, xk_kv, pump_energy, excess_energy, top_energy,
  bottom_energy`` (variant: index into :data:`ACROBOT_VARIANTS`);
- ``ENERGY_PENDUBOT``: ``kp, kd, energy_gain, top_energy``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.plants import kernels
from hppo.types import FloatArray

#: law kinds
HELD = 0
LQR = 1
SMC_PAPER = 2
SMC_DESIGNED = 3
ENERGY_CARTPOLE = 4
ENERGY_ACROBOT = 5
ENERGY_PENDUBOT = 6
#: the acrobot energy swing-up's variants, by index (``Law.gains[0]``)
ACROBOT_VARIANTS: tuple[str, ...] = ("hybrid", "xin_kaneda", "atan", "energy")
#: rates below this [rad/s] count as "at rest" for the kick out of hanging
REST_TOL = 1e-9


class Law(NamedTuple):
    """A control law as compiled code reads it (module docstring)."""

    kind: int
    gains: FloatArray
    #: the law's plant model: its parameter matrix (1, k) ...
    params: FloatArray
    #: ... and integration step (:class:`hppo.plants.kernels.Integration`, a plain tuple)
    integration: tuple[Any, ...]
    #: the model's input limit (actions are ``u / limit``)
    limit: float

    def plain(self) -> tuple[Any, ...]:
        """The record as compiled entry points take it."""
        return self.kind, self.gains, self.params, tuple(self.integration), self.limit


def law_of(kind: int, gains: Any, plant: Any) -> Law:
    """A :class:`Law` of ``kind`` with ``gains`` on ``plant``'s model."""
    args = plant.step_args(1)
    return Law(kind=int(kind), gains=np.ascontiguousarray(gains, dtype=np.float64),
               params=args.params, integration=tuple(args.integration),
               limit=float(plant.input_limit))  # fmt: skip


def held_law() -> Law:
    """The law of a policy evaluated outside compiled code (its input is given)."""
    return Law(HELD, np.zeros(0), np.zeros((1, 1)), tuple(_NO_INTEGRATION), 1.0)


_NO_INTEGRATION = kernels.Integration(kind=0, has_forces=False, dt=1.0, substeps=1, euler=True,
                                      clip_rates=False, rate_limit_1=0.0,
                                      rate_limit_2=0.0)  # fmt: skip


# ----------------------------------------------------------------------------- helpers


@njit(cache=True, inline="always")
def error(
    kind: int, s0: float, s1: float, s2: float, s3: float
) -> tuple[float, float, float, float]:  # pragma: no cover - compiled
    """The error from upright, angles wrapped (:func:`hppo.controllers.errors.state_error`)."""
    if kind == kernels.CARTPOLE:
        return s0 - 0.0, s1 - 0.0, kernels.wrap(s2 - math.pi), s3 - 0.0
    return kernels.wrap(s0 - math.pi), kernels.wrap(s1 - 0.0), s2 - 0.0, s3 - 0.0


@njit(cache=True, inline="always")
def action(u: float, limit: float) -> float:  # pragma: no cover - compiled
    """``Controller.predict``'s action of input ``u``.

    ``u / limit`` clipped to [-1, 1], NaN as 0, rounded to float32.
    """
    a = u / limit
    if a != a:
        return 0.0
    return np.float64(np.float32(min(max(a, -1.0), 1.0)))


@njit(cache=True, inline="always")
def _split(
    kind: int, P: FloatArray, s0: float, s1: float, s2: float, s3: float
) -> tuple[float, float, float, float, float, float, float, float]:  # pragma: no cover
    """The model's ``f(x, 0)`` and ``f(x, 1) - f(x, 0)`` (it is affine in the input)."""
    a0, a1, a2, a3 = kernels._f(kind, s0, s1, s2, s3, 0.0, P, 0, 0.0, 0.0)
    b0, b1, b2, b3 = kernels._f(kind, s0, s1, s2, s3, 1.0, P, 0, 0.0, 0.0)
    return a0, a1, a2, a3, b0 - a0, b1 - a1, b2 - a2, b3 - a3


@njit(cache=True, inline="always")
def _acrobot_mass(P: FloatArray, c2: float) -> tuple[float, float, float]:  # pragma: no cover
    """``M11, M12, M22`` at ``cos(theta2) = c2`` (:func:`hppo.plants.acrobot.mass_entries`)."""
    m1, m2, l1, lc1, lc2 = P[0, 0], P[0, 1], P[0, 2], P[0, 4], P[0, 5]
    i1, i2, ir, gr = P[0, 6], P[0, 7], P[0, 13], P[0, 14]
    m11 = i1 + i2 + m1 * lc1**2 + m2 * (l1**2 + lc2**2 + 2 * l1 * lc2 * c2) + (1.0 + gr * gr) * ir
    m12 = i2 + m2 * (lc2**2 + l1 * lc2 * c2) - gr * ir
    m22 = i2 + m2 * lc2**2 + gr * gr * ir
    return m11, m12, m22


@njit(cache=True)
def acrobot_energy(
    P: FloatArray, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    """The acrobot's (and pendubot's) total energy [J] with parameters ``P[0]``.

    Zero potential at the pivot.
    """
    m1, m2, l1, lc1, lc2, g = P[0, 0], P[0, 1], P[0, 2], P[0, 4], P[0, 5], P[0, 8]
    m11, m12, m22 = _acrobot_mass(P, math.cos(s1))
    kin = 0.5 * (s2 * (m11 * s2 + m12 * s3) + s3 * (m12 * s2 + m22 * s3))
    pot = -g * ((m1 * lc1 + m2 * l1) * math.cos(s0) + m2 * lc2 * math.cos(s0 + s1))
    return kin + pot


# -------------------------------------------------------------------------------- laws


@njit(cache=True, inline="always")
def _smc_paper(
    pk: int, g: FloatArray, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    eta, phi, sign, n = g[0], g[1], g[2], int(g[3])
    e = error(pk, s0, s1, s2, s3)
    s = 0.0
    ks = 0.0
    for j in range(n):
        a, r, lam, K, w = (
            int(g[4 + 5 * j]),
            int(g[5 + 5 * j]),
            g[6 + 5 * j],
            g[7 + 5 * j],
            g[8 + 5 * j],
        )
        si = sign * (e[r] + lam * e[a])
        s += w * si
        ks += K * si
    return -ks - eta * kernels.clip(s / phi, -1.0, 1.0)


@njit(cache=True, inline="always")
def _smc_designed(
    pk: int, g: FloatArray, P: FloatArray, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    eta, phi, k, floor = g[0], g[1], g[2], g[3]
    c0, c1, c2, c3 = g[4], g[5], g[6], g[7]
    e0, e1, e2, e3 = error(pk, s0, s1, s2, s3)
    s = e0 * c0 + e1 * c1 + e2 * c2 + e3 * c3
    f0, f1, f2, f3, g0, g1, g2, g3 = _split(pk, P, s0, s1, s2, s3)
    cf0 = f0 * c0 + f1 * c1 + f2 * c2 + f3 * c3
    cg = g0 * c0 + g1 * c1 + g2 * c2 + g3 * c3
    if not cg >= floor:
        cg = floor
    return -(cf0 + k * s + eta * kernels.clip(s / phi, -1.0, 1.0)) / cg


@njit(cache=True)
def cartpole_acceleration(
    g: FloatArray, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    """The energy swing-up's saturated desired cart acceleration [m/s^2]."""
    ke, kx, kv, amax, smooth = g[0], g[1], g[2], g[3], g[4]
    j_pivot, ml, grav, e_up = g[5], g[6], g[7], g[8]
    z = s3 * math.cos(s2)
    if smooth > 0:
        sg = math.tanh(z / smooth)
    else:
        sg = float(np.sign(z))
    if abs(z) <= REST_TOL:
        sg = 1.0
    energy = 0.5 * j_pivot * s3**2 - ml * grav * math.cos(s2)
    a = ke * (energy - e_up) / e_up * sg - kx * s0 - kv * s1
    return kernels.clip(a, -amax, amax)


@njit(cache=True, inline="always")
def _energy_cartpole(
    g: FloatArray, P: FloatArray, limit: float, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    _, f1, _, _, _, g1, _, _ = _split(kernels.CARTPOLE, P, s0, s1, s2, s3)
    u = (cartpole_acceleration(g, s0, s1, s2, s3) - f1) / g1
    return kernels.clip(u, -limit, limit)


@njit(cache=True)
def acrobot_outer(
    g: FloatArray, P: FloatArray, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    """The acrobot energy swing-up's desired elbow acceleration ``v2`` [rad/s^2]."""
    variant, kp, kd, alpha, ke = int(g[0]), g[1], g[2], g[3], g[4]
    rate_scale, xk_kd, xk_kp, xk_kv = g[6], g[7], g[8], g[9]
    pump, excess, top, bottom = g[10], g[11], g[12], g[13]
    e_err = acrobot_energy(P, s0, s1, s2, s3) - top
    th2 = kernels.wrap(s1)
    if variant == 3:  # energy
        return -kp * th2 - kd * s3 + ke * e_err * kernels.clip(s2, -1.0, 1.0)
    use_xk = variant == 1
    if variant == 0:  # hybrid
        e = e_err + top
        use_xk = e < pump or e > excess
    if use_xk:  # Xin-Kaneda
        _, _, _, f3, _, _, _, g3 = _split(kernels.ACROBOT, P, s0, s1, s2, s3)
        pd = xk_kv * s3 + xk_kp * th2
        return (f3 * e_err - g3 * pd) / (e_err + xk_kd * g3)
    es = 0.5 * (top - bottom)
    scale = 1.0 if math.isinf(ke) else kernels.clip(-ke * e_err / es, -1.0, 1.0)
    th2_d = alpha * (2.0 / math.pi) * math.atan(s2 / rate_scale) * scale
    return kp * (th2_d - th2) - kd * s3


@njit(cache=True, inline="always")
def _energy_acrobot(
    g: FloatArray, P: FloatArray, limit: float, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    kick, top = g[5], g[12]
    _, _, f2, f3, _, _, _, _ = _split(kernels.ACROBOT, P, s0, s1, s2, s3)
    m11, m12, m22 = _acrobot_mass(P, math.cos(s1))
    b1 = -(m11 * f2 + m12 * f3)
    b2 = -(m12 * f2 + m22 * f3)
    v2 = acrobot_outer(g, P, s0, s1, s2, s3)
    tau = (m22 - m12 * m12 / m11) * v2 + b2 - m12 / m11 * b1
    if abs(s2) <= REST_TOL and abs(s3) <= REST_TOL:
        if acrobot_energy(P, s0, s1, s2, s3) < top - 1e-9:
            tau = kick
    return kernels.clip(tau, -limit, limit)


@njit(cache=True, inline="always")
def _energy_pendubot(
    g: FloatArray, P: FloatArray, limit: float, s0: float, s1: float, s2: float, s3: float
) -> float:  # pragma: no cover - compiled
    kp, kd, ke, top = g[0], g[1], g[2], g[3]
    v1 = (-kp * kernels.wrap(s0 - math.pi) - kd * s2
          + ke * (acrobot_energy(P, s0, s1, s2, s3) - top) * s3)  # fmt: skip
    _, _, f2, _, _, _, g2, _ = _split(kernels.PENDUBOT, P, s0, s1, s2, s3)
    return kernels.clip((v1 - f2) / g2, -limit, limit)


@njit(cache=True)
def control(
    kind: int, g: FloatArray, P: FloatArray, pk: int, limit: float, s0: float, s1: float,
    s2: float, s3: float,
) -> float:  # fmt: skip  # pragma: no cover - compiled
    """The physical input [N or N m] of law ``kind`` for state ``(s0, s1, s2, s3)``.

    With gains ``g``, model ``P``, plant kind ``pk`` and input ``limit``; may exceed the
    limit.
    """
    if kind == LQR:
        e0, e1, e2, e3 = error(pk, s0, s1, s2, s3)
        return -(e0 * g[0] + e1 * g[1] + e2 * g[2] + e3 * g[3])
    if kind == SMC_DESIGNED:
        return _smc_designed(pk, g, P, s0, s1, s2, s3)
    if kind == SMC_PAPER:
        return _smc_paper(pk, g, s0, s1, s2, s3)
    if kind == ENERGY_ACROBOT:
        return _energy_acrobot(g, P, limit, s0, s1, s2, s3)
    if kind == ENERGY_CARTPOLE:
        return _energy_cartpole(g, P, limit, s0, s1, s2, s3)
    if kind == ENERGY_PENDUBOT:
        return _energy_pendubot(g, P, limit, s0, s1, s2, s3)
    return math.nan


def states(x: Any) -> FloatArray:
    """``x`` as a contiguous float (n, 4) batch of states, checked."""
    x = np.ascontiguousarray(np.atleast_2d(np.asarray(x, dtype=np.float64)))
    if x.ndim != 2 or x.shape[1] != 4:
        raise ValueError(f"x must have shape (n, 4), got {x.shape}")
    return x


def control_rows(controller: Any, x: Any) -> FloatArray:
    """The physical inputs (n,) of ``controller``'s law for states ``x`` (n, 4).

    The law of :meth:`~hppo.controllers.base.Controller.law`: what its ``control`` returns.
    """
    return _control_rows(controller.law().plain(), states(x))  # type: ignore[no-any-return]


@njit(cache=True)
def _control_rows(law: tuple[Any, ...], x: FloatArray) -> FloatArray:  # pragma: no cover
    """:func:`control` of every row of ``x`` (n, 4); ``law``: :meth:`Law.plain`."""
    kind, g, P, integ, limit = law
    pk = integ[0]
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = control(kind, g, P, pk, limit, x[i, 0], x[i, 1], x[i, 2], x[i, 3])
    return out


@njit(cache=True)
def acrobot_outer_rows(
    g: FloatArray, P: FloatArray, x: FloatArray
) -> FloatArray:  # pragma: no cover - compiled
    """:func:`acrobot_outer` of every row."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = acrobot_outer(g, P, x[i, 0], x[i, 1], x[i, 2], x[i, 3])
    return out


@njit(cache=True)
def cartpole_acceleration_rows(g: FloatArray, x: FloatArray) -> FloatArray:  # pragma: no cover
    """:func:`cartpole_acceleration` of every row."""
    out = np.empty(x.shape[0])
    for i in range(x.shape[0]):
        out[i] = cartpole_acceleration(g, x[i, 0], x[i, 1], x[i, 2], x[i, 3])
    return out
