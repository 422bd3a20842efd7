r"""Switching between a swing-up controller and a balancer, shared by the bench and the hybrid.

A *rule* maps the batched states and the current mode to the new mode:
``rule.update(x, balancing) -> balancing`` with ``x`` of shape (n, 4) and
``balancing`` a bool array of shape (n,).  Rules are stateless; the mode is
kept by :class:`~hppo.controllers.switched.ModeTracker`, one entry per batch row, for both the
evaluation-time :class:`~hppo.controllers.switched.SwitchedController` and the training env
:class:`hppo.rl.hybrid_env.HybridVecEnv`.

- :class:`VerticalitySwitch`: the paper's rule (verticality > 0.9, latched),
  optionally with hysteresis (fall back to swing-up below ``release``).
- :class:`LevelSetSwitch`: switch inside the LQR Lyapunov level set
  :math:`e^\top P e < c`, optionally falling back above ``release_c``.

Either rule may also hand over smoothly (``handover``, a time constant in s): at a
switch to the balancer the input does not jump to the balancer's; the difference
between the input applied and the balancer's first is carried and shrinks by
``exp(-dt / handover)`` each control period (a bumpless transfer), so the balancer's
own input takes over within a few ``handover``.  0 (the default) switches at once.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from hppo.controllers.linear import lqr_design
from hppo.controllers.lqr import DEFAULT_WEIGHTS as LQR_WEIGHTS
from hppo.plants.base import Plant
from hppo.types import FloatArray

if TYPE_CHECKING:  # the compiled rules (numba): imported by the methods that run them
    from hppo.controllers.rules import Rule

SWITCH_KINDS: tuple[str, ...] = ("verticality", "hysteresis", "levelset")
#: the paper's switch bar: its balancer takes over once the verticality exceeds this (also
#: the verticality of a hold in :mod:`hppo.evaluation.metrics` and of the paper's convergence
#: rule in :mod:`hppo.evaluation.convergence`)
PAPER_VERTICALITY = 0.9


class SwitchRule(Protocol):
    """What :class:`~hppo.controllers.switched.SwitchedController` needs from a rule."""

    def update(self, x: FloatArray, balancing: np.ndarray) -> np.ndarray:
        """New mode (True = balance) for states ``x`` (n, 4) and current modes (n,)."""


def handover_carry(plant: Plant[Any], handover: float) -> tuple[float, float]:
    """``handover`` [s] checked, and the factor it carries by per control period.

    The factor is ``exp(-dt / handover)`` with the plant's control period ``dt``, 0 for
    ``handover`` 0 (:attr:`hppo.controllers.rules.Rule.carry`).
    """
    h = float(handover)
    if not (np.isfinite(h) and h >= 0):
        raise ValueError(f"handover must be a time constant >= 0 s (0: the balancer's input at "
                         f"once), got {handover}")  # fmt: skip
    return h, (float(np.exp(-plant.dt / h)) if h > 0 else 0.0)


class VerticalitySwitch:
    r"""Switch to the balancer when the verticality exceeds ``threshold``.

    .. math::

        \text{balance}_{k+1} = \begin{cases}
            v(x) > v_\mathrm{on} & \text{if swinging up}\\
            \lnot\,\text{latched} \Rightarrow v(x) \ge v_\mathrm{release} & \text{if balancing}
        \end{cases}

    Parameters
    ----------
    plant : Plant
        Supplies ``verticality`` (1 upright, -1 hanging).
    threshold : float
        :math:`v_\mathrm{on}` in (-1, 1]; the paper uses 0.9 (:data:`PAPER_VERTICALITY`).
    release : float, optional
        Fall back to swing-up when the verticality drops below this, in
        [-1, threshold]; hysteresis when it is below ``threshold``.
    latch : bool, optional
        Never switch back.  Defaults to ``release is None``; ``latch=True``
        together with ``release`` is contradictory and rejected.
    handover : float, optional
        Time constant [s] of the hand-over (module docstring); 0: at once.
    """

    def __init__(
        self,
        plant: Plant[Any],
        threshold: float = PAPER_VERTICALITY,
        release: float | None = None,
        latch: bool | None = None,
        handover: float = 0.0,
    ) -> None:
        threshold = float(threshold)
        if not (-1.0 < threshold <= 1.0):
            raise ValueError(f"threshold must be in (-1, 1] (verticality), got {threshold}")
        if release is not None:
            release = float(release)
            if not (-1.0 <= release <= threshold):
                raise ValueError(
                    f"release must be in [-1, threshold={threshold}] (verticality), got {release}"
                )
        if latch is None:
            latch = release is None
        if latch and release is not None:
            raise ValueError("latch=True never switches back; give either latch=True or release")
        if not latch and release is None:
            release = threshold
        self.plant = plant
        self.threshold = threshold
        self.release = release
        self.latch = bool(latch)
        self.handover, self.carry = handover_carry(plant, handover)

    def rule(self) -> Rule:
        """The rule as compiled code reads it (:mod:`hppo.controllers.rules`)."""
        from hppo.controllers import rules

        release = np.nan if self.release is None else self.release
        return rules.Rule(rules.VERTICALITY, np.array([self.threshold, release, float(self.latch)]),
                          self.plant.kernel, self.carry)  # fmt: skip

    def update(self, x: FloatArray, balancing: np.ndarray) -> np.ndarray:
        """New mode (True = balance) for states ``x`` (n, 4) and current modes (n,)."""
        from hppo.controllers.rules import rule_batch

        return rule_batch(self.rule(), x, balancing)

    def describe(self) -> dict[str, Any]:
        """The rule's kind, ``threshold``, ``release``, ``latch`` and ``handover``, for reports."""
        return {"kind": "verticality", "threshold": self.threshold, "release": self.release,
                "latch": self.latch, "handover": self.handover}  # fmt: skip


