"""Spong's energy-shaping swing-up of the acrobot, with its per-preset gains.

Partial feedback linearisation of the second joint and energy pumping.
The law inverts the model as :mod:`hppo.controllers.energy` describes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller
from hppo.controllers.energy import affine_split
from hppo.plants.base import Plant
from hppo.types import FloatArray
from hppo.validation import positive

if TYPE_CHECKING:  # the compiled laws (numba): imported by the methods that run them
    from hppo.controllers.laws import Law

#: :class:`AcrobotEnergySwingUp`'s defaults (tuned on the ``paper`` preset); a preset listed
#: in :data:`ACROBOT_PRESET_DEFAULTS` replaces some of them.
ACROBOT_DEFAULTS: dict[str, Any] = {
    "kp": 50.0,
    "kd": 10.0,
    "alpha": 2.0,
    "energy_gain": 5.0,
    "variant": "hybrid",
    "kick": 1.0,
    "rate_scale": 1.0,
    "xk_kp": 10.0,
    "xk_kv": 0.7,
    "xk_kd_margin": 1.12,
    "pump_fraction": 0.6,
    "excess_fraction": 0.2,
}

#: Per-(plant, preset) replacements of :data:`ACROBOT_DEFAULTS`, used for every gain the
#: caller leaves ``None``; presets not listed get the generic defaults unchanged.
#: ``realaigym``: chosen on the robustness protocol's validation split (never the test) by
#: ``benchmarks/realaigym_choices.py --controller energy --gains 32 --search-seed 1 --levels
#: 3,inf 2.5,inf 3.5,inf 4,inf 4.5,inf 5,inf 4,8 4,16``: the best of 32 random sets within
#: x/ 1.3 of the earlier values (kp 190, kd 22, alpha 0.9, energy_gain 15, xk_kp 2, xk_kv
#: 0.2, xk_kd_margin 1.95, pump_fraction 0.6, tuned on the test protocol), validation
#: overall 0.590 against their 0.577 (performance 0.133 against 0.203) at c = 3, then 0.597
#: at the level c = 5 chosen with them (:data:`hppo.controllers.switching.SWINGUP_LEVELSET`);
#: 2026-12-24.  The gain is within what a draw of the split moves (one perturbation run is
#: 0.02/6).
ACROBOT_PRESET_DEFAULTS: dict[tuple[str, str], dict[str, Any]] = {
    ("acrobot", "realaigym"): {
        "kp": 242.1,
        "kd": 24.75,
        "alpha": 0.9197,
        "energy_gain": 13.34,
        "xk_kp": 1.674,
        "xk_kv": 0.2559,
        "xk_kd_margin": 1.958,
        "pump_fraction": 0.5424,
    },
}


class AcrobotEnergySwingUp(Controller):
    r"""Energy swing-up of the acrobot through collocated partial feedback linearisation.

    Inner loop: with :math:`M(\theta)\ddot\theta + b(\theta, \dot\theta) = (0, \tau)`
    (``b`` gathers Coriolis, gravity and friction, taken from ``plant.dynamics``
    at :math:`\tau = 0` as :math:`b = -M\ddot\theta|_{\tau=0}`), eliminating
    :math:`\ddot\theta_1` gives the torque that makes :math:`\ddot\theta_2 = v_2`,

    .. math::

        \tau = \Big(M_{22} - \frac{M_{21} M_{12}}{M_{11}}\Big) v_2
            + b_2 - \frac{M_{21}}{M_{11}} b_1
            = \frac{v_2 - f_{0,2}(x)}{g_2(x)},

    with :math:`\ddot\theta_2 = f_{0,2}(x) + g_2(x)\tau` the model's elbow
    acceleration (:math:`g_2 = (M^{-1})_{22} > 0`).  Every outer loop below is
    written as a desired elbow acceleration :math:`v_2` (:meth:`outer_loop`).

    ``variant="atan"`` (Spong 1995, the pumping scaled by the energy deficit so
    that it stops at the upright energy :math:`E_\mathrm{top}` instead of
    overshooting):

    .. math::

        \theta_2^d = \alpha \frac{2}{\pi}\arctan(\dot\theta_1 / r)\,
            \operatorname{sat}_1\!\Big(k_e\frac{E_\mathrm{top} - E}{E_s}\Big),\qquad
        v_2 = k_p(\theta_2^d - \theta_2) - k_d\dot\theta_2,

    with :math:`E_s = (E_\mathrm{top} - E_\mathrm{bottom})/2` and ``r =
    rate_scale``; ``energy_gain=inf`` recovers Spong's plain
    :math:`\theta_2^d = \alpha\frac{2}{\pi}\arctan\dot\theta_1`.  It regulates
    the energy well once the swing is large, but near the bottom its pumping
    is weak: on the ``paper`` preset (large link inertias) the elbow motion
    in phase with :math:`\dot\theta_1` feeds the shoulder only through
    :math:`M_{12}\omega^2 - m_2 l_{c2} g`, a small difference, and from exact
    rest at hanging it has not left the bottom after 20 s.

    ``variant="xin_kaneda"`` (Xin & Kaneda 2007): the Lyapunov function
    :math:`V = \tfrac12 \tilde E^2 + \tfrac12 k_D\dot\theta_2^2 + \tfrac12 k_P\theta_2^2`,
    :math:`\tilde E = E - E_\mathrm{top}`, with :math:`\dot E = \tau\dot\theta_2`
    (no friction) has :math:`\dot V = -k_V\dot\theta_2^2` for

    .. math::

        \tau = -\frac{k_V\dot\theta_2 + k_P\theta_2 + k_D f_{0,2}}{\tilde E + k_D g_2},
        \qquad\text{i.e.}\qquad
        v_2 = \frac{f_{0,2}\tilde E - g_2 (k_V\dot\theta_2 + k_P\theta_2)}{\tilde E + k_D g_2},

    well defined when :math:`k_D > (E_\mathrm{top} - E_\mathrm{bottom}) / \min_{\theta_2} g_2`
    (checked).  It makes the hanging equilibrium unstable and pumps fast, but
    under the torque limit it saturates and overshoots the upright energy.

    ``variant="hybrid"`` (default): Xin–Kaneda while the energy is below
    :math:`E_\mathrm{bottom} + f_p (E_\mathrm{top} - E_\mathrm{bottom})`
    (fast pumping out of the bottom) or above
    :math:`E_\mathrm{top} + f_x (E_\mathrm{top} - E_\mathrm{bottom})` (it also
    removes energy, where ``atan`` cannot: a spinning shoulder keeps
    :math:`\arctan\dot\theta_1` of one sign), ``atan`` in between (slow, clean
    regulation towards :math:`E_\mathrm{top}` with :math:`\theta_2 \to 0`, so
    the acrobot arrives near upright as one stiff body).  The selection is
    memoryless state feedback.

    ``variant="energy"`` is Spong's energy-based law
    :math:`v_2 = -k_p\theta_2 - k_d\dot\theta_2 + k_e (E - E_\mathrm{top})
    \operatorname{sat}_1(\dot\theta_1)` (``k_e`` then in rad/(s^2 J)); on the
    ``paper`` preset we measured it to pump far less reliably than the others.

    A start exactly at rest below :math:`E_\mathrm{top}` gets a ``kick`` torque
    (every law above is zero there).  Energies are the controller model's own
    (friction ignored by the laws, compensated by the inner loop).

    **Defaults per preset.**  Every argument left ``None`` takes its value from
    :data:`ACROBOT_PRESET_DEFAULTS` for the model's ``(plant, preset)`` if that
    preset is listed there, else from :data:`ACROBOT_DEFAULTS` (tuned on
    ``paper``; ``gymnasium`` and ``spong1994`` use them too, unchanged);
    :meth:`describe` names the source as ``defaults``.  Listed today:
    ``realaigym`` (RealAIGym design C.1, 6 N m, light links: its span
    :math:`E_\mathrm{top} - E_\mathrm{bottom}` is 7.6 J against 19.6 J on
    ``paper``), with the same ``hybrid`` law and different gains: a gentler
    Xin–Kaneda pump (:math:`k_P \approx 1.7`, :math:`k_V \approx 0.26`, :math:`k_D` at
    1.96 times its bound; with the earlier :math:`k_P = 2, k_V = 0.2` the closed loop
    linearised at hanging has a real unstable mode of 2.9 1/s, where the generic
    :math:`k_P = 10, k_V = 0.7` leave an oscillation growing at only 0.05 1/s and the
    acrobot does not leave the bottom in 10 s after the kick) and a stiff, small ``atan``
    regulation (:math:`k_p \approx 240`, :math:`k_d \approx 25`, :math:`\alpha \approx
    0.92`, :math:`k_e \approx 13`), handing over at 54 % of the span.  The earlier values
    came from a random search over the gains and the switch level on a small batch,
    then on the robustness protocol's test split; today's were chosen on its validation
    split (:data:`ACROBOT_PRESET_DEFAULTS`' comment), with the level-set level 5 of
    :data:`hppo.controllers.switching.SWINGUP_LEVELSET` and the designed SMC.

    Parameters
    ----------
    plant : Acrobot
        The controller's model; its preset selects the defaults (above).  Every
        other argument is optional: ``None`` takes that default.
    kp, kd : float
        ``atan``/``energy`` outer-loop PD gains [1/s^2], [1/s], > 0.
    alpha : float
        ``atan`` pumping amplitude [rad], > 0.
    energy_gain : float
        :math:`k_e`, > 0 (dimensionless for ``"atan"``; ``inf`` allowed there).
    variant : {"hybrid", "xin_kaneda", "atan", "energy"}
    kick : float
        Torque [N m] applied to rows exactly at rest below the upright energy, >= 0.
    rate_scale : float
        ``atan``: :math:`r` [rad/s], > 0.
    xk_kd : float, optional
        :math:`k_D` [J^2 s^2]; default ``xk_kd_margin`` times the bound above.
    xk_kp, xk_kv : float
        :math:`k_P` [J^2], :math:`k_V` [J^2 s], > 0.
    xk_kd_margin : float
        Default :math:`k_D` relative to its lower bound, > 1.
    pump_fraction : float
        :math:`f_p` in [0, 1]: Xin–Kaneda below this fraction of the way from
        the bottom to the top energy (``hybrid``).
    excess_fraction : float
        :math:`f_x` >= 0: Xin–Kaneda above the top energy plus this fraction of
        the energy span (``hybrid``).

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> plant = make_plant("acrobot", "paper")
    >>> ctrl = AcrobotEnergySwingUp(plant)
    >>> float(ctrl.control(plant.hanging[None])[0]) == ctrl.kick
    True
    """

    name: ClassVar[str] = "energy"
    plants: ClassVar[tuple[str, ...]] = ("acrobot",)
    VARIANTS: ClassVar[tuple[str, ...]] = ("hybrid", "xin_kaneda", "atan", "energy")

    def __init__(
        self,
        plant: Plant[Any],
        *,
        kp: float | None = None,
        kd: float | None = None,
        alpha: float | None = None,
        energy_gain: float | None = None,
        variant: str | None = None,
        kick: float | None = None,
        rate_scale: float | None = None,
        xk_kd: float | None = None,
        xk_kp: float | None = None,
        xk_kv: float | None = None,
        xk_kd_margin: float | None = None,
        pump_fraction: float | None = None,
        excess_fraction: float | None = None,
    ) -> None:
        super().__init__(plant)
        given = {"kp": kp, "kd": kd, "alpha": alpha, "energy_gain": energy_gain,
                 "variant": variant, "kick": kick, "rate_scale": rate_scale, "xk_kp": xk_kp,
                 "xk_kv": xk_kv, "xk_kd_margin": xk_kd_margin, "pump_fraction": pump_fraction,
                 "excess_fraction": excess_fraction}  # fmt: skip
        self.defaults_key = (str(plant.name), str(plant.preset))
        preset = ACROBOT_PRESET_DEFAULTS.get(self.defaults_key, {})
        #: where the defaults came from: ``"acrobot/<preset>"`` or ``"generic"``
        self.defaults_from = "/".join(self.defaults_key) if preset else "generic"
        cfg: dict[str, Any] = {**ACROBOT_DEFAULTS, **preset}
        cfg.update({k: v for k, v in given.items() if v is not None})
        variant = str(cfg["variant"])
        if variant not in self.VARIANTS:
            raise ValueError(f"variant must be one of {self.VARIANTS}, got {variant!r}")
        self.variant = variant
        self.kp = positive("kp", cfg["kp"], "1/s^2")
        self.kd = positive("kd", cfg["kd"], "1/s")
        self.alpha = positive("alpha", cfg["alpha"], "rad")
        ke = float(cfg["energy_gain"])
        if not (ke > 0) or (variant == "energy" and not np.isfinite(ke)):
            raise ValueError(
                f"energy_gain must be > 0 (and finite for variant 'energy'), "
                f"got {cfg['energy_gain']!r}"
            )
        self.energy_gain = ke
        self.kick = positive("kick", cfg["kick"], "N m", allow_zero=True)
        self.rate_scale = positive("rate_scale", cfg["rate_scale"], "rad/s")
        up = plant.upright[None]
        self.top_energy = float(plant.energy(up)[0])
        self.bottom_energy = float(plant.energy(plant.hanging[None])[0])
        span = self.top_energy - self.bottom_energy
        # k_D bound: E - E_top >= E_bottom - E_top, and g2 = (M^-1)_22 is smallest over theta2
        th2 = np.linspace(-np.pi, np.pi, 721)
        grid = np.column_stack([np.zeros_like(th2), th2, np.zeros_like(th2), np.zeros_like(th2)])
        self.xk_kd_min = float(span / np.min(self._elbow_split(grid)[1]))
        margin = float(cfg["xk_kd_margin"])
        if not (np.isfinite(margin) and margin > 1):
            raise ValueError(f"xk_kd_margin must be finite and > 1, got {cfg['xk_kd_margin']!r}")
        self.xk_kd = margin * self.xk_kd_min if xk_kd is None else float(xk_kd)
        if not (np.isfinite(self.xk_kd) and self.xk_kd > self.xk_kd_min):
            raise ValueError(
                f"xk_kd must be > {self.xk_kd_min:.4g} J^2 s^2 (E_top - E_bottom over min g2) "
                f"so the Xin-Kaneda denominator stays positive, got {xk_kd!r}"
            )
        self.xk_kp = positive("xk_kp", cfg["xk_kp"], "J^2")
        self.xk_kv = positive("xk_kv", cfg["xk_kv"], "J^2 s")
        pf = float(cfg["pump_fraction"])
        if not (0.0 <= pf <= 1.0):
            raise ValueError(f"pump_fraction must be in [0, 1], got {cfg['pump_fraction']!r}")
        self.pump_fraction = pf
        self.excess_fraction = positive("excess_fraction", cfg["excess_fraction"], "1",
                                        allow_zero=True)  # fmt: skip
        self.pump_energy = self.bottom_energy + pf * span
        self.excess_energy = self.top_energy + self.excess_fraction * span

    def _elbow_split(self, x: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Elbow acceleration at zero torque ``f0_2`` and per unit torque ``g2``, shape (n,)."""
        _, f0, g = affine_split(self.plant, x, 3)
        return f0, g

    def law(self) -> Law:
        """The acrobot's swing-up compiled: the variant's index, its gains and energy levels."""
        from hppo.controllers import laws

        g = [laws.ACROBOT_VARIANTS.index(self.variant), self.kp, self.kd, self.alpha,
             self.energy_gain, self.kick, self.rate_scale, self.xk_kd, self.xk_kp, self.xk_kv,
             self.pump_energy, self.excess_energy, self.top_energy,
             self.bottom_energy]  # fmt: skip
        return laws.law_of(laws.ENERGY_ACROBOT, g, self.plant)

    def outer_loop(self, x: FloatArray) -> FloatArray:
        """Desired elbow acceleration :math:`v_2` [rad/s^2], shape (n,)."""
        from hppo.controllers import laws

        law = self.law()
        return laws.acrobot_outer_rows(law.gains, law.params, laws.states(x))  # type: ignore[no-any-return]

    def control(self, x: FloatArray) -> FloatArray:
        """The elbow torque of the inner loop for :meth:`outer_loop`'s ``v2`` (or the kick).

        Within the limit (compiled: :mod:`hppo.controllers.laws`).
        """
        from hppo.controllers.laws import control_rows

        return control_rows(self, x)

    def describe(self) -> dict[str, Any]:
        """The variant, where its defaults come from and the gains it uses, for reports."""
        d: dict[str, Any] = {
            "controller": self.name,
            "variant": self.variant,
            "defaults": self.defaults_from,
            "kick": self.kick,
            "top_energy": self.top_energy,
        }
        if self.variant in ("atan", "energy", "hybrid"):
            d.update(kp=self.kp, kd=self.kd, energy_gain=self.energy_gain)
        if self.variant in ("atan", "hybrid"):
            d.update(alpha=self.alpha, rate_scale=self.rate_scale)
        if self.variant in ("xin_kaneda", "hybrid"):
            d.update(xk_kd=self.xk_kd, xk_kp=self.xk_kp, xk_kv=self.xk_kv)
        if self.variant == "hybrid":
            d.update(pump_fraction=self.pump_fraction, excess_fraction=self.excess_fraction)
        return d
