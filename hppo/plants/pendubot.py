r"""Pendubot: the acrobot's two links with the torque at the shoulder and a passive elbow.

The same double pendulum as :mod:`hppo.plants.acrobot` (state ``(theta1, theta2,
theta1_dot, theta2_dot)``, ``theta1 = 0`` hanging, upright ``(pi, 0)``, parameters
:class:`~hppo.plants.acrobot.AcrobotParams`, equations
:func:`hppo.plants.equations.acrobot`), with the input moved to joint 1:

.. math::

    M(\theta)\ddot\theta + C(\theta, \dot\theta)\dot\theta + G(\theta)
        = (\tau + w_1 - F_1(\dot\theta_1),\; w_2 - F_2(\dot\theta_2)).

The compiled step (:mod:`hppo.plants.kernels`) calls the acrobot's equations with no
elbow torque and the input added to the shoulder's external force, so the two plants
share one source of their physics.  This is RealAIGym's pendubot (``double_pendulum``,
``leaderboard/pendubot/robustness_v2/sim_parameters.py``): design C.1 / model 1.0, the
acrobot's ``realaigym`` parameters, torque limits (6, 0) N m, no motor inertia,
damping or Coulomb friction, 10 s from hanging.
"""

from __future__ import annotations

from typing import Any, ClassVar

from hppo.plants import records
from hppo.plants.acrobot import PRESETS as ACROBOT_PRESETS
from hppo.plants.acrobot import Acrobot

#: ``realaigym`` (the default): RealAIGym's pendubot, the acrobot's ``realaigym`` preset
#: with the 6 N m on the shoulder; ``paper``: the acrobot ``paper`` preset's parameters,
#: period and 10 N m limit, the actuator moved
PRESETS: dict[str, dict[str, Any]] = {
    "realaigym": dict(ACROBOT_PRESETS["realaigym"]),
    "paper": dict(ACROBOT_PRESETS["paper"]),
}


class Pendubot(Acrobot):
    """Pendubot plant: :class:`~hppo.plants.acrobot.Acrobot` with the torque on the shoulder.

    Examples
    --------
    >>> plant = Pendubot.from_preset()
    >>> plant.preset, plant.input_limit
    ('realaigym', 6.0)
    >>> A, B = plant.linearize("upright")
    >>> bool(B[2, 0] > 0)
    True
    """

    kernel: ClassVar[int] = records.PENDUBOT
    name: ClassVar[str] = "pendubot"
    presets: ClassVar[dict[str, dict[str, Any]]] = PRESETS
    default_preset: ClassVar[str] = "realaigym"
    input_joint: ClassVar[int] = 0
