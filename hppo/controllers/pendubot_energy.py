"""Energy-shaping swing-up of the pendubot: collocated PFL of the shoulder and energy pumping.

The law inverts the model as :mod:`hppo.controllers.energy` describes; its defaults per
preset are in :data:`PENDUBOT_PRESET_DEFAULTS`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

from hppo.controllers.base import Controller
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import positive

if TYPE_CHECKING:  # the compiled laws (numba): imported by the methods that run them
    from hppo.controllers.laws import Law

#: :class:`PendubotEnergySwingUp`'s defaults where its preset has none of its own: RealAIGym's
#: gains of ``EnergyShapingPFLAndLQRController`` for their pendubot (``double_pendulum``,
#: ``data/benchmarks/design_C.0/model_3.1/pendubot/pfl_collocated/parameters.yml``:
#: ``pfl_par1..3``), a starting point
PENDUBOT_DEFAULTS: dict[str, float] = {"kp": 8.07, "kd": 4.92, "energy_gain": 3.53}

#: Per-preset replacements of :data:`PENDUBOT_DEFAULTS`, for every gain the caller leaves
#: ``None``.  ``realaigym``: chosen on validation seeds only, with the designed SMC and the
#: level-set switch at c = 3, latched (:data:`hppo.controllers.switching.SWINGUP_LEVELSET`):
#: a random search of 150 (kp, kd, k_e, c, release_c) around RealAIGym's gains (each scored
#: on ``hppo evaluate``'s swing-up, 20 episodes from seed 100, Kalman filter: RealAIGym's own
#: gains 17/20) found (3.87, 4.17, 3.58) at c = 3 at 20/20; 60 local draws around it (60
#: episodes from seed 100) found none better.  Rounded to (3.9, 4.2, 3.6): 99 of 100
#: episodes from seed 100 (swing-up in 1.6 s on average) and ``hppo robustness
#: plant=pendubot controller=energy seed=5000`` overall 0.565 (unrounded: 100/100, 0.530;
#: c = 2: 97/100; c = 4: 0.3 of 60).
PENDUBOT_PRESET_DEFAULTS: dict[str, dict[str, float]] = {
    "realaigym": {"kp": 3.9, "kd": 4.2, "energy_gain": 3.6},
}


class PendubotEnergySwingUp(Controller):
    r"""Energy swing-up of the pendubot through collocated partial feedback linearisation.

    Inner loop: the model's shoulder acceleration is affine in the torque,
    :math:`\ddot\theta_1 = f_{0,1}(x) + g_1(x)\tau` (the elbow's equation eliminated;
    :math:`g_1 = (M^{-1})_{11} > 0`), so :math:`\tau = (v_1 - f_{0,1}) / g_1` makes
    :math:`\ddot\theta_1 = v_1`.  Outer loop (Spong's energy-based law with the pumping on
    the passive joint's rate, as RealAIGym's ``EnergyShapingPFLController`` writes it for
    the pendubot):

    .. math::

        v_1 = -k_p \operatorname{wrap}(\theta_1 - \pi) - k_d \dot\theta_1
            + k_e (E - E_\mathrm{top})\,\dot\theta_2,

    with :math:`E` the model's total energy and :math:`E_\mathrm{top}` its value upright.
    The shoulder is driven up and held there while the elbow's swing is pumped to the
    upright energy; the balancer catches the pendulum as it passes near upright (the
    level-set switch of :mod:`hppo.controllers.switching`).  At rest hanging,
    :math:`v_1 = -k_p \pi`: no kick is needed.  The torque is clipped to the limit.

    Parameters
    ----------
    plant : Pendubot
        The controller's model; its preset selects the defaults
        (:data:`PENDUBOT_PRESET_DEFAULTS`, else :data:`PENDUBOT_DEFAULTS`).
    kp, kd : float, optional
        Shoulder PD gains [1/s^2], [1/s], > 0.
    energy_gain : float, optional
        :math:`k_e` [1/(J s)], > 0.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> plant = make_plant("pendubot")
    >>> ctrl = PendubotEnergySwingUp(plant)
    >>> float(ctrl.control(plant.hanging[None])[0]) != 0.0
    True
    """

    name: ClassVar[str] = "energy"
    plants: ClassVar[tuple[str, ...]] = ("pendubot",)

    def __init__(
        self,
        plant: Plant[Any],
        *,
        kp: float | None = None,
        kd: float | None = None,
        energy_gain: float | None = None,
    ) -> None:
        super().__init__(plant)
        preset = PENDUBOT_PRESET_DEFAULTS.get(str(plant.preset), {})
        #: where the defaults came from: ``"pendubot/<preset>"`` or ``"generic"``
        self.defaults_from = f"pendubot/{plant.preset}" if preset else "generic"
        cfg: dict[str, Any] = {**PENDUBOT_DEFAULTS, **preset}
        given = {"kp": kp, "kd": kd, "energy_gain": energy_gain}
        cfg.update({k: v for k, v in given.items() if v is not None})
        self.kp = positive("kp", cfg["kp"], "1/s^2")
        self.kd = positive("kd", cfg["kd"], "1/s")
        self.energy_gain = positive("energy_gain", cfg["energy_gain"], "1/(J s)")
        self.top_energy = float(plant.energy(plant.upright[None])[0])

    def law(self) -> Law:
        """The pendubot's swing-up compiled: its gains and the upright energy."""
        from hppo.controllers import laws

        g = [self.kp, self.kd, self.energy_gain, self.top_energy]
        return laws.law_of(laws.ENERGY_PENDUBOT, g, self.plant)

    def control(self, x: FloatArray) -> FloatArray:
        """The shoulder torque of the inner loop for :math:`v_1`, within the limit.

        Compiled: :mod:`hppo.controllers.laws`.
        """
        from hppo.controllers.laws import control_rows

        return control_rows(self, x)

    def describe(self) -> dict[str, Any]:
        """The gains, where their defaults come from and the upright energy, for reports."""
        return {"controller": self.name, "defaults": self.defaults_from, "kp": self.kp,
                "kd": self.kd, "energy_gain": self.energy_gain,
                "top_energy": self.top_energy}  # fmt: skip