class LevelSetSwitch:
    r"""Switch to the balancer inside an LQR Lyapunov level set.

    .. math::

        V(x) = e^\top P e,\quad e = x \ominus x_\mathrm{up}\ \text{(angles wrapped)};\qquad
        \text{balance} \Leftarrow V < c,\quad \text{swing-up} \Leftarrow V > c_\mathrm{release}

    Parameters
    ----------
    plant : Plant
        Defines the upright state and which coordinates are angles.
    P : array_like, shape (4, 4)
        Symmetric positive-definite matrix, e.g. the Riccati solution of the
        balancer's LQR design.
    c : float
        Level (> 0) below which the balancer takes over.
    release_c : float, optional
        Level (>= c) above which a balancing row falls back to swing-up;
        ``None`` (or ``inf``) latches (never switches back).
    handover : float, optional
        Time constant [s] of the hand-over (module docstring); 0: at once.
    """

    def __init__(
        self, plant: Plant[Any], P: FloatArray, c: float, release_c: float | None = None,
        handover: float = 0.0,
    ) -> None:  # fmt: skip
        P = np.asarray(P, dtype=np.float64)
        n = plant.n_state
        if P.shape != (n, n):
            raise ValueError(f"P must have shape ({n}, {n}), got {P.shape}")
        if not np.allclose(P, P.T) or np.linalg.eigvalsh(0.5 * (P + P.T)).min() <= 0:
            raise ValueError("P must be symmetric positive definite")
        c = float(c)
        if not (np.isfinite(c) and c > 0):
            raise ValueError(f"c must be finite and > 0, got {c}")
        if release_c is not None:
            release_c = float(release_c)
            if release_c == np.inf:  # never above it: latched
                release_c = None
        if release_c is not None:
            if not (release_c >= c):
                raise ValueError(f"release_c must be >= c={c} (or None to latch), got {release_c}")
        self.plant = plant
        self.P = 0.5 * (P + P.T)
        self.c = c
        self.release_c = release_c
        self.handover, self.carry = handover_carry(plant, handover)

    def rule(self) -> Rule:
        """The rule as compiled code reads it (:mod:`hppo.controllers.rules`)."""
        from hppo.controllers import rules

        release = np.inf if self.release_c is None else self.release_c
        g = np.concatenate([[self.c, release], self.P.reshape(-1)])
        return rules.Rule(rules.LEVELSET, g, self.plant.kernel, self.carry)

    def value(self, x: FloatArray) -> FloatArray:
        r""":math:`e^\top P e` for states ``x`` (n, 4), shape (n,)."""
        from hppo.controllers import laws, rules

        r = self.rule()
        return rules.levelset_rows(r.gains, r.plant, laws.states(x))  # type: ignore[no-any-return]

    def update(self, x: FloatArray, balancing: np.ndarray) -> np.ndarray:
        """New mode (True = balance) for states ``x`` (n, 4) and current modes (n,)."""
        from hppo.controllers.rules import rule_batch

        return rule_batch(self.rule(), x, balancing)

    def describe(self) -> dict[str, Any]:
        """The rule's kind, ``c``, ``release_c`` (None: latched) and ``handover``, for reports."""
        return {"kind": "levelset", "c": self.c, "release_c": self.release_c,
                "handover": self.handover}  # fmt: skip


