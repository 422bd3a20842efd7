"""Typed wrappers around python-control's ``*args`` API (one place, as STYLE asks).

python-control (some 2 s to import) is imported by the functions that call it, so
importing the controllers, the estimators or the builders does not pay for it.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import numpy as np

from hppo.types import FloatArray


@contextlib.contextmanager
def _solving(what: str) -> Iterator[None]:
    """python-control's failures (a Riccati equation without a solution) as one ValueError."""
    import control as ct

    try:
        yield
    except (ct.ControlArgument, ct.ControlDimension, np.linalg.LinAlgError,
            ArithmeticError) as e:  # fmt: skip
        raise ValueError(
            f"{what} has no solution for this linearisation ({' '.join(str(e).split())}): "
            "check the plant's parameters and the weights"
        ) from None


def _check(A: FloatArray, B: FloatArray) -> tuple[FloatArray, FloatArray]:
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise ValueError(f"A must be square (n, n), got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != A.shape[0]:
        raise ValueError(f"B must have shape ({A.shape[0]}, m), got {B.shape}")
    return A, B


def lqr_design(
    A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Continuous-time LQR: gain ``K`` (u = -K x), Riccati solution ``P``, closed-loop poles.

    >>> K, P, poles = lqr_design([[0, 1], [0, 0]], [[0], [1]], np.eye(2), [[1.0]])
    >>> bool(np.all(poles.real < 0))
    True
    """
    A, B = _check(A, B)
    Q = np.atleast_2d(np.asarray(Q, dtype=np.float64))
    R = np.atleast_2d(np.asarray(R, dtype=np.float64))
    if Q.shape != A.shape:
        raise ValueError(f"Q must have shape {A.shape}, got {Q.shape}")
    if R.shape != (B.shape[1], B.shape[1]):
        raise ValueError(f"R must have shape {(B.shape[1], B.shape[1])}, got {R.shape}")
    import control as ct

    with _solving("the LQR design"):
        K, P, E = ct.lqr(A, B, Q, R)
    return np.asarray(K, dtype=np.float64), np.asarray(P, dtype=np.float64), np.asarray(E)


def lqr_gain(A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray) -> FloatArray:
    """Continuous-time LQR gain ``K`` with ``u = -K x``."""
    return lqr_design(A, B, Q, R)[0]


def dlqr_design(
    A: FloatArray, B: FloatArray, Q: FloatArray, R: FloatArray, dt: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Discrete-time LQR on the zero-order-hold discretisation at period ``dt``."""
    import control as ct

    A, B = _check(A, B)
    Ad, Bd = c2d(A, B, dt)
    with _solving("the discrete LQR design"):
        K, P, E = ct.dlqr(Ad, Bd, np.atleast_2d(Q), np.atleast_2d(R))
    return np.asarray(K, dtype=np.float64), np.asarray(P, dtype=np.float64), np.asarray(E)


def c2d(A: FloatArray, B: FloatArray, dt: float) -> tuple[FloatArray, FloatArray]:
    """Zero-order-hold discretisation of ``(A, B)`` at period ``dt`` [s]."""
    A, B = _check(A, B)
    if dt <= 0:
        raise ValueError(f"dt must be > 0 s, got {dt}")
    import control as ct

    n, m = B.shape
    sysd = ct.c2d(ct.ss(A, B, np.eye(n), np.zeros((n, m))), dt, method="zoh")
    return np.asarray(sysd.A, dtype=np.float64), np.asarray(sysd.B, dtype=np.float64)


def place_poles(A: FloatArray, B: FloatArray, poles: FloatArray) -> FloatArray:
    """State-feedback gain ``K`` placing the eigenvalues of ``A - B K`` at ``poles``."""
    import control as ct

    A, B = _check(A, B)
    return np.asarray(ct.place(A, B, np.asarray(poles)), dtype=np.float64)


def controllability_rank(A: FloatArray, B: FloatArray) -> int:
    """Rank of the controllability matrix ``[B, AB, A^2 B, ...]``."""
    import control as ct

    A, B = _check(A, B)
    return int(np.linalg.matrix_rank(ct.ctrb(A, B)))


def kalman_design(
    A: FloatArray, G: FloatArray, C: FloatArray, QN: FloatArray, RN: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray]:
    r"""Stationary discrete Kalman filter of ``x+ = A x + B u + G w``, ``y = C x + v``.

    ``QN = E[w w']``, ``RN = E[v v']``.  python-control's ``dlqe`` solves the
    filter Riccati equation for ``P``, the covariance of the *predicted* state;
    this returns the gain ``M`` of the *current* estimate (predict, then correct
    with the measurement of the same instant), its ``P`` and the estimator's
    poles, the eigenvalues of :math:`(I - M C) A`:

    .. math::

        \hat x_k = \hat x_k^- + M (y_k - C \hat x_k^-),\qquad M = P C^\top (C P C^\top + R)^{-1}

    >>> M, P, poles = kalman_design([[1, 0.01], [0, 1]], [[0], [0.01]], [[1, 0]], [[1.0]], [[1e-6]])
    >>> bool(np.all(np.abs(poles) < 1))
    True
    """
    A = np.atleast_2d(np.asarray(A, dtype=np.float64))
    G = np.atleast_2d(np.asarray(G, dtype=np.float64))
    C = np.atleast_2d(np.asarray(C, dtype=np.float64))
    QN = np.atleast_2d(np.asarray(QN, dtype=np.float64))
    RN = np.atleast_2d(np.asarray(RN, dtype=np.float64))
    n = A.shape[0]
    if A.shape != (n, n) or G.shape[0] != n or C.shape[1] != n:
        raise ValueError(f"A (n, n), G (n, q), C (p, n) with n = {n}; got {A.shape}, "
                         f"{G.shape}, {C.shape}")  # fmt: skip
    if QN.shape != (G.shape[1],) * 2 or RN.shape != (C.shape[0],) * 2:
        raise ValueError(f"QN must be {(G.shape[1],) * 2} and RN {(C.shape[0],) * 2}, "
                         f"got {QN.shape}, {RN.shape}")  # fmt: skip
    import control as ct

    with _solving("the Kalman filter design"):
        _, P, _ = ct.dlqe(A, G, C, QN, RN)
        P = np.asarray(P, dtype=np.float64)
        M = P @ C.T @ np.linalg.inv(C @ P @ C.T + RN)
    poles = np.asarray(np.linalg.eigvals((np.eye(n) - M @ C) @ A), dtype=np.complex128)
    return M, P, poles  # type: ignore[return-value]
