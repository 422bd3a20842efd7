"""How many velocity-noise levels a balancer on the raw measurements can pass, linearised.

The robustness protocol's velocity-noise category (``hppo robustness``, the board's rule)
adds white noise of sigma 0 .. 0.5 rad/s to the measured rates every 0.002 s period and
passes a level when more than 5 of its 10 runs end within the success tolerance of
upright (:data:`hppo.evaluation.protocol.TOLERANCE`: 0.35 rad, 1 rad/s).  A balancer fed
the raw measurements turns that noise into torque, which shakes the links.  On the plant
linearised at upright, a linear law ``u = -G y`` on the measurement ``y = x + v`` leaves
the true state Gaussian with the stationary covariance of
:func:`hppo.estimation.analysis.noise_covariance` (the measurement passed through: the
"filter" ``M = I``), so each level's chance of a success and of a pass follow:
``P(|x_i| < tol_i for all i)`` by sampling, then ``P(more than 5 of 10)``.  The expected
number of the 21 published levels passed is the sum.

Rows (``--plant``, its ``realaigym`` preset):

- the hybrid's balancer (the designed SMC inside its boundary layer,
  ``SlidingModeController.boundary_layer_gain``, with ``--phi``) against LQR's gain (its
  defaults): the levels each passes, expected;
- the best static gain a search finds (Nelder-Mead from LQR designs, ``--starts`` of
  them) whose closed loop is at least as damped as ``--min-decay`` (every pole's real part
  at most minus it) and ``--min-damping``, against the hybrid's balancer.  Without such a
  bound the search ends at gains with next to no rate feedback, whose loop is all but
  undamped and which no model change, friction or delay of the protocol would leave
  stable.

It ignores the input's saturation, the swing-up before the hand-over and everything
nonlinear: it explains the category's ceiling for a memoryless balancer, it does not score
one.  ``--tiny``: 2000 samples, one search start, 50 iterations (it checks that the script
works and measures nothing).

Command (from the checkout root)::

    .venv/bin/python benchmarks/raw_rate_noise.py
    .venv/bin/python benchmarks/raw_rate_noise.py --plant pendubot
    .venv/bin/python benchmarks/raw_rate_noise.py --tiny   # smoke
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, print_table, write_json


def setting(plant_name: str, phi: float) -> dict[str, Any]:
    """The plant (``realaigym``), the hybrid's balancer with ``phi``, LQR and the protocol."""
    from hppo.config import builders
    from hppo.config.compose import compose
    from hppo.config.controllers import build_balancer
    from hppo.controllers.lqr import LQRController
    from hppo.evaluation.protocol import TOLERANCE, Protocol

    ov = [f"plant={plant_name}", "controller=hybrid", f"controller.balancer.phi={phi}"]
    cfg = compose("robustness", ov, by="raw_rate_noise")
    plant = builders.build_plant(cfg.plant)
    smc = build_balancer(plant, dict(cfg.controller.balancer))
    proto = Protocol()
    return {"plant": plant, "smc": smc, "lqr": LQRController(plant),
            "tolerance": np.asarray(TOLERANCE), "repeats": proto.repeats,
            "levels": np.linspace(*proto.velocity_noise, proto.levels)}  # fmt: skip


class Model:
    """The linearised loop of a law on the raw measurements, and its success chances."""

    def __init__(self, s: dict[str, Any], samples: int) -> None:
        from hppo.controllers.linear import c2d

        plant = s["plant"]
        self.A, self.B = plant.linearize("upright")
        self.Ad, self.Bd = c2d(self.A, self.B, plant.dt)
        self.rates = np.array(plant.rate_index)
        self.tol, self.levels, self.repeats = s["tolerance"], s["levels"], s["repeats"]
        self.z = np.random.default_rng(0).standard_normal((samples, self.A.shape[0]))

    def unit_cov(self, G: np.ndarray) -> np.ndarray | None:
        """The true state's stationary covariance at rate noise sigma 1 (None: unstable)."""
        from hppo.estimation.analysis import noise_covariance

        n = self.A.shape[0]
        R = np.zeros((n, n))
        R[self.rates, self.rates] = 1.0
        eye = np.eye(n)
        # the measurement passed through: the estimate is the measurement (M = C = I)
        S = noise_covariance(self.Ad, self.Bd, np.atleast_2d(G), eye, R,
                             (self.Ad, self.Bd, eye, eye))  # fmt: skip
        return None if not np.all(np.isfinite(S)) else S[:n, :n]

    def passed(self, G: np.ndarray) -> float:
        """The expected number of levels passed (more than half of the repeats succeed)."""
        S = self.unit_cov(G)
        if S is None:
            return 0.0
        from scipy.stats import binom

        from hppo.evaluation.realai import LEVEL_PASS

        L = np.linalg.cholesky(S + 1e-18 * np.eye(S.shape[0]))
        # a run succeeds while sigma < the smallest tol_i / |z_i| of its sample
        reach = np.min(self.tol / np.maximum(np.abs(self.z @ L.T), 1e-300), axis=1)
        p = np.mean(reach[None, :] > self.levels[:, None], axis=1)  # per level
        # a level passes when more than LEVEL_PASS of its repeats succeed
        most_failed = math.floor(LEVEL_PASS * self.repeats)
        return float(np.sum(binom.sf(most_failed, self.repeats, p)))

    def damped(self, G: np.ndarray, decay: float, damping: float) -> bool:
        ev = np.linalg.eigvals(self.A - self.B @ np.atleast_2d(G))
        return bool(np.all(ev.real <= -decay) and np.all(-ev.real >= damping * np.abs(ev)))


