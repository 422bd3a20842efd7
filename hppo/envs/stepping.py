"""The compiled loops behind :class:`hppo.envs.core.EpisodeBatch`: one call per batch step.

:func:`advance_rows` is one control period of every row: the plant's
integration step (:func:`hppo.plants.kernels.advance`), the task's reward,
end reason and success check (:func:`hppo.envs.tasks.evaluate_row`), the
time limit and the bookkeeping of each episode.  :func:`advance_restart` does
the same for a whole vector-env step — ``repeat`` periods, then the copies
whose episode ended start a new one, drawing their start state from their own
generator, and every copy is observed — so that a step of a vector env
without a disturbance is one compiled call.

Each takes three records as plain tuples (see :mod:`hppo.plants.kernels`):
the plant's :class:`~hppo.plants.kernels.StepArgs`, the task's
:class:`~hppo.envs.tasks.TaskConstants` and the batch's
:class:`EpisodeState`, whose arrays are updated in place.  The episodes that
end in a vector-env step come back as rows of a matrix whose columns are the
fields of :class:`EpisodeEnd` (:data:`ENDED`).

Start states are drawn as :meth:`hppo.envs.tasks.Task.initial_states` draws
them, ``rng.uniform(-spread, spread, size=4)``, through the generators' own
bit generators (:mod:`hppo.rng`), so the numbers, and the generator states
after, are exactly those of the numpy call.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.envs.tasks import (
    BALANCE,
    DIVERGED,
    DIVERGENCE_BOUND,
    RUNNING,
    SWINGUP_BALANCE,
    SWUNG_UP,
    TIME_LIMIT,
    TaskConstants,
    evaluate_row,
)
from hppo.plants import kernels
from hppo.plants.kernels import Integration
from hppo.rng import next_double
from hppo.types import FloatArray


class EpisodeState(NamedTuple):
    """Every row's episode so far: (n, ...) arrays, updated in place by the compiled loops."""

    #: true states (n, 4)
    x: FloatArray
    #: time since the episode's start [s]
    t: FloatArray
    #: control periods since the episode's start
    steps: np.ndarray
    #: the input applied in the last period (clipped to the limit)
    u: FloatArray
    #: swingup_balance: every state of the success window so far met the bar
    hold_ok: np.ndarray
    verticality: FloatArray
    #: the episode's highest verticality so far
    max_verticality: FloatArray


class EpisodeEnd(NamedTuple):
    """One episode's end, as a row of the matrix :func:`advance_restart` returns (floats)."""

    #: 1 if ended by the time limit, else 0
    truncated: float
    #: index into END_REASONS
    reason: float
    #: 1 if the task's bar was met, else 0
    success: float
    #: the last true state
    x0: float
    x1: float
    x2: float
    x3: float
    input: float
    time: float
    verticality: float
    max_verticality: float


#: columns of the episode ends :func:`advance_restart` returns
ENDED: tuple[str, ...] = EpisodeEnd._fields
#: the columns of the last true state
END_STATE = slice(ENDED.index("x0"), ENDED.index("x3") + 1)
ALL = np.zeros(0, dtype=np.bool_)  #: ``active`` meaning "every row"
#: rewards, terminated, truncated, end reasons, is_success (n,) each
_Rows = tuple[FloatArray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
_Restart = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, FloatArray]


class _Period(NamedTuple):
    """One control period of one row: new state, step count, hold flag, the task's verdict."""

    s0: float
    s1: float
    s2: float
    s3: float
    step: int
    hold_ok: bool
    reward: float
    terminated: bool
    truncated: bool
    reason: int
    success: bool
    verticality: float


@njit(cache=True, inline="always")
def _arrays(
    s: EpisodeState,
) -> tuple[FloatArray, FloatArray, np.ndarray, FloatArray, np.ndarray, FloatArray, FloatArray]:
    """The state's arrays (x, t, steps, u, hold_ok, verticality, max_verticality), taken once.

    Reading a NamedTuple's array field is a new reference to it: inside the row
    loop every read would cost a reference count increment and decrement.
    """
    return s.x, s.t, s.steps, s.u, s.hold_ok, s.verticality, s.max_verticality


