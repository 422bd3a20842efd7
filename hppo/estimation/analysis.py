r"""The estimator in ``hppo linearize``: its gain and poles, and the closed loop with it (LQG).

With the current-estimate Kalman filter of :class:`~hppo.estimation.KalmanFilter`
and a linear law ``u_k = -G x_hat_k`` on the zero-order-hold model
``(A_d, B_d)``, the closed loop of plant and estimate ``z_k = (x_k, x_hat_k)``
(noise-free, linearised at upright) is

.. math::

    z_{k+1} = \begin{pmatrix} A_d & -B_d G \\ M C A_d & A_d - B_d G - M C A_d \end{pmatrix} z_k

whose eigenvalues are those of the controller, :math:`A_d - B_d G`, and of the
estimator, :math:`(I - M C) A_d` (the separation principle; the report
computes the 8 x 8 matrix and says whether they agree).

A disturbance observer (``disturbance_std > 0``) estimates ``z = (x, w)`` with its own
model :math:`(A_a, B_a, C_a)`, the forces ``w`` it estimates appended as random walks
(:func:`filter_model`); with :math:`G_a = (G\ 0)`, the estimate's row of the loop is then

.. math::

    \hat z_{k+1} = M C A_d\, x_k + \big[(I - M C_a)(A_a - B_a G_a) - M C B_d G_a\big]\,\hat z_k,

which is the plain filter's row when :math:`(A_a, B_a, C_a) = (A_d, B_d, C)`.

Driven by white measurement noise ``v_k`` of covariance ``R`` on the measured channels
(the estimate's update adds ``M v_k``), the loop's stationary covariance ``S`` solves, with
:math:`\mathcal{A}` the matrix above,

.. math::

    S = \mathcal{A} S \mathcal{A}^\top + \begin{pmatrix} 0 \\ M \end{pmatrix} R
        \begin{pmatrix} 0 & M^\top \end{pmatrix}

(:func:`noise_covariance`): how far the *true* state wanders from upright under sensor
noise alone, through the filter and a law (:func:`noise_response`).  :func:`noise_floor`
is the same for the linear-quadratic Gaussian optimum of the angles: a filter designed for
the true process noise (none) and cheap control on the angle errors, a bound (to within
its numerical limit) that no controller of the linearised plant, linear or not, beats on
the angles' summed variance; it scales with the noise.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hppo.controllers.linear import c2d, dlqr_design
from hppo.estimation.estimators import KalmanFilter, observer_model
from hppo.plants.base import Plant
from hppo.types import FloatArray

#: the estimate's own model ``(A_a, B_a, C_a)`` and gain ``M`` (:func:`filter_model`)
EstimateModel = tuple[FloatArray, FloatArray, FloatArray, FloatArray]


def filter_model(plant: Plant[Any], kf: KalmanFilter) -> EstimateModel:
    """``kf``'s model of what it estimates, discretised, and its gain on those states.

    The plain filter: ``(A_d, B_d, C, M)``.  A disturbance observer: the state and the
    forces it estimates (:meth:`~hppo.estimation.KalmanFilter.force_joints`), ``M``'s rows
    of the forces it leaves at 0 dropped.
    """
    n = plant.n_state
    joints = kf.force_joints(plant)
    k = len(joints)
    Ad, Bd = c2d(*observer_model(plant, joints), plant.dt)
    C = np.eye(n + k)[kf.channels]
    M = kf.M[[*range(n), *(n + j for j in joints)]] if k else kf.M
    return Ad, Bd, C, M


def lqg_matrix(Ad: FloatArray, Bd: FloatArray, G: FloatArray, C: FloatArray,
               model: EstimateModel) -> FloatArray:  # fmt: skip
    """The closed-loop matrix of the module docstring, shape (n + m, n + m).

    ``(Ad, Bd, C)``: the plant's; ``model``: the estimate's own and its gain
    (:func:`filter_model`; the plain filter's is ``(Ad, Bd, C, M)``, the (2n, 2n) matrix).
    """
    Aa, Ba, Ca, M = model
    Ga = np.hstack([G, np.zeros((G.shape[0], Aa.shape[0] - Ad.shape[0]))])
    est = (np.eye(Aa.shape[0]) - M @ Ca) @ (Aa - Ba @ Ga) - M @ C @ Bd @ Ga
    return np.block([[Ad, -Bd @ Ga], [M @ C @ Ad, est]])  # type: ignore[no-any-return]


def noise_covariance(Ad: FloatArray, Bd: FloatArray, G: FloatArray, C: FloatArray,
                     R: FloatArray, model: EstimateModel) -> FloatArray:  # fmt: skip
    """Stationary covariance (n + m, n + m) of ``(x, z_hat)`` under measurement noise ``R``.

    The module docstring's Lyapunov equation (``R`` (p, p); the rest as :func:`lqg_matrix`'s);
    infinite where the loop is not stable.
    """
    from scipy.linalg import solve_discrete_lyapunov

    Acl = lqg_matrix(Ad, Bd, G, C, model)
    if np.max(np.abs(np.linalg.eigvals(Acl))) >= 1:
        return np.full(Acl.shape, np.inf)
    M = model[3]
    Bn = np.vstack([np.zeros((Ad.shape[0], M.shape[1])), M])
    return solve_discrete_lyapunov(Acl, Bn @ R @ Bn.T, method="bilinear")  # type: ignore[no-any-return]


def noise_response(plant: Plant[Any], kf: KalmanFilter, G: FloatArray,
                   sensor_std: FloatArray) -> dict[str, Any]:  # fmt: skip
    """Stationary standard deviations of the true state and the input under sensor noise.

    The linear law ``u = -G x_hat`` (1, n) on ``kf``'s estimate (``kf`` designed already:
    its gain is used as it is), measurement noise ``sensor_std`` (n,) on its channels, the
    plant linearised at upright.  ``state_std`` (n,) in the state's units (angles in rad),
    ``input_std`` in the input's; inf where the loop is unstable.
    """
    A, B = plant.linearize("upright")
    Ad, Bd = c2d(A, B, plant.dt)
    C = np.eye(plant.n_state)[kf.channels]
    G = np.atleast_2d(np.asarray(G, dtype=np.float64))
    R = np.diag(np.asarray(sensor_std, dtype=np.float64)[kf.channels] ** 2)
    S = noise_covariance(Ad, Bd, G, C, R, filter_model(plant, kf))
    n = plant.n_state
    if not np.all(np.isfinite(S)):
        return {"state_std": np.full(n, np.inf), "input_std": np.inf}
    x_hat = S[n : 2 * n, n : 2 * n]  # the state estimate's (not the forces')
    return {"state_std": np.sqrt(np.diag(S)[:n]),
            "input_std": float(np.sqrt((G @ x_hat @ G.T)[0, 0]))}  # fmt: skip


#: the floor's filter: process noise this fraction of the largest measured noise stands for
#: none (a fraction, so that the floor scales with the noise exactly) ...
FLOOR_PROCESS_RATIO = 1e-2
#: ... and its law: LQR with the angle errors weighted 1, the other channels this, and the
#: input this (cheap control: the floor's input is not bounded by the plant's limit)
FLOOR_OTHER_WEIGHT, FLOOR_INPUT_WEIGHT = 1e-6, 1e-8


def noise_floor(plant: Plant[Any], sensor_std: FloatArray) -> FloatArray:
    """The angles' stationary standard deviations (n_angles,) at the LQG optimum.

    See the module docstring: :data:`FLOOR_PROCESS_RATIO`, :data:`FLOOR_OTHER_WEIGHT`,
    :data:`FLOOR_INPUT_WEIGHT`; positions measured, ``sensor_std`` (n,), not all 0.
    """
    sensor_std = np.asarray(sensor_std, dtype=np.float64)
    kf = KalmanFilter(measured="positions")
    kf.design(plant, sensor_std)  # for its channels
    kf.process_std = FLOOR_PROCESS_RATIO * float(np.max(sensor_std[kf.channels]))
    kf.design(plant, sensor_std)
    A, B = plant.linearize("upright")
    q = np.full(plant.n_state, FLOOR_OTHER_WEIGHT)
    q[list(plant.angle_index)] = 1.0
    G, _, _ = dlqr_design(A, B, np.diag(q), np.array([[FLOOR_INPUT_WEIGHT]]), plant.dt)
    std = noise_response(plant, kf, G, sensor_std)["state_std"]
    return std[list(plant.angle_index)]  # type: ignore[no-any-return]


def _mags(z: np.ndarray) -> list[float]:
    return sorted(float(v) for v in np.abs(z))


def estimator_report(plant: Plant[Any], kf: KalmanFilter,
                     laws: Mapping[str, FloatArray]) -> dict[str, Any]:  # fmt: skip
    """The filter's design and the LQG closed loop with each linear law ``u = -G e``.

    With, at the filter's design noise (``kf.sensor_std``), each law's stationary angle
    standard deviations (``noise_angle_std_deg``, :func:`noise_response`) and the floor
    (``noise_floor_angle_std_deg``, :func:`noise_floor`).
    """
    A, B = plant.linearize("upright")
    Ad, Bd = c2d(A, B, plant.dt)
    C = np.eye(plant.n_state)[kf.channels]
    est = kf.poles
    out: dict[str, Any] = {
        **kf.describe(),
        "measured_channels": [plant.state_names[i] for i in kf.channels],
        "M": kf.M.tolist(),
        "estimator_pole_magnitudes": _mags(est),
        "estimator_stable": bool(np.max(np.abs(est)) < 1),
        "noise_floor_angle_std_deg": np.rad2deg(noise_floor(plant, kf.sensor_std)).tolist(),
        "lqg": {},
    }
    model = filter_model(plant, kf)
    for name, G in laws.items():
        G = np.atleast_2d(np.asarray(G, dtype=np.float64))
        z = np.linalg.eigvals(lqg_matrix(Ad, Bd, G, C, model))
        union = np.concatenate([np.linalg.eigvals(Ad - Bd @ G), est])
        out["lqg"][name] = {
            "pole_magnitudes": _mags(z),
            "max_magnitude": float(np.max(np.abs(z))),
            "stable": bool(np.max(np.abs(z)) < 1),
            "separation_holds": bool(np.allclose(_mags(z), _mags(union), atol=1e-8)),
            "noise_angle_std_deg": np.rad2deg(
                noise_response(plant, kf, G, kf.sensor_std)["state_std"][list(plant.angle_index)]
            ).tolist(),
        }
    return out
