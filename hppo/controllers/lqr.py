"""Linear-quadratic regulator about the upright equilibrium (python-control).

The baseline a control engineer would pick for balancing, and which the paper
lacks.  The gain comes from :func:`hppo.controllers.linear.lqr_design` on the
plant's analytic linearisation ``plant.linearize("upright")``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller
from hppo.controllers.linear import lqr_design
from hppo.plants.base import Plant
from hppo.types import FloatArray

if TYPE_CHECKING:  # the compiled laws (numba): imported by the methods that run them
    from hppo.controllers.laws import Law

#: Default state weights ``diag(Q)`` on the error ``e`` (see :func:`state_error`)
#: and input weight ``R``, per plant name.
DEFAULT_WEIGHTS: dict[str, tuple[tuple[float, ...], float]] = {
    # (x [m], x_dot [m/s], theta error [rad], theta_dot [rad/s]), force [N]
    "cartpole": ((10.0, 1.0, 100.0, 1.0), 0.1),
    # (theta1 error, theta2 error [rad], theta1_dot, theta2_dot [rad/s]), torque [N m]
    "acrobot": ((1.0, 1.0, 1.0, 1.0), 0.1),
    # the angles 10x: of 300 starts U(-0.05, 0.05) about upright (seed 100), 15 % pass the
    # balance task's 12 deg on some joint against 19 % with diag(1, 1, 1, 1) (the elbow
    # swings as the shoulder catches link 2: no weighting tried kept all within 12 deg)
    "pendubot": ((10.0, 10.0, 1.0, 1.0), 0.1),
}


def weight_matrix(value: Any, n: int, name: str) -> FloatArray:
    """A symmetric positive semi-definite ``(n, n)`` weight from ``n`` diagonal values or a matrix.

    >>> weight_matrix([1, 2], 2, "Q").tolist()
    [[1.0, 0.0], [0.0, 2.0]]
    """
    a = np.asarray(value, dtype=np.float64)
    if a.ndim == 0 and n == 1:
        a = a.reshape(1, 1)
    elif a.shape == (n,):
        a = np.diag(a)
    if a.shape != (n, n) or not np.all(np.isfinite(a)):
        raise ValueError(
            f"{name} must be {n} finite diagonal values or a ({n}, {n}) matrix, got shape "
            f"{np.shape(value)}"
        )
    if not np.allclose(a, a.T) or np.min(np.linalg.eigvalsh(a)) < -1e-12:
        raise ValueError(f"{name} must be symmetric positive semi-definite, got {a.tolist()}")
    return a


def complex_pairs(z: Any) -> list[list[float]]:
    """Complex numbers as plain ``[real, imag]`` pairs (YAML/JSON friendly), sorted by real part.

    >>> complex_pairs([-1 + 2j, -3])
    [[-3.0, 0.0], [-1.0, 2.0]]
    """
    z = np.asarray(z, dtype=np.complex128).ravel()
    z = z[np.lexsort((z.imag, z.real))]
    return [[float(v.real), float(v.imag)] for v in z]


class LQRController(Controller):
    r"""LQR state feedback about upright, with wrapped angle errors.

    .. math::

        u = -K e,\qquad K = R^{-1} B^\top P,\qquad
        A^\top P + P A - P B R^{-1} B^\top P + Q = 0

    with ``A, B = plant.linearize("upright")`` and ``e = state_error(plant, x)``.

    Parameters
    ----------
    plant : Plant
        The controller's model (``cartpole``, ``acrobot`` or ``pendubot``).
    Q : sequence of 4 floats or (4, 4) array, optional
        State weight on ``e``; default per plant (:data:`DEFAULT_WEIGHTS`):
        cart–pole ``diag(10, 1, 100, 1)``, acrobot ``diag(1, 1, 1, 1)`` (the
        widest basin under the paper's 10 N m limit among the weights we tried), pendubot
        ``diag(10, 10, 1, 1)``.
    R : float, optional
        Input weight > 0; default 0.1 (cart–pole N^-2, acrobot and pendubot (N m)^-2).

    Attributes
    ----------
    K : ndarray, shape (1, 4)
        Gain, ``u = -K e``.
    P : ndarray, shape (4, 4)
        Riccati solution.
    poles : ndarray, shape (4,)
        Closed-loop eigenvalues of ``A - B K``.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> ctrl = LQRController(make_plant("cartpole"))
    >>> bool(np.all(ctrl.poles.real < 0))
    True
    >>> abs(float(ctrl.control(ctrl.plant.upright)[0]))
    0.0
    """

    name: ClassVar[str] = "lqr"
    plants: ClassVar[tuple[str, ...]] = ("cartpole", "acrobot", "pendubot")

    def __init__(
        self,
        plant: Plant[Any],
        *,
        Q: Sequence[float] | FloatArray | None = None,
        R: float | FloatArray | None = None,
    ) -> None:
        super().__init__(plant)
        q_default, r_default = DEFAULT_WEIGHTS[plant.name]
        self.Q = weight_matrix(q_default if Q is None else Q, plant.n_state, "Q")
        self.R = weight_matrix(r_default if R is None else R, 1, "R")
        if self.R[0, 0] <= 0:
            raise ValueError(f"R must be > 0, got {self.R[0, 0]}")
        self.A, self.B = plant.linearize("upright")
        self.K, self.P, self.poles = lqr_design(self.A, self.B, self.Q, self.R)

    def law(self) -> Law:
        """The law ``u = -K e`` compiled, with this controller's gain ``K``."""
        from hppo.controllers import laws

        return laws.law_of(laws.LQR, self.K[0], self.plant)

    def control(self, x: FloatArray) -> FloatArray:
        """Force [N] or torque [N m] ``-K e`` for states ``x`` (n, 4), shape (n,)."""
        from hppo.controllers.laws import control_rows

        return control_rows(self, x)

    def describe(self) -> dict[str, Any]:
        """``Q``, ``R``, the gain ``K`` and the closed-loop poles as plain data, for reports."""
        return {
            "controller": self.name,
            "Q": self.Q.tolist(),
            "R": float(self.R[0, 0]),
            "K": self.K[0].tolist(),
            "poles": complex_pairs(self.poles),
        }
