r"""An estimator's update of one batch row, compiled.

:class:`~hppo.estimation.KalmanFilter` updates its rows through
:func:`kalman_rows`, and the compiled control period
(:mod:`hppo.envs.chain`) through :func:`update_row`: one function, so the two
paths estimate alike, bit for bit.  The record :class:`Filter` is what the
compiled code reads of an estimator (:meth:`hppo.estimation.Estimator.filter`).

Per row and period, the Kalman filter predicts one control period of its
plant model (RK4, the commanded input held, no external forces) and corrects
with the measured channels, the innovation of the angles wrapped:

.. math::

    \hat x^- = f_d(\hat x, u),\qquad
    \hat x = \hat x^- + M\,(y \ominus C \hat x^-)

With a disturbance model (``KalmanFilter(disturbance_std=...)``, the disturbance observer)
the gain has two more rows and the filter estimates the generalised forces ``w`` the model
does not know (friction, pushes, parameter errors) as a random walk: the predictor runs
with the row's ``forces`` held and the innovation corrects them too,

.. math::

    \hat x^- = f_d(\hat x, u, \hat w),\qquad
    \hat x = \hat x^- + M_x\,\nu,\qquad \hat w = \hat w + M_w\,\nu.

With an assumed measurement delay of ``D`` periods (``KalmanFilter(delay=...)``) the
filter runs on the delayed state: its own estimate ``lag`` of the state ``D`` periods ago
is predicted with the input commanded then and corrected with the (delayed) measurement,
and the controller is told ``lag`` predicted through the ``D`` inputs commanded since
(``inputs`` keeps the last ``D + 1``).  With ``D = 0`` ``lag`` is the estimate itself.

With a bank of assumed delays ``D_1 .. D_K`` (``KalmanFilter(delays=[...])``) each member is
that filter with its own delay, its own ``lag`` and forces, all fed the same measurements
and inputs.  Each keeps a score, its innovations' squares over the measured channels'
design deviations, forgotten by ``decay`` per period (a memory of ``delay_memory``
seconds),

.. math::

    J_k \leftarrow \text{decay}\,J_k + \sum_j \big(\nu_{k,j} / \sigma_j\big)^2,

and the controller is told the member in ``current``, at first the first one.  It changes to
the member of least score when that score is below ``switch`` times the told member's
(the hysteresis keeps a pulse's innovations from moving it back and forth).  The members
differ only in which past input each predicts its delayed state with, so they are told
apart by the input's changes: under a bang-bang swing-up the member of the true delay has
the smallest innovations within a few tenths of a second; under a smooth input and encoder
noise it may not be found at all, and the first member stays told.  A bank of one delay is
the single filter, bit for bit.

A row whose estimate is not finite restarts from its measurement (zeros in
the channels not measured).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.plants import kernels
from hppo.types import FloatArray

#: estimator kinds: the true state itself (no sensor model in the loop), the measurement
#: (``none``), a Kalman filter
TRUE_STATE = 0
MEASUREMENT = 1
KALMAN = 2


class Filter(NamedTuple):
    """An estimator as the compiled period reads it."""

    kind: int
    #: the estimates (n, 4), updated in place
    x_hat: FloatArray
    #: the filter's estimate of the delayed state (n, 4 K), a member's four after another's:
    #: ``x_hat`` itself for one filter without a delay
    lag: FloatArray
    #: the last ``max(D) + 1`` commanded inputs per row (n, max(D) + 1), the oldest first
    inputs: FloatArray
    #: the estimated generalised forces per row (n, 2 K), of the delayed state's period, a
    #: member's two after another's (zeros and unread without a disturbance model)
    forces: FloatArray
    #: Kalman: gain on the innovation of the measured channels (4, p); with a disturbance
    #: model (6, p), its last two rows the forces'
    gain: FloatArray
    #: the measured channels (p,) and whether each is an angle (p,)
    channels: np.ndarray
    angles: np.ndarray
    #: the bank's assumed delays in periods (K,): one for a single filter
    delays: np.ndarray
    #: each row's members' scores (n, K) and the member it tells (n,): unread for one filter
    scores: FloatArray
    current: np.ndarray
    #: the bank's choice: ``[decay, switch, 1 / sigma_j of each measured channel...]``
    select: FloatArray
    #: the predictor: the model's parameters (1, k) and step (a plain Integration)
    params: FloatArray
    integration: tuple[Any, ...]


@njit(cache=True, inline="always")
def update_row(
    kind: int, x_hat: FloatArray, lag: FloatArray, inputs: FloatArray, forces: FloatArray,
    gain: FloatArray, channels: np.ndarray, angles: np.ndarray, delays: np.ndarray,
    scores: FloatArray, current: np.ndarray, select: FloatArray, P: FloatArray,
    m: kernels.Integration, i: int,
    y0: float, y1: float, y2: float, y3: float, u: float,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """Row ``i``'s estimate after a period with commanded input ``u`` and measurement ``y``."""
    if kind == TRUE_STATE:
        return
    if kind == MEASUREMENT:
        x_hat[i, 0], x_hat[i, 1], x_hat[i, 2], x_hat[i, 3] = y0, y1, y2, y3
        return
    y = (y0, y1, y2, y3)
    d1 = inputs.shape[1]  # max(D) + 1
    for j in range(d1 - 1):
        inputs[i, j] = inputs[i, j + 1]
    inputs[i, d1 - 1] = u
    observer = gain.shape[0] > 4
    bank = delays.shape[0] > 1
    for k in range(delays.shape[0]):
        o, ow = 4 * k, 2 * k
        w0, w1 = (forces[i, ow], forces[i, ow + 1]) if observer else (0.0, 0.0)
        p0, p1, p2, p3 = kernels.advance_forced(  # with the input commanded D periods ago
            m, P, 0, lag[i, o], lag[i, o + 1], lag[i, o + 2], lag[i, o + 3],
            inputs[i, d1 - 1 - delays[k]], w0, w1,
        )  # fmt: skip
        prior = (p0, p1, p2, p3)
        post = [p0, p1, p2, p3, w0, w1]
        nu = [0.0, 0.0, 0.0, 0.0]  # the innovation of each measured channel
        score = 0.0
        for j in range(channels.shape[0]):
            v = y[channels[j]] - prior[channels[j]]
            nu[j] = kernels.wrap(v) if angles[j] else v
            score += (nu[j] * select[2 + j]) ** 2 if bank else 0.0
        for a in range(gain.shape[0]):
            s = 0.0
            for j in range(channels.shape[0]):
                s += nu[j] * gain[a, j]
            post[a] += s
        if bank:
            scores[i, k] = select[0] * scores[i, k] + (score if np.isfinite(score) else 1e300)
        _wrap_angles(m.kind, post)
        if not (_finite(post) and np.isfinite(post[4]) and np.isfinite(post[5])):
            post = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
            for j in range(channels.shape[0]):
                post[channels[j]] = y[channels[j]]
        lag[i, o], lag[i, o + 1], lag[i, o + 2], lag[i, o + 3] = post[0], post[1], post[2], post[3]
        if observer:
            forces[i, ow], forces[i, ow + 1] = post[4], post[5]
    c = 0
    if bank:
        best = 0
        for k in range(1, delays.shape[0]):
            if scores[i, k] < scores[i, best]:
                best = k
        if scores[i, best] < select[1] * scores[i, current[i]]:
            current[i] = best
        c = current[i]
    elif delays[0] == 0:
        return  # lag is x_hat
    o = 4 * c
    w0, w1 = (forces[i, 2 * c], forces[i, 2 * c + 1]) if observer else (0.0, 0.0)
    q = [lag[i, o], lag[i, o + 1], lag[i, o + 2], lag[i, o + 3]]
    for j in range(d1 - delays[c], d1):  # through the inputs commanded since the measured state
        q0, q1, q2, q3 = kernels.advance_forced(m, P, 0, q[0], q[1], q[2], q[3], inputs[i, j],
                                                w0, w1)  # fmt: skip
        q = [q0, q1, q2, q3]
    _wrap_angles(m.kind, q)
    if not _finite(q):
        q = [lag[i, o], lag[i, o + 1], lag[i, o + 2], lag[i, o + 3]]
    x_hat[i, 0], x_hat[i, 1], x_hat[i, 2], x_hat[i, 3] = q[0], q[1], q[2], q[3]


