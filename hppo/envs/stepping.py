"""The compiled loops behind :class:`hppo.envs.core.EpisodeBatch`: one call per batch step.

:func:`advance_rows` is one control period of every row: the plant's
integration step (:func:`hppo.plants.kernels.advance`), the task's reward,
end reason and success check (:func:`hppo.envs.tasks.evaluate_row`), the
time limit and the bookkeeping of each episode.  :func:`advance_restart` does
the same for a whole vector-env step — ``repeat`` periods, then the copies
whose episode ended start a new one, drawing their start state from their own
generator, and every copy is observed — so that a step of a vector env
without a disturbance is one compiled call instead of a chain of numpy calls
(profiled: 78 us per step of 64 cart-poles, of which 5 us were physics;
now 19 us, about half of it this loop and half the per-copy info dicts and
call glue the SB3 VecEnv contract needs).

Start states are drawn as :meth:`hppo.envs.tasks.Task.initial_states` draws
them, ``rng.uniform(-spread, spread, size=4)``, through the generators' own
bit generators (NumPy's ``BitGenerator.ctypes`` interface: ``next_double``
called on each row's ``state_address``), so the numbers, and the generator
states after, are exactly those of the numpy call.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from hppo.envs.tasks import END_REASONS, TASKS, evaluate_row
from hppo.plants import kernels
from hppo.types import FloatArray

_NON_FINITE = END_REASONS.index("non_finite")
_TIME_LIMIT = END_REASONS.index("time_limit")
_SWUNG_UP = END_REASONS.index("swung_up")
_BALANCE, _SWINGUP_BALANCE = TASKS.index("balance"), TASKS.index("swingup_balance")
#: columns of the episode ends :func:`advance_restart` returns (truncated: by the time limit)
ENDED = ("truncated", "reason", "success", "x0", "x1", "x2", "x3", "input", "time",
         "verticality", "max_verticality")  # fmt: skip
ALL = np.zeros(0, dtype=np.bool_)  #: ``active`` meaning "every row"
_Restart = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, FloatArray]


@intrinsic
def next_double(typingctx: Any, fn: Any, state: Any) -> Any:  # pragma: no cover - compiled
    """``fn(state)`` for a C ``double (*fn)(void *)`` at address ``fn`` (int64 addresses).

    NumPy's ``BitGenerator.ctypes.next_double`` on ``state_address``: the
    generator's next double in [0, 1), advancing its state.  A raw call (a
    ctypes function argument would cost some 3 us of pointer unboxing per
    call).
    """
    sig = types.float64(types.int64, types.int64)

    def codegen(context: Any, builder: Any, signature: Any, args: Any) -> Any:
        void_p = ir.IntType(8).as_pointer()
        fnty = ir.FunctionType(ir.DoubleType(), [void_p])
        f = builder.inttoptr(args[0], fnty.as_pointer())
        return builder.call(f, [builder.inttoptr(args[1], void_p)])

    return sig, codegen


@njit(cache=True, inline="always")
def _period(
    kind: int, task: int, s0: float, s1: float, s2: float, s3: float, ui: float, P: FloatArray,
    row: int, w0: float, w1: float, dt: float, substeps: int, euler: bool,
    lim: tuple[bool, float, float], c: FloatArray, step: int, hold_ok: bool, max_steps: int,
    hold_from: float,
) -> tuple[float, float, float, float, int, bool, float, bool, bool, int, bool, float]:  # fmt: skip
    """One control period of one row: new state, step count, hold flag, and the task's verdict.

    Returns ``s0..s3, step, hold_ok, reward, terminated, truncated, reason,
    success, verticality``.  A step that is not finite keeps the state and
    ends the episode ``non_finite`` with reward 0.
    """
    a0, a1, a2, a3 = kernels.advance(
        kind, s0, s1, s2, s3, ui, P, row, w0, w1, dt, substeps, euler, lim[0], lim[1], lim[2]
    )
    finite = np.isfinite(a0) and np.isfinite(a1) and np.isfinite(a2) and np.isfinite(a3)
    if finite:
        s0, s1, s2, s3 = a0, a1, a2, a3
    step += 1
    r, why, holding, v = evaluate_row(kind, task, s0, s1, s2, s3, ui, c)
    if not finite or not np.isfinite(r):
        why, r = _NON_FINITE, 0.0
    te = why > 0
    tr = step >= max_steps and not te
    if tr:
        why = _TIME_LIMIT
    if task == _SWINGUP_BALANCE:
        hold_ok = hold_ok and (step * dt < hold_from - 1e-9 or holding)
        ok = tr and hold_ok
    elif task == _BALANCE:
        ok = tr
    else:
        ok = why == _SWUNG_UP
    return s0, s1, s2, s3, step, hold_ok, r, te, tr, why, ok, v


@njit(cache=True)
def advance_rows(
    kind: int, task: int, x: FloatArray, u_prev: FloatArray, u: FloatArray, active: np.ndarray,
    P: FloatArray, W: FloatArray, has_w: bool, dt: float, substeps: int, euler: bool,
    vlim: FloatArray, c: FloatArray, steps: np.ndarray, hold_ok: np.ndarray,
    vert_prev: FloatArray, max_vert: FloatArray, max_steps: int, hold_from: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, np.ndarray, np.ndarray, np.ndarray,
           np.ndarray]:  # fmt: skip  # pragma: no cover - compiled
    """One control period of every row (or, if ``active`` is not empty, of the active ones).

    Input ``u`` (n,) is clipped to the input limit ``c[1]`` (the task's
    constants, :attr:`hppo.envs.tasks.Task.constants`); ``P``, ``W``,
    ``has_w``, ``dt``, ``substeps``, ``euler``, ``vlim`` as
    :func:`hppo.plants.kernels.step`.  ``steps``, ``hold_ok`` and
    ``max_vert`` are updated in place.  Returns the new states, inputs and
    verticality (inactive rows keep theirs: ``x``, ``u_prev``,
    ``vert_prev``), then rewards, terminated, truncated, end reasons and
    is_success; inactive rows report reward 0 and no episode end.
    """
    n = x.shape[0]
    nx = x.copy()
    un = u_prev.copy()
    vert = vert_prev.copy()
    reward = np.zeros(n)
    terminated = np.zeros(n, dtype=np.bool_)
    truncated = np.zeros(n, dtype=np.bool_)
    reason = np.zeros(n, dtype=np.int64)
    success = np.zeros(n, dtype=np.bool_)
    per_row = P.shape[0] > 1
    lim = kernels.rate_limits(vlim)
    everyone = active.shape[0] == 0
    for i in range(n):
        if not (everyone or active[i]):
            continue
        ui = kernels.clamp(u[i], c[1])
        row = i if per_row else 0
        w0, w1 = (W[i, 0], W[i, 1]) if has_w else (0.0, 0.0)
        (nx[i, 0], nx[i, 1], nx[i, 2], nx[i, 3], steps[i], hold_ok[i], reward[i], terminated[i],
         truncated[i], reason[i], success[i], vert[i]) = _period(
            kind, task, x[i, 0], x[i, 1], x[i, 2], x[i, 3], ui, P, row, w0, w1, dt, substeps, euler,
            lim, c, steps[i], hold_ok[i], max_steps, hold_from,
        )  # fmt: skip
        un[i] = ui
        max_vert[i] = max(max_vert[i], vert[i])
    return nx, un, vert, reward, terminated, truncated, reason, success


@njit(cache=True)
def advance_restart(
    kind: int, task: int, x: FloatArray, u_now: FloatArray, u: FloatArray, P: FloatArray,
    W: FloatArray, has_w: bool, dt: float, substeps: int, euler: bool, vlim: FloatArray,
    c: FloatArray, steps: np.ndarray, t: FloatArray, hold_ok: np.ndarray, vert: FloatArray,
    max_vert: FloatArray, max_steps: int, hold_from: float, repeat: int, draw: int,
    states: np.ndarray, spread: float, start: FloatArray, bound: float,
) -> _Restart:  # fmt: skip  # pragma: no cover - compiled
    """A vector-env step of every row: ``repeat`` periods with ``u`` held, then auto-reset.

    A row whose episode ends inside the block stops there; its reward is the
    block's sum.  Every row's state arrays (``x, u_now, steps, t, hold_ok,
    vert, max_vert``) are updated in place; a row that ended records its
    last values, then starts again at ``start + U(-spread, spread)`` drawn
    by the C function at address ``draw`` on ``states[i]``, row ``i``'s bit
    generator (:func:`next_double`).

    Returns the observations after the resets (n, d) float32, rewards (n,)
    float32, done (n,), the rows that ended (k,), their last observations
    (k, d) float32, and their episode ends (k, 11), columns :data:`ENDED`.
    """
    n = x.shape[0]
    last = np.empty((n, 11))
    reward = np.empty(n, dtype=np.float32)
    done = np.zeros(n, dtype=np.bool_)
    per_row = P.shape[0] > 1
    lim = kernels.rate_limits(vlim)
    for i in range(n):
        ui = kernels.clamp(u[i], c[1])
        row = i if per_row else 0
        w0, w1 = (W[i, 0], W[i, 1]) if has_w else (0.0, 0.0)
        s0, s1, s2, s3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        step, ok_so_far, mv = steps[i], hold_ok[i], max_vert[i]
        total, te, tr, why, ok, v = 0.0, False, False, 0, False, vert[i]
        for _ in range(repeat):
            s0, s1, s2, s3, step, ok_so_far, r, te, tr, why, ok, v = _period(
                kind, task, s0, s1, s2, s3, ui, P, row, w0, w1, dt, substeps, euler, lim, c,
                step, ok_so_far, max_steps, hold_from,
            )  # fmt: skip
            total += r
            mv = max(mv, v)
            if te or tr:
                break
        reward[i] = total
        if te or tr:
            done[i] = True
            e = last[i]
            e[0], e[1], e[2], e[3], e[4], e[5], e[6] = tr, why, ok, s0, s1, s2, s3
            e[7], e[8], e[9], e[10] = ui, step * dt, v, mv
            s0, s1, s2, s3 = start[0], start[1], start[2], start[3]
            if spread > 0:  # start + rng.uniform(-spread, spread, size=4)
                s0 += _uniform(draw, states[i], spread)
                s1 += _uniform(draw, states[i], spread)
                s2 += _uniform(draw, states[i], spread)
                s3 += _uniform(draw, states[i], spread)
            s0, s1, s2, s3, v = _started(kind, s0, s1, s2, s3)
            step, ok_so_far, ui, mv = 0, True, 0.0, v
        x[i, 0], x[i, 1], x[i, 2], x[i, 3] = s0, s1, s2, s3
        u_now[i], steps[i], t[i], hold_ok[i] = ui, step, step * dt, ok_so_far
        vert[i], max_vert[i] = v, mv
    obs = kernels.observe(kind, x, bound)
    rows = np.flatnonzero(done)
    ended = np.empty((rows.size, 11))
    for k in range(rows.size):
        ended[k, :] = last[rows[k], :]
    return obs, reward, done, rows, kernels.observe(kind, ended[:, 3:7].copy(), bound), ended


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
    return s0, s1, s2, s3, kernels.errors_and_verticality(kind, s0, s1, s2, s3)[2]


@njit(cache=True)
def start_rows(
    kind: int, rows: np.ndarray, x0: FloatArray, x: FloatArray, t: FloatArray, steps: np.ndarray,
    u: FloatArray, hold_ok: np.ndarray, vert: FloatArray, max_vert: FloatArray,
) -> None:  # fmt: skip  # pragma: no cover - compiled
    """Rows ``rows`` start new episodes at ``x0`` (angles wrapped), in place."""
    for k in range(rows.shape[0]):
        i = rows[k]
        x[i, 0], x[i, 1], x[i, 2], x[i, 3], vert[i] = _started(
            kind, x0[k, 0], x0[k, 1], x0[k, 2], x0[k, 3]
        )
        t[i], steps[i], u[i], hold_ok[i], max_vert[i] = 0.0, 0, 0.0, True, vert[i]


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
