"""The batched episode engine behind both the single Gymnasium env and the vector env.

One copy of the task logic, stepping ``n`` copies in one numpy call: the
single env is this engine with ``n = 1``, so the two cannot drift apart.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from hppo.disturbances.base import Disturbance
from hppo.envs.tasks import END_REASONS, Task
from hppo.plants import kernels
from hppo.plants.base import Plant, wrap_angle
from hppo.types import FloatArray

_NON_FINITE = END_REASONS.index("non_finite")
_TIME_LIMIT = END_REASONS.index("time_limit")
_SWUNG_UP = END_REASONS.index("swung_up")
#: observations are clipped to +-OBS_BOUND (cos/sin never get there; rates only if diverging)
OBS_BOUND = 1e6
#: discrete actions as fractions of the input limit
DISCRETE_INPUTS: dict[str, tuple[float, ...]] = {
    "cartpole": (-1.0, 1.0),  # push left, push right
    "acrobot": (-1.0, 0.0, 1.0),  # -, 0, +
}


def make_spaces(plant: Plant[Any], action: str) -> tuple[spaces.Box, spaces.Space[Any]]:
    obs_dim = len(plant.observe(plant.hanging)[0])
    high = np.full(obs_dim, OBS_BOUND, dtype=np.float32)
    obs_space = spaces.Box(-high, high, dtype=np.float32)
    if action == "discrete":
        act_space: spaces.Space[Any] = spaces.Discrete(len(DISCRETE_INPUTS[plant.name]))
    else:
        act_space = spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
    return obs_space, act_space


class EpisodeBatch:
    """``n`` episodes of one task on one plant under one disturbance.

    Parameters
    ----------
    plant : Plant
        The nominal plant (the model controllers use); the disturbance may
        simulate a different true plant.
    task : Task
    disturbance : Disturbance
    n : int
        Number of copies.
    """

    def __init__(self, plant: Plant[Any], task: Task, disturbance: Disturbance, n: int) -> None:
        if n < 1:
            raise ValueError(f"number of environments must be >= 1, got {n}")
        self.plant = plant
        self.task = task
        self.disturbance = disturbance
        self.n = n
        disturbance.bind(plant, n)
        self.discrete = task.spec.action == "discrete"
        self._table = np.asarray(DISCRETE_INPUTS[plant.name]) * plant.input_limit
        self.x = np.tile(task.start_state, (n, 1))
        self.t = np.zeros(n)
        self.steps = np.zeros(n, dtype=np.int64)
        self.u = np.zeros(n)
        self.hold_ok = np.ones(n, dtype=bool)
        self.vert = plant.verticality(self.x)
        self.rngs: list[np.random.Generator] = [np.random.default_rng() for _ in range(n)]

    # -- inputs ------------------------------------------------------------------------
    def inputs(self, actions: Any) -> FloatArray:
        """Physical inputs (n,) for a batch of actions."""
        a = np.asarray(actions)
        if self.discrete:
            idx = a.reshape(self.n).astype(np.int64)
            if np.any((idx < 0) | (idx >= len(self._table))):
                raise ValueError(f"discrete actions must be in 0..{len(self._table) - 1}, got {a}")
            return self._table[idx]  # type: ignore[no-any-return]
        a = a.astype(np.float64).reshape(self.n)
        return np.clip(np.where(np.isfinite(a), a, 0.0), -1.0, 1.0) * self.plant.input_limit  # type: ignore[no-any-return]

    # -- episodes ----------------------------------------------------------------------
    def reset_rows(self, rows: np.ndarray, states: FloatArray | None = None) -> None:
        """Start new episodes in ``rows``, from ``states`` or drawn from each row's generator."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size == 0:
            return
        rngs = [self.rngs[i] for i in rows]
        if states is None:
            x0 = self.task.initial_states(rngs)
        else:
            x0 = np.broadcast_to(np.asarray(states, dtype=np.float64), (rows.size, 4)).copy()
            if not np.all(np.isfinite(x0)):
                raise ValueError(f"start state must be finite, got {x0}")
        x0 = self.disturbance.reset_rows(rows, x0, rngs)
        ai = list(self.plant.angle_index)
        x0[:, ai] = wrap_angle(x0[:, ai])
        self.x[rows] = x0
        self.t[rows] = 0.0
        self.steps[rows] = 0
        self.u[rows] = 0.0
        self.hold_ok[rows] = True
        self.vert[rows] = self.plant.verticality(x0)

    def observe(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Observations float32 of the *measured* states, of all rows or of ``rows``.

        Measuring draws sensor noise from each measured row's generator, so
        rows are measured exactly once per step (as a single env would).
        """
        if rows is None:
            y = self.disturbance.measure(self.x, self.rngs)
        else:
            y = self.disturbance.measure(self.x[rows], [self.rngs[i] for i in rows])
        y = np.ascontiguousarray(y, dtype=np.float64)
        return kernels.observe(self.plant.kernel, y, OBS_BOUND).astype(np.float32)  # type: ignore[no-any-return]

    def step(
        self, actions: Any, active: np.ndarray | None = None
    ) -> tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance every row (or the ``active`` rows) one control period.

        Returns rewards (n,), terminated (n,), truncated (n,), end reasons (n,)
        (indices into END_REASONS) and is_success (n,). Rows are not reset here.
        Rows not ``active`` keep their state and time and report reward 0 and
        no episode end (for action repeat, where some rows end inside a block).
        """
        u_cmd = self.inputs(actions).reshape(self.n, 1)
        u = self.disturbance.actuate(u_cmd, self.rngs)
        lim = self.plant.input_limit
        u = np.clip(u, -lim, lim)
        w = self.disturbance.force(self.t)
        nx = self.plant.step(self.x, u, params=self.disturbance.params(), w=w)
        finite = np.isfinite(nx).all(axis=1)
        all_finite = bool(finite.all())
        if not all_finite:
            nx[~finite] = self.x[~finite]
        if active is not None:
            nx[~active] = self.x[~active]
            u[~active] = self.u[~active, None]
            self.steps += active
        else:
            self.steps += 1
        self.x = nx
        self.u = u[:, 0]
        self.t = self.steps * self.plant.dt  # type: ignore[assignment]
        reward, reason, holding, self.vert = self.task.evaluate(self.x, self.u)
        if not all_finite or not np.isfinite(reward).all():
            finite &= np.isfinite(reward)
            reason[~finite] = _NON_FINITE
            reward[~finite] = 0.0
        terminated = reason > 0
        truncated = self.steps >= self.task.max_steps
        if truncated.any():
            truncated &= ~terminated
            reason[truncated] = _TIME_LIMIT
        task = self.task.spec.name
        if task == "swingup_balance":
            in_window = self.t >= self.task.hold_from - 1e-9
            self.hold_ok &= ~in_window | holding
            success = truncated & self.hold_ok
        elif task == "balance":
            success = truncated
        else:
            success = reason == _SWUNG_UP
        if active is not None:
            reward[~active] = 0.0
            terminated &= active
            truncated &= active
            reason[~active] = 0
            success &= active
        return reward, terminated, truncated, reason, success

    def row_info(self, i: int) -> dict[str, Any]:
        """The per-step ``info`` of row ``i``: true state, verticality, applied input, time."""
        return self.infos()[i] if self.n == 1 else self.infos(np.array([i]))[0]

    def infos(self, rows: np.ndarray | None = None, full: bool = True) -> list[dict[str, Any]]:
        """``row_info`` of every row (or of ``rows``), computed batched.

        ``full=False``: only ``verticality`` (what training callbacks read
        every step), a fraction of the cost for large batches.
        """
        vert = (self.vert if rows is None else self.vert[rows]).tolist()
        if not full:
            return [{"verticality": v} for v in vert]
        x = self.x if rows is None else self.x[rows]
        u = self.u if rows is None else self.u[rows]
        t = self.t if rows is None else self.t[rows]
        xs = list(x.copy())
        return [
            {"state": s, "verticality": v, "input": uk, "time": tk}
            for s, v, uk, tk in zip(xs, vert, u.tolist(), t.tolist())
        ]