@njit(cache=True, inline="always")
def period(
    m: Integration, P: FloatArray, c: TaskConstants, i: int, s0: float, s1: float, s2: float,
    s3: float, ui: float, step: int, hold_ok: bool, w0: float, w1: float,
) -> _Period:  # fmt: skip
    """One control period of row ``i`` from state ``s0..s3`` with input ``ui``.

    The generalised forces ``(w0, w1)`` are held over it.

    A step to a state with a channel not within +-``DIVERGENCE_BOUND`` (NaN
    fails the comparison too) keeps the state and ends the episode
    ``diverged`` with reward 0.
    """
    n0, n1, n2, n3 = kernels.advance_forced(m, P, i, s0, s1, s2, s3, ui, w0, w1)
    b = DIVERGENCE_BOUND
    bounded = abs(n0) <= b and abs(n1) <= b and abs(n2) <= b and abs(n3) <= b
    if bounded:
        s0, s1, s2, s3 = n0, n1, n2, n3
    step += 1
    ev = evaluate_row(m.kind, c, s0, s1, s2, s3, ui)
    r, why = ev.reward, ev.reason
    if not bounded or not np.isfinite(r):
        why, r = DIVERGED, 0.0
    te = why != RUNNING
    tr = step >= c.max_steps and not te
    if tr:
        why = TIME_LIMIT
    if c.task == SWINGUP_BALANCE:
        hold_ok = hold_ok and (step * m.dt < c.hold_from - 1e-9 or ev.holding)
        ok = tr and hold_ok
    elif c.task == BALANCE:
        ok = tr
    else:
        ok = why == SWUNG_UP
    return _Period(
        s0=s0, s1=s1, s2=s2, s3=s3, step=step, hold_ok=hold_ok, reward=r, terminated=te,
        truncated=tr, reason=why, success=ok, verticality=ev.verticality,
    )  # fmt: skip


@njit(cache=True)
def advance_rows(
    step_args: tuple[Any, ...], task: tuple[Any, ...], state: tuple[Any, ...], u: FloatArray,
    active: np.ndarray,
) -> _Rows:  # fmt: skip  # pragma: no cover - compiled
    """One control period of every row (or, if ``active`` is not empty, of the active ones).

    ``step_args``, ``task``, ``state``: :meth:`~hppo.plants.kernels.StepArgs.plain`,
    a :class:`~hppo.envs.tasks.TaskConstants` and an :class:`EpisodeState`, as
    plain tuples.  Input
    ``u`` (n,) is clipped to the task's input limit.  The state is updated in
    place (inactive rows keep theirs).  Returns rewards, terminated,
    truncated, end reasons and is_success; inactive rows report reward 0 and
    no episode end.
    """
    (P, W, m), c, s = kernels.parts(step_args), TaskConstants(*task), EpisodeState(*state)
    n = s.x.shape[0]
    reward = np.zeros(n)
    terminated = np.zeros(n, dtype=np.bool_)
    truncated = np.zeros(n, dtype=np.bool_)
    reason = np.zeros(n, dtype=np.int64)
    success = np.zeros(n, dtype=np.bool_)
    everyone = active.shape[0] == 0
    x, t, steps, u_now, hold_ok, vert, max_vert = _arrays(s)
    for i in range(n):
        if not (everyone or active[i]):
            continue
        ui = kernels.clamp(u[i], c.input_limit)
        w0 = W[i, 0] if m.has_forces else 0.0
        w1 = W[i, 1] if m.has_forces else 0.0
        p = period(m, P, c, i, x[i, 0], x[i, 1], x[i, 2], x[i, 3], ui, steps[i], hold_ok[i],
                   w0, w1)  # fmt: skip
        x[i, 0], x[i, 1], x[i, 2], x[i, 3] = p.s0, p.s1, p.s2, p.s3
        steps[i], t[i], u_now[i], hold_ok[i] = p.step, p.step * m.dt, ui, p.hold_ok
        vert[i] = p.verticality
        max_vert[i] = max(max_vert[i], p.verticality)
        reward[i], terminated[i], truncated[i] = p.reward, p.terminated, p.truncated
        reason[i], success[i] = p.reason, p.success
    return reward, terminated, truncated, reason, success


