r"""Is the hand-over region one the balancer holds?  A sampled check for ``hppo linearize``.

The level-set switch hands a state to the balancer once
:math:`e^\top P e < c`.  Its boundary :math:`e^\top P e = c` holds the worst
states the balancer is ever given, so :func:`boundary_hold_rates` samples it
(uniform random directions scaled onto the level) and runs the balancer from
each sample: nominally with exact states, and under the parameter mismatch
and sensor noise of the tables with the estimator, the chain every command
uses.  A sample counts as held when the task's hold bar (every angle error
below ``success_angle``) is met over the last ``hold`` seconds of ``duration``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hppo.controllers.base import Controller
from hppo.controllers.switching import LevelSetSwitch
from hppo.disturbances import make_disturbance
from hppo.envs.tasks import TaskSpec
from hppo.estimation import Estimator, make_estimator
from hppo.evaluation.simulate import simulate
from hppo.plants.base import Plant
from hppo.types import FloatArray

#: the conditions checked: (label, disturbance parts, estimator)
CONDITIONS: tuple[tuple[str, dict[str, Any], str], ...] = (
    ("nominal, exact states", {}, "none"),
    ("param_mismatch + sensor_noise, raw measurements",
     {"param_mismatch": {}, "sensor_noise": {}}, "none"),
    ("param_mismatch + sensor_noise, estimator", {"param_mismatch": {}, "sensor_noise": {}}, ""),
)  # fmt: skip


def boundary_states(plant: Plant[Any], rule: LevelSetSwitch, n: int, seed: int) -> FloatArray:
    """``n`` states on the level set's boundary ``e'Pe = c``, shape (n, 4)."""
    d = np.random.default_rng(seed).standard_normal((n, plant.n_state))
    scale = np.sqrt(rule.c / np.einsum("ni,ij,nj->n", d, rule.P, d))
    return plant.upright + d * scale[:, None]  # type: ignore[no-any-return]


#: how long each boundary sample runs, and the window at its end it must be held over [s]
DURATION, HOLD = 10.0, 4.0


def hold_task(duration: float = DURATION, hold: float = HOLD) -> TaskSpec:
    """The task every boundary sample runs: ``duration`` s, held over the last ``hold`` s."""
    return TaskSpec(name="swingup_balance", duration=duration, hold_window=hold)


def boundary_hold_rates(
    plant: Plant[Any], balancer: Controller, rule: LevelSetSwitch, estimator: Estimator,
    *, n: int = 200, seed: int = 0, duration: float = DURATION, hold: float = HOLD,
) -> dict[str, Any]:  # fmt: skip
    """Fraction of ``n`` boundary states held under each of :data:`CONDITIONS`."""
    x0 = boundary_states(plant, rule, n, seed)
    spec = hold_task(duration, hold)
    held = {}
    for label, parts, est in CONDITIONS:
        dist = make_disturbance("combined", parts=parts) if parts else make_disturbance("none")
        e = make_estimator(est) if est else estimator
        r = simulate(plant, spec, dist, balancer, episodes=n, seed=seed, record=0,
                     start_states=x0, estimator=e)  # fmt: skip
        held[label if est else f"{label} ({e.name})"] = float(np.mean(r.success))
    errors = np.degrees(np.abs(plant.angle_errors(x0)))
    return {"c": rule.c, "samples": n, "duration_s": duration, "hold_s": hold,
            "largest_angle_error_deg": float(errors.max()), "held": held}  # fmt: skip
