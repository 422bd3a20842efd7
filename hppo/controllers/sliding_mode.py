"""Sliding-mode balance control: the paper's law as printed, and a designed surface.

Two variants share one class:

``paper``
    The law of the paper (section 3, eq. 20 and section 4.2): one surface per
    angle, a weighted total surface and a boundary layer.  Reproduced as
    printed so that it can be measured, not fixed.
``designed``
    A sliding surface ``s = c e`` designed on the linearised plant
    (regular form + LQR on the reduced dynamics, python-control), with the
    equivalent control computed from the nonlinear model and a boundary layer
    against chattering.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller
from hppo.controllers.errors import state_error
from hppo.controllers.linear import lqr_design
from hppo.controllers.lqr import complex_pairs, weight_matrix
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import positive

if TYPE_CHECKING:  # the compiled laws (numba): imported by the methods that run them
    from hppo.controllers.laws import Law

#: the variants: the law as the paper prints it, and ours with a surface designed from the
#: linearised plant (the default everywhere)
PAPER, DESIGNED = "paper", "designed"
VARIANTS = (PAPER, DESIGNED)

#: (angle index, rate index) in the error vector, per plant.
ANGLE_RATE: dict[str, tuple[tuple[int, int], ...]] = {
    "cartpole": ((2, 3),),
    "acrobot": ((0, 2), (1, 3)),
    "pendubot": ((0, 2), (1, 3)),
}

#: The paper's gains (section 4.2): lambdas, K, weights alpha.
PAPER_GAINS: dict[str, dict[str, tuple[float, ...]]] = {
    "cartpole": {"lambdas": (5.0,), "gains": (20.0,), "weights": (1.0,)},
    "acrobot": {"lambdas": (1.2, 1.0), "gains": (30.0, 2.0), "weights": (0.7, 0.3)},
    # not in the paper: the acrobot's, for the same links (expected to fail as there)
    "pendubot": {"lambdas": (1.2, 1.0), "gains": (30.0, 2.0), "weights": (0.7, 0.3)},
}
#: The paper's switching gain (printed for the cart–pole; we use it for both) and our
#: boundary-layer thickness (the paper gives no value of phi).
PAPER_ETA = 1.5
PAPER_PHI = 0.1
#: the widest boundary layer: wider, sat(s / phi) is about 0 wherever the plant can be
MAX_PHI = 1000.0

#: Defaults of the designed variant, per plant: surface weight diag(Q) on the
#: error e, reaching gain k [1/s], switching gain eta, boundary layer phi.
#: With ``c B = 1``, ``eta`` is in input units (N or N m) and ``phi`` in the
#: units of ``s`` (input units times seconds).
DESIGNED_DEFAULTS: dict[str, dict[str, Any]] = {
    # k = 20 (not 5): a 5 N x 0.1 s push is recovered to < 0.5 deg in 0.14 s instead of
    # 0.96 s, with the same +-20 deg basin (`hppo evaluate task=balance disturbance=impulse`)
    "cartpole": {"Q": (1.0, 1.0, 10.0, 1.0), "k": 20.0, "eta": 1.5, "phi": 0.1},
    "acrobot": {"Q": (1.0, 1.0, 1.0, 1.0), "k": 20.0, "eta": 1.5, "phi": 0.1},
    "pendubot": {"Q": (1.0, 1.0, 1.0, 1.0), "k": 20.0, "eta": 1.5, "phi": 0.1},
}
#: What a (plant, preset) changes in :data:`DESIGNED_DEFAULTS`: the balancer of the hybrid
#: (PPO's swing-up) and of no swing-up; :data:`SWINGUP_DESIGNED_DEFAULTS` may differ.  The
#: acrobot ``realaigym`` (RealAIGym's robot): ``Q = diag(10, 10, 1, 1)``, whose slowest
#: sliding pole is at -3.2 rad/s (``diag(1, 1, 1, 1)``: -1.0).  On the slow surface, a
#: heavier second link or Coulomb friction at the elbow left the hybrid resting at a wrong
#: equilibrium 0.5-0.8 rad from upright (the robustness protocol's model category); the
#: faster surface holds more of them (``test_faster_surface_holds_a_heavier_second_link``)
#: but tolerates less measurement delay.  Chosen on the protocol's validation split (never
#: the test) over diagonal weights placing that pole at -1 to -17 rad/s, on two trained
#: hybrids with the Kalman filter (benchmarks/README, measurement history, 2026-12-24).
#: The pendubot keeps ``diag(1, 1, 1, 1)``: no weight did better there by more than the
#: split's noise.
PRESET_DESIGNED_DEFAULTS: dict[tuple[str, str], dict[str, Any]] = {
    ("acrobot", "realaigym"): {"Q": (10.0, 10.0, 1.0, 1.0)},
}
#: What a (plant, preset, swing-up) changes in :data:`PRESET_DESIGNED_DEFAULTS`.  The
#: acrobot ``realaigym`` energy swing-up keeps ``diag(1, 1, 1, 1)``: on the same validation
#: split it scored lower with ``diag(10, 10, 1, 1)``.
SWINGUP_DESIGNED_DEFAULTS: dict[tuple[str, str, str], dict[str, Any]] = {
    ("acrobot", "realaigym", "energy"): {"Q": (1.0, 1.0, 1.0, 1.0)},
}


def designed_defaults(plant: Plant[Any], swingup: str | None = None) -> dict[str, Any]:
    """The designed variant's defaults on ``plant``, balancing after ``swingup``.

    :data:`DESIGNED_DEFAULTS` of the plant, updated by its preset's
    :data:`PRESET_DESIGNED_DEFAULTS`, then by :data:`SWINGUP_DESIGNED_DEFAULTS`.
    """
    key = (plant.name, str(plant.preset))
    return {**DESIGNED_DEFAULTS[plant.name], **PRESET_DESIGNED_DEFAULTS.get(key, {}),
            **SWINGUP_DESIGNED_DEFAULTS.get((*key, str(swingup)), {})}  # fmt: skip


def sat(z: FloatArray) -> FloatArray:
    """Unit saturation ``clip(z, -1, 1)``, the boundary-layer replacement of ``sign``."""
    return np.clip(z, -1.0, 1.0)  # type: ignore[no-any-return]


def regular_form(B: FloatArray) -> FloatArray:
    """Orthogonal ``T`` (4, 4) with ``T B = (0, 0, 0, b2)``, ``b2 != 0``.

    From the complete QR decomposition of ``B`` with the first row moved last.

    >>> T = regular_form(np.array([[0.0], [1.0], [0.0], [2.0]]))
    >>> np.round(T @ np.array([[0.0], [1.0], [0.0], [2.0]]), 12).ravel().tolist()[:3]
    [0.0, 0.0, 0.0]
    """
    B = np.asarray(B, dtype=np.float64)
    if B.ndim != 2 or B.shape[1] != 1 or not np.any(B != 0):
        raise ValueError(f"B must be a nonzero column of shape (n, 1), got {B.shape}")
    q, _ = np.linalg.qr(B, mode="complete")
    return np.roll(q.T, -1, axis=0)  # type: ignore[no-any-return]


def design_surface(
    A: FloatArray, B: FloatArray, Q: FloatArray
) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray]:
    r"""Optimal sliding surface ``s = c e`` of a single-input linear system.

    In regular form ``z = T e`` (``T B = (0, b2)``) the reduced dynamics are
    ``z1' = A11 z1 + A12 z2`` with ``z2`` a virtual input.  LQR on the cost
    ``int z^T (T Q T^T) z dt`` (cross term included) gives ``z2 = -K1 z1`` and

    .. math::

        s = z_2 + K_1 z_1 = [K_1\;\; 1]\, T e,\qquad
        \dot z_1 = (A_{11} - A_{12} K_1) z_1 \text{ on } s = 0

    scaled so that ``c B = 1``.

    Returns
    -------
    c : ndarray, shape (4,)
        Surface row, ``c B = 1``.
    K1 : ndarray, shape (1, 3)
        Reduced-state gain.
    sliding_poles : ndarray, shape (3,)
        Eigenvalues of ``A11 - A12 K1`` (the dynamics on the surface).
    T : ndarray, shape (4, 4)
        The orthogonal regular-form transform.
    """
    A = np.asarray(A, dtype=np.float64)
    T = regular_form(B)
    Az = T @ A @ T.T
    Qz = T @ Q @ T.T
    A11, A12 = Az[:3, :3], Az[:3, 3:]
    Q11, Q12, Q22 = Qz[:3, :3], Qz[:3, 3:], Qz[3:, 3:]
    if Q22[0, 0] <= 0:
        raise ValueError("Q must weight the input direction B (T Q T^T [3, 3] > 0); use Q > 0")
    # remove the cross term: v = z2 + Q22^-1 Q12^T z1
    N = np.linalg.solve(Q22, Q12.T)
    Qv = Q11 - Q12 @ N
    # symmetric in exact arithmetic; rounding makes it not quite so for unequal weights
    Kv, _, _ = lqr_design(A11 - A12 @ N, A12, 0.5 * (Qv + Qv.T), Q22)
    K1 = Kv + N
    poles = np.linalg.eigvals(A11 - A12 @ K1)
    c = np.concatenate([K1[0], [1.0]]) @ T
    cB = float(c @ B[:, 0])
    return c / cB, K1, poles, T


def _per_angle(value: Any, n: int, name: str) -> tuple[float, ...]:
    a = np.atleast_1d(np.asarray(value, dtype=np.float64))
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be {n} finite value(s), one per angle, got {value!r}")
    return tuple(float(v) for v in a)


class SlidingModeController(Controller):
    r"""Sliding-mode balance controller, ``variant="paper"`` or ``"designed"``.

    **paper** — the law as printed (section 3 and 4.2).  Per angle ``i``
    with error ``e_i`` (wrapped, see :func:`state_error`):

    .. math::

        s_i = \dot e_i + \lambda_i e_i,\qquad s = \sum_i \alpha_i s_i,\qquad
        u = -\sum_i K_i s_i - \eta\,\mathrm{sat}(s/\varphi)

    Acrobot: ``lambda = (1.2, 1)``, ``K = (30, 2)``, ``alpha = (0.7, 0.3)`` on
    ``(theta1 - pi, theta2)`` in our convention (``theta = 0`` down, CCW, the
    same as the paper's Spong model).  It is implemented as printed and *not*
    fixed: it sums the surfaces of an underactuated system and is unstable
    (see :func:`hppo.controllers.analysis.linearize_report`).
    Cart–pole: one angle, ``lambda = 5``, ``K = 20``, ``alpha = 1``, on the
    pole angle only — the cart position is ignored, as in the paper, so the
    cart drifts.  The paper's angle sign is ambiguous; we take
    ``e = sign(B_theta) wrap(theta - pi)`` where ``B_theta`` is the
    ``theta_dot`` row of the upright linearisation ``B``.  For our cart–pole
    ``B_theta = m_p l / det M > 0`` (a push to ``+x`` turns the pole CCW), so
    ``e = wrap(theta - pi)`` and the printed law pushes the cart under the
    falling pole (the catching direction).  Both variants default to
    ``eta = 1.5`` and ``phi = 0.1`` (the paper gives no ``phi``).

    **designed** — surface ``s = c e`` from :func:`design_surface` on the
    linearised plant (regular form, LQR on the reduced 3-state pair, cart
    position included), ``c B = 1``.  The dynamics are affine in the input,
    ``f(x, u) = f_0(x) + g(x) u``, so with the nonlinear model:

    .. math::

        u = -\frac{c f_0(x) + k s + \eta\,\mathrm{sat}(s/\varphi)}{\max(c\,g(x),\;
            \rho\, c B)}

    which gives ``ds/dt = -k s - eta sat(s/phi)`` wherever ``c g(x) >= rho c B``.
    Far from upright ``c g(x)`` can shrink or change sign; the denominator is
    then held at ``rho c B`` (``rho = min_gain_ratio``) so the input keeps the
    sign that reduces ``s`` near upright and stays finite.

    Parameters
    ----------
    plant : Plant
        The controller's model (``cartpole``, ``acrobot`` or ``pendubot``).
    variant : {"designed", "paper"}
        ``designed`` (default): the surface of :func:`design_surface` on the linearisation;
        ``paper``: the law as the paper prints it.
    eta : float, optional
        Switching gain >= 0; default 1.5.
    phi : float, optional
        Boundary-layer thickness > 0; default 0.1.
    lambdas, gains, weights : sequence of float, optional
        ``paper`` only: ``lambda_i``, ``K_i``, ``alpha_i`` per angle (defaults
        :data:`PAPER_GAINS`).
    Q : sequence of 4 floats or (4, 4) array, optional
        ``designed`` only: error weight of the surface design (default
        :func:`designed_defaults`: cart–pole ``diag(1, 1, 10, 1)``, acrobot and
        pendubot ``diag(1, 1, 1, 1)``, the acrobot ``realaigym`` ``diag(10, 10, 1, 1)``).
    k : float, optional
        ``designed`` only: linear reaching gain > 0 [1/s]; default 20 (cart–pole:
        fast push recovery; acrobot: its basin under the 10 N m limit grows with it).
    min_gain_ratio : float
        ``designed`` only: ``rho`` in (0, 1], the floor of ``c g(x)`` relative to ``c B``.
    swingup : str, optional
        The controller it takes over from (``"energy"``; None: PPO's, or none), whose
        defaults apply (:func:`designed_defaults`).

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> smc = SlidingModeController(make_plant("cartpole"), variant="designed")
    >>> bool(np.all(smc.sliding_poles.real < 0))
    True
    >>> round(float(smc.c @ smc.B[:, 0]), 12)
    1.0
    """

    name: ClassVar[str] = "smc"
    plants: ClassVar[tuple[str, ...]] = ("cartpole", "acrobot", "pendubot")

    def __init__(
        self,
        plant: Plant[Any],
        *,
        variant: str = DESIGNED,
        eta: float | None = None,
        phi: float | None = None,
        lambdas: Sequence[float] | None = None,
        gains: Sequence[float] | None = None,
        weights: Sequence[float] | None = None,
        Q: Sequence[float] | FloatArray | None = None,
        k: float | None = None,
        min_gain_ratio: float = 0.1,
        swingup: str | None = None,
    ) -> None:
        super().__init__(plant)
        if variant not in VARIANTS:
            raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
        self.variant = variant
        self.A, self.B = plant.linearize("upright")
        self.pairs = ANGLE_RATE[plant.name]
        d = designed_defaults(plant, swingup)
        if variant == PAPER:
            d = {**d, "eta": PAPER_ETA, "phi": PAPER_PHI}
        self.eta = positive("eta", d["eta"] if eta is None else eta, allow_zero=True)
        self.phi = positive("phi", d["phi"] if phi is None else phi)
        if self.phi > MAX_PHI:
            raise ValueError(f"phi must be at most {MAX_PHI:g} (a boundary layer that wide "
                             f"turns the switching term off), got {self.phi:g}")  # fmt: skip
        if variant == PAPER:
            extra = {"Q": Q, "k": k}
            given = [name for name, v in extra.items() if v is not None]
            if given:
                raise ValueError(f"{given} apply to variant='designed' only, not 'paper'")
            pg = PAPER_GAINS[plant.name]
            n = len(self.pairs)
            self.lambdas = _per_angle(pg["lambdas"] if lambdas is None else lambdas, n, "lambdas")
            self.gains = _per_angle(pg["gains"] if gains is None else gains, n, "gains")
            self.weights = _per_angle(pg["weights"] if weights is None else weights, n, "weights")
            if plant.name == "cartpole":
                self.error_sign = float(np.sign(self.B[self.pairs[0][1], 0]))
            else:
                self.error_sign = 1.0  # as printed, in our (= the paper's) convention
        else:
            extra = {"lambdas": lambdas, "gains": gains, "weights": weights}
            given = [name for name, v in extra.items() if v is not None]
            if given:
                raise ValueError(f"{given} apply to variant='paper' only, not 'designed'")
            self.Q = weight_matrix(d["Q"] if Q is None else Q, plant.n_state, "Q")
            self.k = positive("k", d["k"] if k is None else k)
            rho = float(min_gain_ratio)
            if not (0 < rho <= 1):
                raise ValueError(f"min_gain_ratio must be in (0, 1], got {min_gain_ratio!r}")
            self.min_gain_ratio = rho
            self.c, self.K1, self.sliding_poles, self.T = design_surface(self.A, self.B, self.Q)

    # -- the law -------------------------------------------------------------------------
    def surfaces(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per-angle surfaces ``s_i`` (n, n_angles) and total ``s`` (n,).

        ``designed`` has one surface: ``s_i`` is ``s`` as a column.
        """
        e = state_error(self.plant, x)
        if self.variant == DESIGNED:
            s = e @ self.c
            return s[:, None], s
        si = np.stack(
            [
                self.error_sign * (e[:, r] + lam * e[:, a])
                for (a, r), lam in zip(self.pairs, self.lambdas)
            ],
            axis=-1,
        )
        return si, si @ np.asarray(self.weights)

    def law(self) -> Law:
        """The law compiled: the paper's per-angle surfaces, or the designed surface ``c``."""
        from hppo.controllers import laws

        if self.variant == PAPER:
            per_angle = [(a, r, lam, K, w) for (a, r), lam, K, w
                         in zip(self.pairs, self.lambdas, self.gains, self.weights)]  # fmt: skip
            g = [self.eta, self.phi, self.error_sign, len(per_angle)]
            return laws.law_of(laws.SMC_PAPER, g + [v for p in per_angle for v in p], self.plant)
        # c B = 1: the floor of c g(x) is min_gain_ratio itself
        g = [self.eta, self.phi, self.k, self.min_gain_ratio, *self.c]
        return laws.law_of(laws.SMC_DESIGNED, g, self.plant)

    def control(self, x: FloatArray) -> FloatArray:
        """Force [N] or torque [N m] for states ``x`` (n, 4), shape (n,).

        The law above, compiled: :mod:`hppo.controllers.laws`.
        """
        from hppo.controllers.laws import control_rows

        return control_rows(self, x)

    def boundary_layer_gain(self, eta_over_phi: float | None = None) -> FloatArray:
        r"""Row ``G`` (1, 4) of the law linearised at upright inside the boundary layer.

        Where ``|s| < phi``, ``sat(s/phi) = s/phi`` and the law near upright is
        ``u = -G e``; ``A - B G`` is the linear closed loop.

        .. math::

            G_\text{paper} = \sum_i (K_i + \alpha_i \eta/\varphi)\,
                (\lambda_i \mathbf{1}_{e_i} + \mathbf{1}_{\dot e_i}),\qquad
            G_\text{designed} = c A + (k + \eta/\varphi)\, c

        Parameters
        ----------
        eta_over_phi : float, optional
            Ratio ``eta / phi`` [1/s or input/s units]; default this controller's.
        """
        r = self.eta / self.phi if eta_over_phi is None else float(eta_over_phi)
        G = np.zeros((1, self.plant.n_state))
        if self.variant == DESIGNED:
            G[0] = self.c @ self.A + (self.k + r) * self.c
            return G
        for (a, rt), lam, K, w in zip(self.pairs, self.lambdas, self.gains, self.weights):
            G[0, a] += self.error_sign * (K + w * r) * lam
            G[0, rt] += self.error_sign * (K + w * r)
        return G

    def describe(self) -> dict[str, Any]:
        """The variant's gains and surface, and the boundary layer's linear gain, for reports."""
        d: dict[str, Any] = {
            "controller": self.name,
            "variant": self.variant,
            "eta": self.eta,
            "phi": self.phi,
        }
        if self.variant == PAPER:
            d.update(
                lambdas=list(self.lambdas),
                gains=list(self.gains),
                weights=list(self.weights),
                error_sign=self.error_sign,
            )
        else:
            d.update(
                c=self.c.tolist(),
                K1=self.K1[0].tolist(),
                sliding_poles=complex_pairs(self.sliding_poles),
                Q=self.Q.tolist(),
                k=self.k,
                min_gain_ratio=self.min_gain_ratio,
            )
        d["boundary_layer_gain"] = self.boundary_layer_gain()[0].tolist()
        return d
