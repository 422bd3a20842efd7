"""A controller as the compiled control period runs it: its :class:`Control` and :class:`Plan`.

:func:`plan_of` turns a controller into what :func:`hppo.envs.chain.run_block` reads: the
laws (:class:`hppo.controllers.laws.Law`) of its swing-up and balancer, its switch rule
with the mode arrays it keeps, and, for a policy evaluated in Python once per block (PPO),
that policy and the block's length.  A controller without a compiled form gets None and
runs through Python, period by period.  :func:`control_of` makes the :class:`Control`
of given laws (the vector envs' held action, the hybrid's training env).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from hppo.controllers import laws, rules
from hppo.types import FloatArray


class Control(NamedTuple):
    """What acts in each row, as the compiled period reads it; arrays changed in place.

    ``primary`` acts in rows whose mode is swing-up (or always, without a rule),
    ``balancer`` in the others; both are :meth:`hppo.controllers.laws.Law.plain`.
    The mode arrays are those of a :class:`~hppo.controllers.switched.ModeTracker`.
    """

    primary: tuple[Any, ...]
    balancer: tuple[Any, ...]
    #: the switch rule (:class:`hppo.controllers.rules.Rule`, kind ``NO_RULE``: none)
    rule: tuple[Any, ...]
    #: per row: balance, mode changes, first switch's update index, updates so far
    mode: np.ndarray
    n_switches: np.ndarray
    first_switch: np.ndarray
    updates: np.ndarray
    #: per row: the actions decided for the next period (normalised, float32 values)
    a_primary: FloatArray
    a_balancer: FloatArray
    #: hybrid shaping: ``[bonus, look-ahead periods]``, or empty for none
    shaping: FloatArray
    #: per row: the shaping bonus of its episode so far
    episode_bonus: FloatArray
    #: per row: the hand-over's difference still carried (``Rule.carry``; the ModeTracker's)
    carry: FloatArray


def control_of(primary: laws.Law, n: int, *, balancer: laws.Law | None = None,
               rule: rules.Rule | None = None, modes: Any = None,
               shaping: tuple[float, int] | None = None,
               episode_bonus: FloatArray | None = None) -> Control:  # fmt: skip
    """A :class:`Control` for ``n`` rows; ``modes``: the rule's ModeTracker (its arrays)."""
    if rule is None or modes is None:
        mode, n_sw, first, upd, carry = (
            np.zeros(n, dtype=np.bool_),
            np.zeros(n, dtype=np.int64),
            np.full(n, -1, dtype=np.int64),
            np.zeros(n, dtype=np.int64),
            np.zeros(n),
        )
    else:
        mode, n_sw, first, upd = modes.mode, modes.n_switches, modes.first_switch_step, modes.step
        carry = modes.carry
    return Control(
        primary=primary.plain(), balancer=(balancer or laws.held_law()).plain(),
        rule=tuple(rule or rules.NO_RULE_RECORD), mode=mode, n_switches=n_sw,
        first_switch=first, updates=upd, a_primary=np.zeros(n), a_balancer=np.zeros(n),
        shaping=np.zeros(0) if shaping is None else np.array(shaping, dtype=np.float64),
        episode_bonus=np.zeros(n) if episode_bonus is None else episode_bonus, carry=carry,
    )  # fmt: skip


class Plan(NamedTuple):
    """How a controller runs compiled: its :class:`Control`, and its policy's block.

    The policy evaluated in Python once per block (its ``held_inputs``), if any, with the
    block's length.
    """

    control: Control
    #: a controller with ``held_inputs(obs, deterministic) -> (n,)`` (PPO), or None
    policy: Any
    #: control periods per block: the policy's action repeat (0: no policy, any length)
    block: int


def plan_of(controller: Any, n: int) -> Plan | None:
    """The :class:`Plan` of a controller for ``n`` rows, or None if it has no compiled form.

    None if a part of it has no compiled form (it then runs through Python, period by
    period).

    A :class:`~hppo.controllers.switched.SwitchedController` runs its swing-up as the
    primary law and its balancer under its rule, on its own mode arrays (so its
    ``first_switch_step`` and ``n_switches`` are those of the run); a controller whose law
    is ``HELD`` (PPO) is evaluated once per block of ``action_repeat`` periods.
    """
    from hppo.controllers.switched import SwitchedController

    if isinstance(controller, SwitchedController):
        swing, bal = controller.swingup, controller.balancer
        primary, balancer = _law(swing), _law(bal)
        rule = getattr(controller.rule, "rule", None)
        if primary is None or balancer is None or balancer.kind == laws.HELD or rule is None:
            return None
        controller.start_episodes(n, np.ones(n, dtype=bool))
        control = control_of(primary, n, balancer=balancer, rule=rule(), modes=controller.modes)
        return _with_policy(control, swing, primary)
    law = _law(controller)
    if law is None:
        return None
    controller.start_episodes(n, np.ones(n, dtype=bool))
    return _with_policy(control_of(law, n), controller, law)


def _law(controller: Any) -> laws.Law | None:
    law = getattr(controller, "law", None)
    return law() if callable(law) else None


def _with_policy(control: Control, primary: Any, law: laws.Law) -> Plan | None:
    if law.kind != laws.HELD:
        return Plan(control, None, 0)
    if not callable(getattr(primary, "held_inputs", None)):
        return None
    return Plan(control, primary, int(getattr(primary, "action_repeat", 1) or 1))
