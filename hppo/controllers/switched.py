"""The switched controller: a swing-up, a balancer and a switch rule between them.

:class:`ModeTracker` keeps each batch row's mode as the rule
(:mod:`hppo.controllers.switching`) updates it, for the evaluation-time
:class:`SwitchedController` and the training env :class:`hppo.rl.hybrid_env.HybridVecEnv`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller, actions_of
from hppo.controllers.switching import SwitchRule
from hppo.plants.base import Plant
from hppo.types import FloatArray

if TYPE_CHECKING:  # the compiled laws (numba): imported by the methods that run them
    pass


class ModeTracker:
    """Per-row mode bookkeeping of a switch rule: the mode, its changes, the first switch.

    One :meth:`update` is one step of every row: the rule decides each row's
    new mode from its state and current mode.

    Parameters
    ----------
    rule : VerticalitySwitch or LevelSetSwitch (anything with ``update``)
    n : int
        Number of rows.

    Attributes
    ----------
    mode : ndarray of bool, shape (n,)
        True = balance.
    n_switches : ndarray of int, shape (n,)
        Mode changes since the row's episode start.
    first_switch_step : ndarray of int, shape (n,)
        Step index (0 = the first update of the episode) of the first switch
        to the balancer, -1 if none yet.
    carry : ndarray of float, shape (n,)
        The hand-over's difference still carried (the rule's ``handover``; 0 without):
        set at a switch to the balancer, shrunk each balancing period.
    """

    def __init__(self, rule: SwitchRule, n: int = 0) -> None:
        if not callable(getattr(rule, "update", None)):
            raise TypeError("rule must have an update(x, balancing) -> balancing method")
        self.rule = rule
        self.reset(n)

    def reset(self, n: int) -> None:
        """``n`` rows, all at an episode start."""
        self.n = n
        self.mode = np.zeros(n, dtype=bool)
        self.n_switches = np.zeros(n, dtype=np.int64)
        self.first_switch_step = np.full(n, -1, dtype=np.int64)
        self.step = np.zeros(n, dtype=np.int64)
        self.carry = np.zeros(n)

    def reset_rows(self, rows: np.ndarray) -> None:
        """New episodes start in ``rows`` (indices or a bool mask): swing-up, no switches."""
        self.mode[rows] = False
        self.n_switches[rows] = 0
        self.first_switch_step[rows] = -1
        self.step[rows] = 0
        self.carry[rows] = 0.0

    def update(self, x: FloatArray, allowed: np.ndarray | None = None) -> np.ndarray:
        """Apply the rule to states ``x`` (n, 4); returns the change (+1 on, -1 off, 0).

        ``allowed`` (bool, n): only these rows may change mode (default: all).
        """
        new = np.asarray(self.rule.update(x, self.mode), dtype=bool).reshape(self.n)
        if allowed is not None:
            new = np.where(allowed, new, self.mode)
        change = new.astype(np.int64) - self.mode.astype(np.int64)
        first = (change > 0) & (self.first_switch_step < 0)
        self.first_switch_step[first] = self.step[first]
        self.n_switches += change != 0
        self.mode[:] = new  # in place: compiled loops keep the same arrays
        self.step += 1
        return change

    def hand_over(self, change: np.ndarray, applied: FloatArray, a_balancer: FloatArray,
                  start: np.ndarray | None = None) -> None:  # fmt: skip
        """Rows that just switched to the balancer carry ``applied - a_balancer`` (n,).

        ``applied``: the action applied in the period before; ``start`` (bool, n): rows at
        an episode start, which carry nothing (no action was applied before them).  A rule
        without a hand-over carries nothing.
        """
        if not getattr(self.rule, "carry", 0.0):
            return
        on = change > 0
        if start is not None:
            on &= ~np.asarray(start, dtype=bool)
        self.carry[on] = applied[on] - a_balancer[on]

    def balancing_actions(self, a_balancer: FloatArray) -> FloatArray:
        """The actions of a balancing period (n,): the balancer's plus what is carried.

        The carried differences then shrink by the rule's factor (``Rule.carry``): the
        Python path's :func:`hppo.controllers.rules.carried`.
        """
        factor = float(getattr(self.rule, "carry", 0.0))
        if not factor:
            return a_balancer
        from hppo.controllers.rules import carried_rows

        out: FloatArray = carried_rows(np.ascontiguousarray(a_balancer, dtype=np.float64),
                                       self.carry)  # fmt: skip
        self.carry[self.mode] *= factor
        return out


def _child_actions(
    ctrl: Any, obs: FloatArray, episode_start: np.ndarray | None, deterministic: bool, n: int
) -> np.ndarray:
    a, _ = ctrl.predict(obs, None, episode_start, deterministic)
    return np.asarray(a, dtype=np.float32).reshape(n, -1)


class SwitchedController(Controller):
    r"""Swing-up controller until a rule hands over to a balancer (per batch row).

    .. math::

        u_k = \begin{cases} u_\mathrm{swing}(x_k) & m_k = 0\\
                            u_\mathrm{bal}(x_k) & m_k = 1 \end{cases},\qquad
        m_k = \mathrm{rule}(x_k, m_{k-1})

    The mode is updated on every :meth:`control` / :meth:`predict` call before
    the action is computed.  Both children are evaluated on the whole batch
    (so stateful children keep consistent per-row state) and the rows are
    selected by mode.  :meth:`predict` calls the children's ``predict`` on the
    observations, so a child may be any SB3-style policy (e.g. a PPO model)
    whose actions are normalised to [-1, 1]; :meth:`control` needs children
    that are :class:`Controller` state-feedback laws.

    Parameters
    ----------
    plant : Plant
        Supplies ``state_from_obs`` for the rule.
    swingup, balancer : Controller or SB3-style policy
    rule : VerticalitySwitch or LevelSetSwitch (anything with ``update``)

    Attributes
    ----------
    mode : ndarray of int, shape (n,)
        0 swing-up, 1 balance.
    n_switches : ndarray of int, shape (n,)
        Mode changes since the row's episode start.
    first_switch_step : ndarray of int, shape (n,)
        Step index (0 = first call of the episode) of the first switch to the
        balancer, -1 if none yet.
    """

    name: ClassVar[str] = "switched"

    def __init__(self, plant: Plant[Any], swingup: Any, balancer: Any, rule: SwitchRule) -> None:
        super().__init__(plant)
        self.modes = ModeTracker(rule)
        self._applied = np.zeros(0)  #: each row's action of the last call (the hand-over's)
        for nm, c in (("swingup", swingup), ("balancer", balancer)):
            if not (callable(getattr(c, "predict", None)) or callable(getattr(c, "control", None))):
                raise TypeError(f"{nm} must offer predict(obs, ...) or control(x)")
        self.swingup = swingup
        self.balancer = balancer
        self.rule = rule

    # -- per-row state -------------------------------------------------------------------
    def reset(self, n: int) -> None:
        """Start ``n`` fresh episodes: the modes and each :class:`Controller` child reset."""
        self.n = n
        self.modes.reset(n)
        self._applied = np.zeros(n)
        for c in (self.swingup, self.balancer):
            if isinstance(c, Controller):
                c.reset(n)

    def reset_rows(self, rows: np.ndarray) -> None:
        """Forget the state of ``rows``: swing-up, no switches, and the children's rows reset."""
        rows = np.asarray(rows, dtype=np.int64)
        self.modes.reset_rows(rows)
        self._applied[rows] = 0.0
        for c in (self.swingup, self.balancer):
            if isinstance(c, Controller):
                c.reset_rows(rows)

    @property
    def mode(self) -> np.ndarray:
        """Mode per row (0 swing-up, 1 balance), shape (n,)."""
        return self.modes.mode.astype(np.int64)

    @property
    def n_switches(self) -> np.ndarray:
        """Mode changes per row since its episode started, a copy, shape (n,)."""
        return self.modes.n_switches.copy()

    @property
    def first_switch_step(self) -> np.ndarray:
        """Step of each row's first switch to the balancer (-1: none yet), a copy, shape (n,)."""
        return self.modes.first_switch_step.copy()

    def _chosen(self, x: FloatArray, a_s: FloatArray, a_b: FloatArray,
                start: np.ndarray | None) -> FloatArray:  # fmt: skip
        """The rule's new modes from ``x``, then each row's action (n,).

        The swing-up's ``a_s`` or, in balancing rows, the balancer's ``a_b`` with the
        rule's hand-over (:meth:`ModeTracker.hand_over`; ``start``: rows at an episode
        start, None: none).
        """
        change = self.modes.update(x)
        self.modes.hand_over(change, self._applied, a_b, start)  # (nothing without one)
        out = np.where(self.modes.mode, self.modes.balancing_actions(a_b), a_s)
        self._applied = out
        return out

    # -- the law -------------------------------------------------------------------------
    def control(self, x: FloatArray) -> FloatArray:
        """The swing-up's or the balancer's input per row, after the rule updated the modes.

        Both children's ``control`` run on every row; the batch is reset when its size
        changes (its rows then start episodes).  With the rule's hand-over the balancing
        rows' inputs are those :meth:`predict` applies: the balancer's action (clipped to
        the limit) plus what is carried, times the limit.
        """
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        n = x.shape[0]
        fresh = n != self.n
        if fresh:
            self.reset(n)
        u_s = np.asarray(self.swingup.control(x), dtype=np.float64).reshape(n)
        u_b = np.asarray(self.balancer.control(x), dtype=np.float64).reshape(n)
        if not getattr(self.rule, "carry", 0.0):
            self.modes.update(x)
            return np.where(self.modes.mode, u_b, u_s)
        lim = self.plant.input_limit
        a_s, a_b = (actions_of(u, lim).astype(np.float64) for u in (u_s, u_b))
        a = self._chosen(x, a_s, a_b, np.full(n, fresh))
        return np.where(self.modes.mode, a * lim, u_s)

    def predict(
        self,
        observation: FloatArray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style call: children's ``predict`` on ``observation``, rows selected by mode.

        With the rule's hand-over, a row that switches to the balancer goes on from the
        action it applied (:mod:`hppo.controllers.switching`), except at an episode start.
        """
        obs = np.atleast_2d(np.asarray(observation))
        fresh = obs.shape[0] != self.n
        n = self.start_episodes(obs.shape[0], episode_start)
        x = self.plant.state_from_obs(obs.astype(np.float64))
        a_s = _child_actions(self.swingup, obs, episode_start, deterministic, n)
        a_b = _child_actions(self.balancer, obs, episode_start, deterministic, n)
        start = np.zeros(n, bool) if episode_start is None else np.asarray(episode_start, bool)
        a = self._chosen(x, a_s[:, 0].astype(np.float64), a_b[:, 0].astype(np.float64),
                         start | fresh)  # fmt: skip
        return a.astype(np.float32).reshape(n, 1), None

    def describe(self) -> dict[str, Any]:
        """The swing-up, the balancer and the rule as each describes itself (else its class)."""
        d: dict[str, Any] = {"controller": self.name}
        for nm, c in (("swingup", self.swingup), ("balancer", self.balancer), ("rule", self.rule)):
            desc = getattr(c, "describe", None)
            d[nm] = desc() if callable(desc) else type(c).__name__
        return d