@njit(cache=True)
def advance_restart(
    step_args: tuple[Any, ...], task: tuple[Any, ...], state: tuple[Any, ...], u: FloatArray,
    repeat: int, draw: int, rng_states: np.ndarray, bound: float,
) -> _Restart:  # fmt: skip  # pragma: no cover - compiled
    """A vector-env step of every row: ``repeat`` periods with ``u`` held, then auto-reset.

    Records as :func:`advance_rows`.  A row whose episode ends inside the
    block stops there; its reward is the block's sum.  A row that ended
    records its last values, then starts again at ``start + U(-spread,
    spread)`` drawn by the C function at address ``draw`` on
    ``rng_states[i]``, row ``i``'s bit generator (:func:`next_double`).
    Observations are clipped to +-``bound``.

    Returns the observations after the resets (n, d) float32, rewards (n,)
    float32, done (n,), the rows that ended (k,), their last observations
    (k, d) float32, and their episode ends (k, len(ENDED)), columns
    :data:`ENDED`.
    """
    (P, _, m), c, s = kernels.parts(step_args), TaskConstants(*task), EpisodeState(*state)
    x, t, steps, u_now, hold_ok, vert, max_vert = _arrays(s)
    n = x.shape[0]
    last = np.empty((n, len(ENDED)))
    reward = np.empty(n, dtype=np.float32)
    done = np.zeros(n, dtype=np.bool_)
    for i in range(n):
        ui = kernels.clamp(u[i], c.input_limit)
        s0, s1, s2, s3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        step, ok_so_far, mv = steps[i], hold_ok[i], max_vert[i]
        total, te, tr, why, ok, v = 0.0, False, False, RUNNING, False, vert[i]
        for _ in range(repeat):
            p = period(m, P, c, i, s0, s1, s2, s3, ui, step, ok_so_far, 0.0, 0.0)
            s0, s1, s2, s3, step, ok_so_far = p.s0, p.s1, p.s2, p.s3, p.step, p.hold_ok
            te, tr, why, ok, v = p.terminated, p.truncated, p.reason, p.success, p.verticality
            total += p.reward
            mv = max(mv, v)
            if te or tr:
                break
        reward[i] = total
        if te or tr:
            done[i] = True
            end = EpisodeEnd(
                truncated=1.0 if tr else 0.0, reason=float(why), success=1.0 if ok else 0.0,
                x0=s0, x1=s1, x2=s2, x3=s3, input=ui, time=step * m.dt, verticality=v,
                max_verticality=mv,
            )  # fmt: skip
            for j in range(len(end)):
                last[i, j] = end[j]
            s0, s1, s2, s3 = c.start
            if c.start_spread > 0:  # start + rng.uniform(-spread, spread, size=4)
                s0 += _uniform(draw, rng_states[i], c.start_spread)
                s1 += _uniform(draw, rng_states[i], c.start_spread)
                s2 += _uniform(draw, rng_states[i], c.start_spread)
                s3 += _uniform(draw, rng_states[i], c.start_spread)
            s0, s1, s2, s3, v = _started(m.kind, s0, s1, s2, s3)
            step, ok_so_far, ui, mv = 0, True, 0.0, v
        x[i, 0], x[i, 1], x[i, 2], x[i, 3] = s0, s1, s2, s3
        u_now[i], steps[i], t[i], hold_ok[i] = ui, step, step * m.dt, ok_so_far
        vert[i], max_vert[i] = v, mv
    obs = kernels.observe(m.kind, x, bound)
    rows = np.flatnonzero(done)
    ended = np.empty((rows.size, len(ENDED)))
    for k in range(rows.size):
        ended[k, :] = last[rows[k], :]
    end_obs = kernels.observe(m.kind, ended[:, END_STATE].copy(), bound)
    return obs, reward, done, rows, end_obs, ended


@njit(cache=True, inline="always")
def _uniform(draw: int, state: int, spread: float) -> float:  # pragma: no cover - compiled
    """``rng.uniform(-spread, spread)``: numpy's ``low + (high - low) * next_double``."""
    return -spread + 2.0 * spread * next_double(draw, state)  # type: ignore[call-arg]


@njit(cache=True, inline="always")
def _started(
    kind: int, s0: float, s1: float, s2: float, s3: float
) -> tuple[float, float, float, float, float]:  # pragma: no cover - compiled
    """An episode's start state with its angles wrapped to (-pi, pi], and its verticality."""
    if kind == kernels.CARTPOLE:
        s2 = kernels.wrap(s2)
    else:
        s0, s1 = kernels.wrap(s0), kernels.wrap(s1)
    _, _, verticality = kernels.errors_and_verticality(kind, s0, s1, s2, s3)
    return s0, s1, s2, s3, verticality


@njit(cache=True)
def start_rows(
    kind: int, rows: np.ndarray, x0: FloatArray, state: tuple[Any, ...]
) -> None:  # pragma: no cover - compiled
    """Rows ``rows`` start new episodes at ``x0`` (angles wrapped).

    In ``state`` (an :class:`EpisodeState`), in place.
    """
    s = EpisodeState(*state)
    for k in range(rows.shape[0]):
        i = rows[k]
        s0, s1, s2, s3, v = _started(kind, x0[k, 0], x0[k, 1], x0[k, 2], x0[k, 3])
        s.x[i, 0], s.x[i, 1], s.x[i, 2], s.x[i, 3] = s0, s1, s2, s3
        s.t[i], s.steps[i], s.u[i], s.hold_ok[i] = 0.0, 0, 0.0, True
        s.verticality[i], s.max_verticality[i] = v, v


@njit(cache=True)
def discrete_inputs(
    idx: np.ndarray, table: FloatArray
) -> tuple[FloatArray, bool]:  # pragma: no cover
    """``table[idx]``, and whether every index was in range."""
    out = np.empty(idx.shape[0])
    for i in range(idx.shape[0]):
        k = idx[i]
        if k < 0 or k >= table.shape[0]:
            return out, False
        out[i] = table[k]
    return out, True