def search(m: Model, starts: list[np.ndarray], decay: float, damping: float,
           iterations: int) -> tuple[float, np.ndarray]:  # fmt: skip
    """The gain with the most levels passed among the damped ones (Nelder-Mead)."""
    from scipy.optimize import minimize

    def cost(g: np.ndarray) -> float:
        return -m.passed(g) if m.damped(g, decay, damping) else 0.0

    best = (-1.0, starts[0])
    for g0 in (g for g in starts if m.damped(g, decay, damping)):
        res = minimize(cost, g0, method="Nelder-Mead",
                       options={"maxiter": iterations, "xatol": 1e-3, "fatol": 1e-3})  # fmt: skip
        for g in (g0, res.x):
            if m.damped(g, decay, damping) and m.passed(g) > best[0]:
                best = (m.passed(g), g)
    return best


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--plant", default="acrobot", choices=["acrobot", "pendubot"])
    ap.add_argument("--phi", type=float, default=3.0,
                    help="the SMC's boundary layer (the raw hybrid's, 3)")  # fmt: skip
    ap.add_argument("--samples", type=int, default=20000, help="samples of the final state")
    ap.add_argument("--starts", type=int, default=6, help="search starts (LQR designs)")
    ap.add_argument("--iterations", type=int, default=1500, help="Nelder-Mead iterations")
    ap.add_argument("--min-decay", type=float, default=1.0, help="[1/s] every pole's -Re")
    ap.add_argument("--min-damping", type=float, default=0.2, help="every pole's damping")
    ap.add_argument("--tiny", action="store_true", help="smoke size: measures nothing")
    add_out_option(ap)
    args = ap.parse_args(argv)
    if args.tiny:
        args.samples, args.starts, args.iterations = 2000, 1, 50
    from hppo.controllers.linear import lqr_design

    s = setting(args.plant, args.phi)
    m = Model(s, args.samples)
    G_smc = np.asarray(s["smc"].boundary_layer_gain(), dtype=np.float64)[0]
    G_lqr = np.asarray(s["lqr"].K, dtype=np.float64)[0]
    n_smc, n_lqr = m.passed(G_smc), m.passed(G_lqr)
    # starts: LQR designs from cheap to expensive input, the SMC's gain itself
    starts = [G_smc] + [lqr_design(m.A, m.B, np.eye(4), np.array([[r]]))[0][0]
                        for r in np.logspace(-1, 3, max(args.starts - 1, 0))]  # fmt: skip
    n_best, G_best = search(m, starts[: args.starts], args.min_decay, args.min_damping,
                            args.iterations)  # fmt: skip
    n = len(s["levels"])
    print(f"{args.plant}: of {n} velocity-noise levels, expected to pass: the hybrid's SMC "
          f"(phi {args.phi:g}) {n_smc:.1f}, LQR {n_lqr:.1f}, the best damped static gain "
          f"found {n_best:.1f} (G = {np.round(G_best, 2).tolist()}, poles "
          f"{np.round(np.linalg.eigvals(m.A - m.B @ G_best[None]), 2).tolist()})",
          flush=True)  # fmt: skip
    rows = [
        Row(f"{args.plant} levels passed of {n}: hybrid's SMC vs LQR", n_smc, n_lqr,
            unit="levels"),
        Row(f"{args.plant} levels passed of {n}: best damped static gain vs hybrid's SMC",
            n_best, n_smc, unit="levels",
            note=f"poles' real parts <= -{args.min_decay:g} 1/s, damping >= "
            f"{args.min_damping:g}; {args.starts} starts, {args.iterations} iterations"),
    ]  # fmt: skip
    info = machine()
    print_table("velocity noise on the raw measurements, linearised", rows, info)
    raw = {"smc_gain": G_smc.tolist(), "lqr_gain": G_lqr.tolist(), "best_gain": G_best.tolist(),
           "levels": s["levels"].tolist()}  # fmt: skip
    write_json("raw_rate_noise", args, rows, info, raw)
    return 0


if __name__ == "__main__":
    sys.exit(main())