#: Default LQR weights for the level-set switch (and the bench's balancer).
#: The level set's own weights: the LQR controller's defaults, except the acrobot's and the
#: pendubot's, which weight the angles 10x (the ``c`` levels below were measured with this ``P``).
DEFAULT_LQR_WEIGHTS: dict[str, tuple[tuple[float, ...], float]] = {
    **LQR_WEIGHTS,
    "acrobot": ((10.0, 10.0, 1.0, 1.0), 0.1),
    "pendubot": ((10.0, 10.0, 1.0, 1.0), 0.1),
}


#: Default level ``c`` of the level-set switch per (plant, preset), with ``P`` from
#: :data:`DEFAULT_LQR_WEIGHTS`: the hybrid's (PPO's swing-up; other swing-ups may have their
#: own, :data:`SWINGUP_LEVELSET`); measured, not derived.  The acrobot ``paper`` and
#: ``realaigym`` values are the hybrid's, each with its fall-back
#: (:data:`DEFAULT_LEVELSET_RELEASE_C`): on ``paper``, ``c = 24`` with a fall-back at 100
#: held on all 8 validation seeds of ``benchmarks/train_defaults.py`` where c = 8
#: latched (the largest round level from which the saturated balancers, designed SMC and
#: LQR at 10 N m, caught every one of 400 sampled boundary states) held on 4, c = 12 on
#: 3 and c = 16 on 6 (benchmarks/README, measurement history): a wider region is entered
#: sooner and under parameter errors, and a hand-over the balancer loses goes back to PPO.
#: ``spong1994`` (20 N m) is the level at which energy swing-up + LQR with ``release_c =
#: 2 c`` swings up from hanging and holds (smaller levels are rarely entered).  The
#: cart–pole ``paper`` value: energy swing-up + designed SMC hands over at 1.28 s from
#: hanging and holds 200 of 200 random starts (c = 1 is never entered along the swing-up;
#: ``hppo evaluate controller.switch.c=...``).  The pendubot ``realaigym``: c = 16 with a
#: fall-back at 64, chosen on the robustness protocol's validation split with ``hppo
#: robustness plant=pendubot controller=hybrid model=<run>/best estimator=kalman
#: protocol.split=validation controller.switch.c=... controller.switch.release_c=...`` on a
#: hybrid trained at (5, 16) (``hppo train plant=pendubot``, seed 0): validation overall
#: 0.794 at (16, 64) against 0.652 at (5, 16), 0.758 at (8, 32), 0.774 at (12, 48), 0.793
#: at (24, 96), 0.497 at (32, 400), 0.302 latched at 5 (2026-12-24).  (5, 16) came from
#: ``hppo linearize plant=pendubot``'s boundary samples: the designed SMC holds 100 % of
#: c = 5's nominally, 68 % of c = 16's; the fall-back to PPO recovers the rest.  Others: 1.0.
#: Whether the balancer holds the level's boundary, also under parameter mismatch and
#: sensor noise (with and without the estimator), is what ``hppo linearize`` samples and
#: reports (:mod:`hppo.evaluation.handover`).
#: The acrobot ``realaigym``: c = 32 with a fall-back at 400, chosen on the robustness
#: protocol's validation split (never the test) by ``benchmarks/realaigym_choices.py
#: --controller hybrid --model <run>/best --estimator kalman --levels ...`` (a grid of c
#: 12-64 and release_c 50-800 and latched, on a hybrid trained with the earlier (16, 100),
#: which were chosen on the test): validation overall 0.812 against 0.740 at (16, 100); a
#: plateau 0.80-0.81 over c 32-64, release_c 200-800; 0.30-0.34 latched (2026-12-24).
DEFAULT_LEVELSET_C: dict[tuple[str, str], float] = {
    ("cartpole", "paper"): 10.0,
    ("acrobot", "paper"): 24.0,
    ("acrobot", "spong1994"): 20.0,
    ("acrobot", "realaigym"): 32.0,
    ("pendubot", "realaigym"): 16.0,
}

