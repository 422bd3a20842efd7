"""The batched episode engine behind both the single Gymnasium env and the vector env.

One copy of the task logic, stepping ``n`` copies in one compiled call
(:mod:`hppo.envs.stepping`): the single env is this engine with ``n = 1``,
so the two cannot drift apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from hppo.disturbances.base import Disturbance
from hppo.disturbances.hooks import hooks_of
from hppo.disturbances.sensor import default_sensor_std
from hppo.envs import chain, stepping
from hppo.envs.plans import Control
from hppo.envs.tasks import Task
from hppo.estimation import Estimator
from hppo.estimation.filtering import TRUE_STATE, Filter
from hppo.plants import kernels
from hppo.plants.base import Plant
from hppo.rng import draws_of
from hppo.types import FloatArray

#: observations are clipped to +-OBS_BOUND (cos/sin never get there; rates only if diverging)
OBS_BOUND = 1e6
#: discrete actions as fractions of the input limit
DISCRETE_INPUTS: dict[str, tuple[float, ...]] = {
    "cartpole": (-1.0, 1.0),  # push left, push right
    "acrobot": (-1.0, 0.0, 1.0),  # -, 0, +
    "pendubot": (-1.0, 0.0, 1.0),
}


#: what a batch without a sensor model reads: the true state
TRUE_STATE_FILTER = Filter(kind=TRUE_STATE, x_hat=np.zeros((0, 4)), lag=np.zeros((0, 4)),
                           inputs=np.zeros((0, 1)), forces=np.zeros((0, 2)),
                           gain=np.zeros((4, 0)),
                           channels=np.zeros(0, dtype=np.int64), angles=np.zeros(0, dtype=np.bool_),
                           delays=np.zeros(1, dtype=np.int64), scores=np.zeros((0, 1)),
                           current=np.zeros(0, dtype=np.int64), select=np.zeros(2),
                           params=np.zeros((1, 1)),
                           integration=(0, False, 1.0, 1, True, False, 0.0, 0.0))  # fmt: skip
#: no trajectory recorded by :meth:`EpisodeBatch.run_block`
_NO_RECORD = (np.zeros((0, 1, 4)), np.zeros((0, 1)), np.zeros((0, 1)))


def make_spaces(plant: Plant[Any], action: str) -> tuple[spaces.Box, spaces.Space[Any]]:
    """The observation and action spaces of ``plant`` for an ``action`` kind.

    The observations are a float32 ``Box`` bounded by :data:`OBS_BOUND`; the actions a
    ``Discrete`` of :data:`DISCRETE_INPUTS` (``action="discrete"``) or a ``Box`` in [-1, 1].
    """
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
    estimator : Estimator, optional
        Between the sensor and the controller: observations are then of its
        estimates (designed with the disturbance's sensor noise, or the
        ``encoder`` level's when the scenario adds none).  None, or the ``none``
        estimator: observations are of the measurements.

    The chain is plant -> sensor (``disturbance.measure``) -> estimator ->
    observation.  Every row is measured once per control period, in
    :meth:`step` (and at its episode start), when the disturbance measures
    anything or there is an estimator; :meth:`observe` only reads.

    Two paths run a period, with the same numbers: :meth:`step` (numpy, the
    hooks and the estimator in Python; any disturbance, estimator and
    controller) and :meth:`run_block` (:mod:`hppo.envs.chain`: whole blocks of
    periods in one compiled call, for the toolkit's own disturbances,
    estimators and controllers; :attr:`compiled` says whether it applies).

    Row ``i`` draws everything random (its start states, its disturbance)
    from ``rngs[i]``; ``rngs`` is replaced as a whole, never item by item.
    """

    #: the disturbance hooks :meth:`step_restart` does without (it needs them to be the identity)
    RESTART_HOOKS = frozenset({"reset_rows", "actuate", "force", "advanced", "measure"})

    def __init__(self, plant: Plant[Any], task: Task, disturbance: Disturbance, n: int,
                 estimator: Estimator | None = None) -> None:  # fmt: skip
        if n < 1:
            raise ValueError(f"number of environments must be >= 1, got {n}")
        self.plant = plant
        self.task = task
        self.disturbance = disturbance
        self.n = n
        disturbance.bind(plant, n)
        self.estimator = None if estimator is None or estimator.passthrough else estimator
        hooks = disturbance.overridden_hooks()
        #: what observations read: the estimator, the last measurement (a ``none`` estimator)
        #: when the disturbance measures anything, or (None) the true state
        self._store = self.estimator
        if self._store is None and "measure" in hooks:
            self._store = Estimator()
        if self._store is not None:
            std = disturbance.measurement_std()
            self._store.bind(plant, n, default_sensor_std(plant) if std is None else std)
        self.discrete = task.spec.action == "discrete"
        self._fractions = np.asarray(DISCRETE_INPUTS[plant.name], dtype=np.float64)
        x = np.tile(task.start_state, (n, 1))
        vert = plant.verticality(x)
        #: every row's episode so far; the compiled loops update these arrays in place
        self.state = stepping.EpisodeState(
            x=x, t=np.zeros(n), steps=np.zeros(n, dtype=np.int64), u=np.zeros(n),
            hold_ok=np.ones(n, dtype=bool), verticality=vert, max_verticality=vert.copy(),
        )  # fmt: skip
        self._passive = not (self.RESTART_HOOKS & hooks) and self.estimator is None
        self._advanced = "advanced" in hooks
        # the plant's step arguments, if no disturbance changes the parameters
        self._fixed_args = None if "params" in hooks else plant.step_args(n).plain()
        self._compiled_parts()
        self.rngs = [np.random.default_rng() for _ in range(n)]

    def _compiled_parts(self) -> None:
        """The disturbance's and estimator's compiled records (None: Python only)."""
        h = hooks_of(self.disturbance)
        self._hooks = None if h is None else tuple(h)
        f = TRUE_STATE_FILTER if self._store is None else self._store.filter()
        self._filter = None if f is None else tuple(f)

    # the episode state by name (the arrays of :attr:`state`, changed in place, never rebound)
    x = property(lambda self: self.state.x, doc="true states (n, 4)")
    t = property(lambda self: self.state.t, doc="time since each episode's start (n,) [s]")
    steps = property(lambda self: self.state.steps, doc="control periods since the start (n,)")
    u = property(lambda self: self.state.u, doc="the input applied last (n,)")
    hold_ok = property(lambda self: self.state.hold_ok, doc="success window met so far (n,)")
    vert = property(lambda self: self.state.verticality, doc="verticality (n,)")
    max_vert = property(lambda self: self.state.max_verticality, doc="episode's highest (n,)")

    @property
    def rngs(self) -> tuple[np.random.Generator, ...]:
        """One generator per row."""
        return self._rngs

    @rngs.setter
    def rngs(self, rngs: Sequence[np.random.Generator]) -> None:
        rngs = tuple(rngs)
        if len(rngs) != self.n:
            raise ValueError(f"need one generator per row ({self.n}), got {len(rngs)}")
        self._rngs = rngs
        # the rows' bit generators for compiled draws (one kind, so one pair of functions)
        self._draws = draws_of(rngs)

    def __setstate__(self, state: dict[str, Any]) -> None:
        """Restore a copied or unpickled batch: its compiled draws and records on its own arrays."""
        # copies and unpickled batches have new generators and arrays: point the compiled
        # draws and records at those
        self.__dict__.update(state)
        self._compiled_parts()
        self.rngs = self._rngs

    @property
    def can_restart(self) -> bool:
        """Whether :meth:`step_restart` applies.

        No disturbance hook it leaves out is in use, and no estimator.
        """
        return self._passive and self._draws is not None

    @property
    def compiled(self) -> bool:
        """Whether :meth:`run_block` applies.

        The disturbance and the estimator have compiled forms and the rows' generators are
        of one kind.
        """
        return self._hooks is not None and self._filter is not None and self._draws is not None

    # -- inputs ------------------------------------------------------------------------
    def inputs(self, actions: Any) -> FloatArray:
        """Physical inputs (n,) for a batch of actions: :meth:`normalized` times the limit."""
        return self.normalized(actions) * self.plant.input_limit  # type: ignore[no-any-return]

    def normalized(self, actions: Any) -> FloatArray:
        """The actions as normalised inputs (n,): what :meth:`inputs` scales by the limit.

        Discrete: the fractions of the limit; continuous: finite, within [-1, 1].
        """
        a = np.asarray(actions)
        if self.discrete:
            idx = a.reshape(self.n).astype(np.int64, copy=False)
            u, ok = stepping.discrete_inputs(idx, self._fractions)
            if not ok:
                last = len(self._fractions) - 1
                raise ValueError(f"discrete actions must be in 0..{last}, got {a}")
            return u  # type: ignore[no-any-return]
        a = a.astype(np.float64).reshape(self.n)
        return np.clip(np.where(np.isfinite(a), a, 0.0), -1.0, 1.0)  # type: ignore[no-any-return]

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
        x0 = np.ascontiguousarray(self.disturbance.reset_rows(rows, x0, rngs), dtype=np.float64)
        stepping.start_rows(self.plant.kernel, rows, x0, tuple(self.state))
        if self._store is not None:
            self._store.reset_rows(rows, self.disturbance.measure(self.x[rows], rngs, rows))

    def estimate(self, rows: np.ndarray | None = None) -> FloatArray:
        """What the controllers are told of the state (n, 4) (or of ``rows``).

        The estimator's estimate, the last measurement, or the true state when nothing is
        measured.
        """
        if self._store is not None:
            return self._store.estimate(rows)
        return self.x.copy() if rows is None else self.x[rows]

    def observe(self, rows: np.ndarray | None = None) -> np.ndarray:
        """Observations float32 of the estimated (or measured) states, of all rows or ``rows``.

        Reading only: the rows were measured in their last period (:meth:`step`,
        :meth:`run_block`) or at their episode start.
        """
        y = np.ascontiguousarray(self.estimate(rows), dtype=np.float64)
        return kernels.observe(self.plant.kernel, y, OBS_BOUND)  # type: ignore[no-any-return]

    def step(
        self, actions: Any, active: np.ndarray | None = None
    ) -> tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance every row (or the ``active`` rows) one control period.

        Returns rewards (n,), terminated (n,), truncated (n,), end reasons (n,)
        (indices into END_REASONS) and is_success (n,). Rows are not reset here.
        Rows not ``active`` keep their state and time and report reward 0 and
        no episode end (for action repeat, where some rows end inside a block).
        """
        u_cmd = self.inputs(actions)
        if active is None:  # the input is clipped to the limit in the compiled step
            u = self.disturbance.actuate(u_cmd.reshape(self.n, 1), self.rngs)
        else:
            idx = np.flatnonzero(active)
            u = u_cmd.copy()
            u[idx] = np.reshape(self.disturbance.actuate(
                u_cmd[idx].reshape(-1, 1), [self.rngs[i] for i in idx], idx), -1)  # fmt: skip
        u = np.ascontiguousarray(u, dtype=np.float64).reshape(self.n)
        args = self._step_args(self.disturbance.force(self.t))
        rows = stepping.ALL if active is None else active
        out = stepping.advance_rows(args, tuple(self.task.constants), tuple(self.state), u, rows)
        if not (self._advanced or self._store is not None):
            return out  # type: ignore[no-any-return]
        idx = np.arange(self.n) if active is None else np.flatnonzero(active)
        if self._advanced:  # every row: the whole state, no copy
            self.disturbance.advanced(self.x if active is None else self.x[idx],
                                      None if active is None else idx)  # fmt: skip
        if self._store is not None:
            y = self.disturbance.measure(self.x[idx], [self.rngs[i] for i in idx], idx)
            self._store.update(idx, y, u_cmd[idx])
        return out  # type: ignore[no-any-return]

    def sim(self) -> tuple[Any, ...]:
        """The batch as :mod:`hppo.envs.chain` reads it; requires :attr:`compiled`.

        A :class:`~hppo.envs.chain.Sim`, plain.
        """
        assert self._hooks is not None and self._filter is not None and self._draws is not None
        return (self._step_args(None), tuple(self.task.constants), tuple(self.state),
                self._hooks, self._filter, tuple(self._draws), OBS_BOUND)  # fmt: skip

    def run_block(
        self, control: Control, held: FloatArray, periods: int, *, live: np.ndarray | None = None,
        acc: FloatArray | None = None, trajectory: Any = None,
    ) -> chain.Block:  # fmt: skip
        """Up to ``periods`` control periods of the ``live`` rows in one compiled call.

        ``live`` defaults to every row; the call is :func:`hppo.envs.chain.run_block`; rows
        stop where their episode ends and are not reset.  ``held`` (n,): the normalised
        input of a held primary law (PPO's action), finite and within [-1, 1]; ``acc``
        (n,): the rewards are added to it in place (default: a new zero array);
        ``trajectory``: a :class:`~hppo.envs.rollout.Trajectory` to record into.
        """
        n = self.n
        live = np.ones(n, dtype=np.bool_) if live is None else np.asarray(live, dtype=np.bool_)
        acc = np.zeros(n) if acc is None else acc
        rec = _NO_RECORD if trajectory is None else (trajectory.x, trajectory.u, trajectory.mode)
        held = np.ascontiguousarray(held, dtype=np.float64).reshape(n)
        te, tr, why, ok, bonus = chain.run_block(self.sim(), tuple(control), held, int(periods),
                                                 live, acc, *rec)  # fmt: skip
        return chain.Block(terminated=te, truncated=tr, reason=why, success=ok, reward=acc,
                           final_bonus=bonus)  # fmt: skip

    def start_control(self, control: Control, rows: np.ndarray) -> None:
        """Rows ``rows`` (just reset) start their episodes under ``control``.

        Modes reset and the first decision from their first estimate
        (:func:`hppo.envs.chain.start_rows`).
        """
        rows = np.ascontiguousarray(rows, dtype=np.int64)
        if rows.size:
            chain.start_rows(self.sim(), tuple(control), rows)

    def step_restart(
        self, actions: Any, repeat: int = 1
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, FloatArray]:
        """A vector-env step in one compiled call: ``repeat`` periods, then auto-reset.

        Requires :attr:`can_restart`.  Rows whose episode ended start a new
        one (start state drawn from their generator, as :meth:`reset_rows`).
        Returns the observations after the resets (n, d) float32, rewards
        (n,) float32, done (n,), the rows that ended (k,), their last
        observations (k, d) and their episode ends (k, len(ENDED)), columns
        :data:`hppo.envs.stepping.ENDED`.
        """
        if not self.can_restart:
            raise RuntimeError(
                "step_restart needs a disturbance without reset/input/force/measurement hooks "
                "and one kind of bit generator; use step()"
            )
        draws = self._draws
        assert draws is not None  # can_restart checked it
        u = self.inputs(actions)
        return stepping.advance_restart(  # type: ignore[no-any-return]
            self._step_args(None), tuple(self.task.constants), tuple(self.state), u, repeat,
            draws.next_double, draws.states, OBS_BOUND,
        )  # fmt: skip

    def _step_args(self, w: FloatArray | None) -> tuple[Any, ...]:
        """The plant's step arguments under the disturbance, as a plain tuple for compiled code.

        Cached when nothing varies.
        """
        if w is None and self._fixed_args is not None:
            return self._fixed_args
        return self.plant.step_args(self.n, self.disturbance.params(), w).plain()

    def row_info(self, i: int) -> dict[str, Any]:
        """The per-step ``info`` of row ``i``: true state, verticality, applied input, time."""
        return self.infos()[i] if self.n == 1 else self.infos(np.array([i]))[0]

    def infos(self, rows: np.ndarray | None = None, full: bool = True) -> list[dict[str, Any]]:
        """``row_info`` of every row (or of ``rows``), computed batched.

        ``full=False``: only ``verticality``, a fraction of the cost for
        large batches.  Full: also ``state``, ``input``, ``time`` and
        ``max_verticality`` (the highest verticality of the episode so far).
        """
        vert = (self.vert if rows is None else self.vert[rows]).tolist()
        if not full:
            return [{"verticality": v} for v in vert]
        x = self.x if rows is None else self.x[rows]
        u = self.u if rows is None else self.u[rows]
        t = self.t if rows is None else self.t[rows]
        mv = self.max_vert if rows is None else self.max_vert[rows]
        xs = list(x.copy())
        return [
            {"state": s, "verticality": v, "input": uk, "time": tk, "max_verticality": m}
            for s, v, uk, tk, m in zip(xs, vert, u.tolist(), t.tolist(), mv.tolist())
        ]
