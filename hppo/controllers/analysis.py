"""The python-control checks behind the balance controllers (``hppo linearize``).

:func:`linearize_report` linearises a plant at upright and returns plain data
(lists, floats, strings, bools; YAML/JSON-serialisable): controllability,
open-loop poles, the LQR design, the designed sliding surface and its reduced
dynamics, discrete-time checks at the control period, and the closed-loop
eigenvalues of the paper's SMC law inside its boundary layer.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hppo.controllers.linear import c2d, controllability_rank, dlqr_design
from hppo.controllers.lqr import LQRController, complex_pairs
from hppo.controllers.sliding_mode import DESIGNED, PAPER, SlidingModeController
from hppo.plants.base import Plant
from hppo.types import FloatArray

#: The ratios ``eta / phi`` swept for the paper's law (the paper's own is 1.5 / 0.1 = 15).
ETA_OVER_PHI: tuple[float, ...] = (0.0, 1.0, 5.0, 15.0, 50.0, 150.0)


def classify(eigs: np.ndarray, *, discrete: bool = False, tol: float = 1e-8) -> str:
    """``"stable"``, ``"marginal"`` or ``"unstable"`` from closed-loop eigenvalues.

    Continuous time compares ``max Re`` with 0, discrete time ``max |z|`` with 1,
    within ``tol`` (relative to the largest eigenvalue magnitude, at least 1).

    >>> classify(np.array([-1.0, 0.0])), classify(np.array([0.5, 0.9]), discrete=True)
    ('marginal', 'stable')
    """
    eigs = np.asarray(eigs)
    scale = max(1.0, float(np.max(np.abs(eigs)))) * tol
    m = float(np.max(np.abs(eigs)) - 1.0) if discrete else float(np.max(eigs.real))
    if m < -scale:
        return "stable"
    return "marginal" if m <= scale else "unstable"


def _closed_loop(A: FloatArray, B: FloatArray, G: FloatArray, dt: float) -> dict[str, Any]:
    """Continuous and ZOH-discrete closed loop of ``u = -G e``."""
    eig = np.linalg.eigvals(A - B @ G)
    Ad, Bd = c2d(A, B, dt)
    z = np.linalg.eigvals(Ad - Bd @ G)
    cls, dcls = classify(eig), classify(z, discrete=True)
    return {
        "closed_loop_poles": complex_pairs(eig),
        "max_real_part": float(np.max(eig.real)),
        "stability": cls,
        "stable": cls == "stable",
        "discrete": {
            "dt": dt,
            "eigenvalue_magnitudes": sorted(float(v) for v in np.abs(z)),
            "max_magnitude": float(np.max(np.abs(z))),
            "stability": dcls,
            "stable": dcls == "stable",
        },
    }


def _build(cls: Any, plant: Plant[Any], spec: Any, **fixed: Any) -> Any:
    if spec is None:
        return cls(plant, **fixed)
    if isinstance(spec, cls):
        return spec
    if isinstance(spec, Mapping):
        return cls(plant, **fixed, **dict(spec))
    raise TypeError(
        f"expected a {cls.__name__}, a mapping of its settings or None, got {type(spec).__name__}"
    )


def linearize_report(
    plant: Plant[Any],
    lqr: LQRController | Mapping[str, Any] | None = None,
    smc: SlidingModeController | Mapping[str, Any] | None = None,
    paper_smc: SlidingModeController | Mapping[str, Any] | None = None,
    eta_over_phi: Sequence[float] = ETA_OVER_PHI,
) -> dict[str, Any]:
    r"""Linear analysis at upright of a plant and its balance controllers, as plain data.

    With ``A, B = plant.linearize("upright")`` and ``(Ad, Bd)`` its zero-order
    hold at ``plant.dt``, every linear law ``u = -G e`` is checked through

    .. math::

        \operatorname{eig}(A - B G) \subset \{\Re < 0\},\qquad
        |\operatorname{eig}(A_d - B_d G)| < 1

    Parameters
    ----------
    plant : Plant
        Cart–pole or acrobot.
    lqr : LQRController or mapping, optional
        The LQR to check, or its keyword settings (``Q``, ``R``); default settings if None.
    smc : SlidingModeController or mapping, optional
        The ``designed`` sliding-mode controller, or its keyword settings.
    paper_smc : SlidingModeController or mapping, optional
        The ``paper`` sliding-mode controller, or its keyword settings.
    eta_over_phi : sequence of float
        Ratios ``eta / phi`` >= 0 at which the paper's law is linearised inside
        its boundary layer (``sat(s/phi) = s/phi``).

    Returns
    -------
    dict
        Keys ``plant``, ``state_names``, ``A``, ``B``, ``open_loop_poles``,
        ``controllability_rank``, ``controllable``, ``lqr``, ``smc_designed``,
        ``smc_paper`` and ``summary``.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> rep = linearize_report(make_plant("acrobot"))
    >>> rep["controllable"], rep["lqr"]["stable"], rep["smc_paper"]["stable_any"]
    (True, True, False)
    """
    ratios = [float(r) for r in eta_over_phi]
    if not ratios or min(ratios) < 0 or not np.all(np.isfinite(ratios)):
        raise ValueError(f"eta_over_phi must be a non-empty sequence of values >= 0, got {ratios}")
    A, B = plant.linearize("upright")
    dt = plant.dt
    ol = np.linalg.eigvals(A)
    rank = controllability_rank(A, B)

    # -- LQR ----------------------------------------------------------------------------
    lq: LQRController = _build(LQRController, plant, lqr)
    lqr_rep: dict[str, Any] = {"Q": lq.Q.tolist(), "R": float(lq.R[0, 0]), "K": lq.K[0].tolist()}
    lqr_rep.update(_closed_loop(A, B, lq.K, dt))
    lqr_rep["python_control_poles"] = complex_pairs(lq.poles)
    Kd, _, Ed = dlqr_design(A, B, lq.Q, lq.R, dt)
    dcls = classify(Ed, discrete=True)
    lqr_rep["dlqr"] = {
        "K": Kd[0].tolist(),
        "eigenvalue_magnitudes": sorted(float(v) for v in np.abs(Ed)),
        "stability": dcls,
        "stable": dcls == "stable",
    }

    # -- designed SMC --------------------------------------------------------------------
    sd: SlidingModeController = _build(SlidingModeController, plant, smc, variant=DESIGNED)
    if sd.variant != DESIGNED:
        raise ValueError(f"smc must be variant='designed', got {sd.variant!r}")
    scls = classify(sd.sliding_poles)
    smc_rep: dict[str, Any] = {
        "c": sd.c.tolist(),
        "cB": float(sd.c @ B[:, 0]),
        "K1": sd.K1[0].tolist(),
        "T": sd.T.tolist(),
        "sliding_poles": complex_pairs(sd.sliding_poles),
        "sliding_stability": scls,
        "sliding_stable": scls == "stable",
        "surface_includes_cart": bool(plant.name != "cartpole" or abs(sd.c[0]) > 1e-12),
        "k": sd.k,
        "eta": sd.eta,
        "phi": sd.phi,
        "boundary_layer_gain": sd.boundary_layer_gain()[0].tolist(),
    }
    smc_rep.update(_closed_loop(A, B, sd.boundary_layer_gain(), dt))

    # -- the paper's SMC -----------------------------------------------------------------
    sp: SlidingModeController = _build(SlidingModeController, plant, paper_smc, variant=PAPER)
    if sp.variant != PAPER:
        raise ValueError(f"paper_smc must be variant='paper', got {sp.variant!r}")
    sweep = []
    for r in ratios:
        G = sp.boundary_layer_gain(r)
        row = {"eta_over_phi": r, "eta": r * sp.phi, "gain": G[0].tolist()}
        row.update(_closed_loop(A, B, G, dt))
        sweep.append(row)
    own = sp.eta / sp.phi
    at_own = _closed_loop(A, B, sp.boundary_layer_gain(own), dt)
    stabilities = {row["stability"] for row in sweep}
    worst = max(sweep, key=lambda row: row["max_real_part"])
    if stabilities == {"stable"}:
        verdict = "stable for every eta/phi swept"
    elif stabilities == {"unstable"}:
        verdict = (
            f"unstable for every eta/phi swept ({ratios}); at the paper's eta/phi = {own:g} "
            f"max Re(eig) = {at_own['max_real_part']:.3g} 1/s"
        )
    elif "stable" not in stabilities and "unstable" not in stabilities:
        verdict = (
            "marginal for every eta/phi swept: eigenvalues on the imaginary axis "
            "(for the cart–pole a double zero: the cart position is not controlled and drifts)"
        )
    else:
        ok = [row["eta_over_phi"] for row in sweep if row["stable"]]
        verdict = (
            f"stable only for eta/phi in {ok}; worst max Re(eig) = "
            f"{worst['max_real_part']:.3g} 1/s at eta/phi = {worst['eta_over_phi']:g}"
        )
    d_bad = [row["eta_over_phi"] for row in sweep if row["discrete"]["stability"] == "unstable"]
    if d_bad:
        verdict += f"; in discrete time at dt = {dt:g} s unstable for eta/phi in {d_bad}"
    paper_rep: dict[str, Any] = {
        "lambdas": list(sp.lambdas),
        "gains": list(sp.gains),
        "weights": list(sp.weights),
        "error_sign": sp.error_sign,
        "eta": sp.eta,
        "phi": sp.phi,
        "at_paper_gains": {"eta_over_phi": own, **at_own},
        "sweep": sweep,
        "stable_any": any(row["stable"] for row in sweep),
        "stable_all": all(row["stable"] for row in sweep),
        "verdict": verdict,
    }

    return {
        "plant": plant.describe(),
        "state_names": list(plant.state_names),
        "input": f"{plant.input_name} [{plant.input_unit}]",
        "A": A.tolist(),
        "B": B.tolist(),
        "open_loop_poles": complex_pairs(ol),
        "open_loop_stability": classify(ol),
        "controllability_rank": rank,
        "controllable": rank == plant.n_state,
        "lqr": lqr_rep,
        "smc_designed": smc_rep,
        "smc_paper": paper_rep,
        "summary": {
            "controllable": rank == plant.n_state,
            "lqr_stable": lqr_rep["stable"] and lqr_rep["discrete"]["stable"],
            "smc_designed_stable": (
                smc_rep["sliding_stable"] and smc_rep["stable"] and smc_rep["discrete"]["stable"]
            ),
            "smc_paper_stable": at_own["stable"] and at_own["discrete"]["stable"],
            "smc_paper_verdict": verdict,
        },
    }