#: Default fall-back level ``release_c`` of the level-set switch per (plant, preset), when
#: none is given; absent: latched (never switch back).  The acrobot values let PPO swing up
#: again after the balancer has lost the acrobot: on ``realaigym`` a torque pulse of
#: RealAIGym's robustness protocol knocks it over (chosen with its c on the protocol's
#: validation split, :data:`DEFAULT_LEVELSET_C`); on ``paper`` a hand-over from the wide
#: region (above) that the balancer does not hold.  ``release_c=.inf`` latches on any preset.
DEFAULT_LEVELSET_RELEASE_C: dict[tuple[str, str], float] = {
    ("acrobot", "paper"): 100.0,
    ("acrobot", "realaigym"): 400.0,
    ("pendubot", "realaigym"): 64.0,
}

#: Levels of one swing-up controller that replace the two tables above on a (plant,
#: preset): ``(c, release_c)``, ``release_c`` inf = latched.  The acrobot ``realaigym``
#: energy swing-up (its own gains, :data:`hppo.controllers.acrobot_energy.ACROBOT_PRESET_DEFAULTS`)
#: hands over at c = 5, latched, chosen with those gains on the robustness protocol's
#: validation split by ``benchmarks/realaigym_choices.py --controller energy --gains 32
#: --search-seed 1 --levels 3,inf 2.5,inf 3.5,inf 4,inf 4.5,inf 5,inf 4,8 4,16``: validation
#: overall 0.597 at c = 5, 0.590 at 3 (the earlier level, chosen on the test), 0.570 at
#: 2.5, 0.593-0.596 at 3.5-4.5, 0.554 and 0.565 with a fall-back at 8 and 16 from c = 4
#: (2026-12-24; a fall-back re-enters the swing-up under velocity noise).  The hybrid's
#: levels (:data:`DEFAULT_LEVELSET_C`) arrive faster and from further off: its PPO passes
#: near upright.
#: The acrobot ``paper`` energy swing-up keeps the balancers' certified level, 8, latched.
#: The pendubot ``realaigym`` energy swing-up hands over at c = 3, latched (chosen with its
#: gains on validation seeds: :data:`hppo.controllers.pendubot_energy.PENDUBOT_PRESET_DEFAULTS`;
#: c = 4 held 0.3 of 60 episodes, a fall-back at 3 c did not score better).
SWINGUP_LEVELSET: dict[tuple[str, str, str], tuple[float, float]] = {
    ("acrobot", "paper", "energy"): (8.0, np.inf),
    ("acrobot", "realaigym", "energy"): (5.0, np.inf),
    ("pendubot", "realaigym", "energy"): (3.0, np.inf),
}


