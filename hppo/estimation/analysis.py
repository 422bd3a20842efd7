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
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from hppo.controllers.linear import c2d
from hppo.estimation.estimators import KalmanFilter
from hppo.plants.base import Plant
from hppo.types import FloatArray


def lqg_matrix(Ad: FloatArray, Bd: FloatArray, G: FloatArray, M: FloatArray,
               C: FloatArray) -> FloatArray:  # fmt: skip
    """The closed-loop matrix of the module docstring, shape (2n, 2n)."""
    MCA = M @ C @ Ad
    return np.block([[Ad, -Bd @ G], [MCA, Ad - Bd @ G - MCA]])  # type: ignore[no-any-return]


def _mags(z: np.ndarray) -> list[float]:
    return sorted(float(v) for v in np.abs(z))


def estimator_report(plant: Plant[Any], kf: KalmanFilter,
                     laws: Mapping[str, FloatArray]) -> dict[str, Any]:  # fmt: skip
    """The filter's design and the LQG closed loop with each linear law ``u = -G e``."""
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
        "lqg": {},
    }
    for name, G in laws.items():
        G = np.atleast_2d(np.asarray(G, dtype=np.float64))
        z = np.linalg.eigvals(lqg_matrix(Ad, Bd, G, kf.M, C))
        union = np.concatenate([np.linalg.eigvals(Ad - Bd @ G), est])
        out["lqg"][name] = {
            "pole_magnitudes": _mags(z),
            "max_magnitude": float(np.max(np.abs(z))),
            "stable": bool(np.max(np.abs(z)) < 1),
            "separation_holds": bool(np.allclose(_mags(z), _mags(union), atol=1e-8)),
        }
    return out
