"""The switched controller: a swing-up, a balancer and a switch rule between them.

:class:`ModeTracker` keeps each batch row's mode as the rule
(:mod:`hppo.controllers.switching`) updates it, for the evaluation-time
:class:`SwitchedController` and the training env :class:`hppo.rl.hybrid_env.HybridVecEnv`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np

from hppo.controllers.base import Controller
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

    def reset_rows(self, rows: np.ndarray) -> None:
        """New episodes start in ``rows`` (indices or a bool mask): swing-up, no switches."""
        self.mode[rows] = False
        self.n_switches[rows] = 0
        self.first_switch_step[rows] = -1
        self.step[rows] = 0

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
        for c in (self.swingup, self.balancer):
            if isinstance(c, Controller):
                c.reset(n)

    def reset_rows(self, rows: np.ndarray) -> None:
        """Forget the state of ``rows``: swing-up, no switches, and the children's rows reset."""
        rows = np.asarray(rows, dtype=np.int64)
        self.modes.reset_rows(rows)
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

    def _update_mode(self, x: FloatArray) -> np.ndarray:
        self.modes.update(x)
        return self.modes.mode

    # -- the law -------------------------------------------------------------------------
    def control(self, x: FloatArray) -> FloatArray:
        """The swing-up's or the balancer's input per row, after the rule updated the modes.

        Both children's ``control`` run on every row; the batch is reset when its size changes.
        """
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        n = x.shape[0]
        if n != self.n:
            self.reset(n)
        bal = self._update_mode(x)
        u_s = np.asarray(self.swingup.control(x), dtype=np.float64).reshape(n)
        u_b = np.asarray(self.balancer.control(x), dtype=np.float64).reshape(n)
        return np.where(bal, u_b, u_s)

    def predict(
        self,
        observation: FloatArray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style call: children's ``predict`` on ``observation``, rows selected by mode."""
        obs = np.atleast_2d(np.asarray(observation))
        n = self.start_episodes(obs.shape[0], episode_start)
        x = self.plant.state_from_obs(obs.astype(np.float64))
        bal = self._update_mode(x)
        a_s = _child_actions(self.swingup, obs, episode_start, deterministic, n)
        a_b = _child_actions(self.balancer, obs, episode_start, deterministic, n)
        return np.where(bal[:, None], a_b, a_s).astype(np.float32), None

    def describe(self) -> dict[str, Any]:
        """The swing-up, the balancer and the rule as each describes itself (else its class)."""
        d: dict[str, Any] = {"controller": self.name}
        for nm, c in (("swingup", self.swingup), ("balancer", self.balancer), ("rule", self.rule)):
            desc = getattr(c, "describe", None)
            d[nm] = desc() if callable(desc) else type(c).__name__
        return d