def default_levels(plant: Plant[Any], swingup: str | None = None) -> tuple[float, float]:
    """Levels ``(c, release_c)`` used when none are given.

    :data:`SWINGUP_LEVELSET` for ``swingup`` on the plant and preset, else
    :data:`DEFAULT_LEVELSET_C` (1.0 when absent) and :data:`DEFAULT_LEVELSET_RELEASE_C`
    (inf when absent: latched).
    """
    key = (plant.name, str(plant.preset))
    own = SWINGUP_LEVELSET.get((*key, str(swingup)))
    if own:
        return own
    return DEFAULT_LEVELSET_C.get(key, 1.0), DEFAULT_LEVELSET_RELEASE_C.get(key, np.inf)


def default_lqr_weights(plant: Plant[Any]) -> tuple[FloatArray, FloatArray]:
    """``Q, R`` used when none are given (tuned on the ``paper`` presets)."""
    q, r = DEFAULT_LQR_WEIGHTS.get(plant.name, ((1.0,) * plant.n_state, 1.0))
    return np.diag(q), np.array([[r]])


def make_switch(kind: str, plant: Plant[Any], swingup: str | None = None,
                **params: Any) -> VerticalitySwitch | LevelSetSwitch:  # fmt: skip
    """Build a switch rule by name.

    Parameters
    ----------
    kind : {"verticality", "hysteresis", "levelset"}
        ``"verticality"``: :class:`VerticalitySwitch` (threshold 0.9, latched);
        ``"hysteresis"``: the same with ``threshold=0.95, release=0.8``;
        ``"levelset"``: :class:`LevelSetSwitch` with ``P`` from the LQR design
        on the plant's linearisation about upright, with ``Q`` (4, 4) and
        ``R`` (1, 1) (defaults :func:`default_lqr_weights`) unless ``P`` is
        given; ``c`` and ``release_c`` default to :func:`default_levels` (``c``:
        acrobot ``paper`` 24, ``spong1994`` 20, ``realaigym`` 32, pendubot ``realaigym``
        16, cart-pole ``paper`` 10, otherwise 1.0; ``release_c``: acrobot ``paper`` 100,
        ``realaigym`` 400, pendubot ``realaigym`` 64, otherwise latched, and latched when a
        ``c`` given exceeds it); a ``swingup`` listed in :data:`SWINGUP_LEVELSET` for the
        plant and preset has its own (the acrobot energy swing-up: 8 on ``paper``, 5 on
        ``realaigym``; the pendubot's: 3 on ``realaigym``; latched).
    plant : Plant
    swingup : str, optional
        The swing-up controller's name (``energy``; None: PPO's, the hybrid), for
        its own default levels.
    **params
        Keyword arguments of the rule.

    Examples
    --------
    >>> from hppo.plants import make_plant
    >>> rule = make_switch("hysteresis", make_plant("cartpole"))
    >>> rule.threshold, rule.release
    (0.95, 0.8)
    """
    if kind == "verticality":
        return VerticalitySwitch(plant, **params)
    if kind == "hysteresis":
        kw = {"threshold": 0.95, "release": 0.8, **params}
        return VerticalitySwitch(plant, **kw)
    if kind == "levelset":
        params = dict(params)
        Q = params.pop("Q", None)
        R = params.pop("R", None)
        P = params.pop("P", None)
        if P is not None and (Q is not None or R is not None):
            raise ValueError("levelset: give either P or (Q, R), not both")
        if P is None:
            Qd, Rd = default_lqr_weights(plant)
            A, B = plant.linearize("upright")
            _, P, _ = lqr_design(A, B, Qd if Q is None else Q, Rd if R is None else R)
        c, release_c = default_levels(plant, swingup)
        params.setdefault("c", c)
        # the default fall-back belongs to the default level: above a larger c given, latch
        params.setdefault("release_c", release_c if release_c >= params["c"] else np.inf)
        return LevelSetSwitch(plant, P, **params)
    raise ValueError(f"kind must be one of {list(SWITCH_KINDS)}, got {kind!r}")