@njit(cache=True, inline="always")
def _wrap_angles(kind: int, x: list[float]) -> None:  # pragma: no cover - compiled
    """Wrap the angle channels of ``x`` in place (the cart–pole's one, the others' two)."""
    if kind == kernels.CARTPOLE:
        x[2] = kernels.wrap(x[2])
    else:
        x[0], x[1] = kernels.wrap(x[0]), kernels.wrap(x[1])


@njit(cache=True, inline="always")
def _finite(x: list[float]) -> bool:  # pragma: no cover - compiled
    return bool(np.isfinite(x[0]) and np.isfinite(x[1]) and np.isfinite(x[2])
                and np.isfinite(x[3]))  # fmt: skip


@njit(cache=True)
def kalman_rows(
    f: tuple[Any, ...], rows: np.ndarray, y: FloatArray, u: FloatArray
) -> None:  # pragma: no cover - compiled
    """:func:`update_row` of ``rows`` with measurements ``y`` (k, 4) and inputs ``u`` (k,).

    ``f``: a :class:`Filter` as a plain tuple.
    """
    (kind, x_hat, lag, inputs, forces, gain, channels, angles, delays, scores, current, select,
     P, integ) = f  # fmt: skip
    m = kernels.Integration(*integ)
    for k in range(rows.shape[0]):
        update_row(kind, x_hat, lag, inputs, forces, gain, channels, angles, delays, scores,
                   current, select, P, m, rows[k], y[k, 0], y[k, 1], y[k, 2], y[k, 3],
                   u[k])  # fmt: skip
