"""The controller contract: Stable-Baselines3's ``predict`` over a plant model.

Every controller (LQR, sliding mode, energy swing-up, PPO, the hybrid) offers

    ``predict(obs, state=None, episode_start=None, deterministic=True) -> (actions, state)``

with ``obs`` the batched observations of :meth:`Plant.observe` (shape
``(n, obs_dim)``) and ``actions`` in the environment's continuous action units,
``u / input_limit`` clipped to ``[-1, 1]`` (shape ``(n, 1)``, float32).  So one
evaluation path runs classical controllers, PPO and the hybrid alike.

A controller designs against *its own* plant model (``self.plant``), which a
``param_mismatch`` disturbance can make differ from the simulated plant.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar

import numpy as np

from hppo.plants.base import Plant
from hppo.types import FloatArray


def actions_of(u: FloatArray, limit: float) -> FloatArray:
    """``predict``'s actions of inputs ``u``: clipped, NaN as 0, float32.

    ``u / limit`` clipped to [-1, 1], NaN as 0, rounded to float32: the numpy form of
    :func:`hppo.controllers.laws.action`.
    """
    a = np.clip(np.asarray(u, dtype=np.float64) / limit, -1.0, 1.0)
    return np.where(np.isfinite(a), a, 0.0).astype(np.float32)  # type: ignore[no-any-return]


class Controller(ABC):
    """Base class: a batched state-feedback law ``u = control(x)`` with SB3's ``predict``.

    Subclasses implement :meth:`control`.  Stateful controllers (switch
    latches, delays) keep one row of state per batch row and override
    :meth:`reset_rows`; ``predict`` calls it for rows where ``episode_start``
    is true.
    """

    #: Which action spaces this controller can drive: "continuous", "discrete".
    action_kinds: ClassVar[tuple[str, ...]] = ("continuous",)
    #: Plants this controller is designed for (names), or empty for any.
    plants: ClassVar[tuple[str, ...]] = ()
    name: ClassVar[str] = "controller"

    def __init__(self, plant: Plant[Any]) -> None:
        if self.plants and plant.name not in self.plants:
            raise ValueError(
                f"controller {self.name!r} is designed for plant(s) {list(self.plants)}, "
                f"not {plant.name!r}"
            )
        self.plant = plant
        self.n = 0

    # -- the law -------------------------------------------------------------------------
    @abstractmethod
    def control(self, x: FloatArray) -> FloatArray:
        """Physical input for states ``x`` (n, 4): force [N] or torque [N m], shape (n,).

        May exceed the actuator limit; :meth:`predict` saturates.
        """

    # -- per-row state -------------------------------------------------------------------
    def reset(self, n: int) -> None:
        """Start ``n`` fresh episodes."""
        self.n = n
        self.reset_rows(np.arange(n))

    def reset_rows(self, rows: np.ndarray) -> None:  # noqa: B027 - optional hook
        """Forget the state of batch rows ``rows`` (new episodes start there)."""

    def start_episodes(self, n: int, episode_start: np.ndarray | None) -> int:
        """Reset for a batch of ``n`` (if its size changed) or the rows starting episodes."""
        if n != self.n:
            self.reset(n)
        elif episode_start is not None:
            rows = np.flatnonzero(np.asarray(episode_start, dtype=bool))
            if rows.size:
                self.reset_rows(rows)
        return n

    def law(self) -> Any:
        """The controller as a compiled law (:class:`hppo.controllers.laws.Law`), or None.

        A controller with a law runs inside the compiled control period
        (:mod:`hppo.envs.chain`); one without (the default, e.g. a user's own
        ``control``) runs through Python, period by period.
        """
        return None

    @property
    def mode(self) -> np.ndarray:
        """Active sub-controller per row (0 = the only/first one), shape (n,)."""
        return np.zeros(self.n, dtype=np.int64)

    # -- SB3 policy interface ------------------------------------------------------------
    def predict(
        self,
        observation: FloatArray,
        state: Any = None,
        episode_start: np.ndarray | None = None,
        deterministic: bool = True,
    ) -> tuple[np.ndarray, Any]:
        """SB3-style batched policy call; returns normalised actions in [-1, 1]."""
        obs = np.atleast_2d(np.asarray(observation, dtype=np.float64))
        n = self.start_episodes(obs.shape[0], episode_start)
        x = self.plant.state_from_obs(obs)
        u = np.asarray(self.control(x), dtype=np.float64).reshape(n)
        return actions_of(u, self.plant.input_limit).reshape(n, 1), None

    def describe(self) -> dict[str, Any]:
        """Gains and settings as plain data, for reports."""
        return {"controller": self.name}
