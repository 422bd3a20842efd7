r"""The whole control period of a batch, compiled: entered once per block of periods.

One call of :func:`run_block` runs up to ``periods`` control periods of every
live row of an :class:`~hppo.envs.core.EpisodeBatch` — the chain plant ->
sensor -> estimator -> switch rule -> controller, with every disturbance hook
— and stops a row where its episode ends.  The episode's resets, and the
policy evaluated outside (PPO, once per block: its action is held), stay in
Python.  Training (:class:`~hppo.envs.vector.BatchedVecEnv`,
:class:`~hppo.rl.hybrid_env.HybridVecEnv`: a block is one PPO decision, the
action repeat inside) and evaluation (:func:`hppo.envs.rollout.run_episodes`:
a block is a PPO decision, or a whole episode of a classical controller) run
through it.

Each row, each period (``k`` its control periods so far):

1. the input: the balancer's action if the row's mode is *balance* (plus what the
   rule's hand-over still carries, :func:`hppo.controllers.rules.carried`), else the
   primary law's (or the held action), ``u = a * limit``;
2. ``actuate``, ``force`` at ``t = k dt``, the plant's step and the task's
   reward and end (:func:`hppo.envs.stepping.period`), ``advanced``,
   ``measure`` (:mod:`hppo.disturbances.hooks`) and the estimator's update
   with the commanded ``u`` (:mod:`hppo.estimation.filtering`);
3. if the episode goes on, the *decision* for the next period from the
   controller's view of the estimate (its observation, float32, read back:
   :func:`hppo.plants.kernels.seen`): the switch rule's new mode, the active
   law's action (:mod:`hppo.controllers.laws`), a switch to the balancer's carried
   difference (the action applied minus the balancer's) and, when training the hybrid
   with shaping, the hand-over bonus (:mod:`hppo.rl.hybrid_env`).

That is the order of the Python path (``EpisodeBatch.step``, the hooks, the
estimator and ``controller.predict`` period by period), which stays as the
reference the tests hold this against (bit for bit) and as the path of
controllers, disturbances and estimators without a compiled form.  The
decision at an episode's start is :func:`start_rows`.  What acts in each row, a
controller's laws and rule, comes from :mod:`hppo.envs.plans`.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numba import njit

import hppo._numba_cache  # noqa: F401  (before the first njit: the cache's folder)
from hppo.controllers import laws, rules
from hppo.disturbances import hooks as hk
from hppo.envs.stepping import EpisodeState, period
from hppo.envs.tasks import TaskConstants, evaluate_row
from hppo.estimation import filtering
from hppo.plants import kernels
from hppo.types import FloatArray


class Sim(NamedTuple):
    """A batch's simulation as the compiled period reads it (plain tuples inside)."""

    step_args: tuple[Any, ...]
    task: tuple[Any, ...]
    state: tuple[Any, ...]
    hooks: tuple[Any, ...]
    filter: tuple[Any, ...]
    #: :class:`hppo.rng.Draws` as a plain tuple
    draws: tuple[Any, ...]
    #: observations are clipped to +-bound (:data:`hppo.envs.core.OBS_BOUND`)
    bound: float


class Block(NamedTuple):
    """What a block of periods did (:meth:`hppo.envs.core.EpisodeBatch.run_block`), per row."""

    #: how the row's episode ended in this block (False, False, running, False: it goes on)
    terminated: np.ndarray
    truncated: np.ndarray
    reason: np.ndarray
    success: np.ndarray
    #: the rewards, added to the ``acc`` given (shaping bonuses included)
    reward: FloatArray
    #: the shaping bonus of the block's last decision, not in ``reward``
    final_bonus: FloatArray


# ------------------------------------------------------------------------------ compiled


@njit(cache=True)
def _lookahead(
    bk: int, bg: FloatArray, bP: FloatArray, binteg: tuple[Any, ...], blim: float, H: int,
    kind: int, c: TaskConstants, s0: float, s1: float, s2: float, s3: float,
) -> float:  # fmt: skip  # pragma: no cover - compiled
    """Fraction of the second half of ``H`` periods in which the balancer alone holds the bar.

    The balancer (law ``bk``, gains ``bg``, its model ``bP`` and step ``binteg``), from the
    true state ``s`` (input saturated, undisturbed), holding the task's bar.
    """
    m = kernels.Integration(*binteg)
    held = 0.0
    for j in range(1, H + 1):
        u = kernels.clip(laws.control(bk, bg, bP, m.kind, blim, s0, s1, s2, s3), -blim, blim)
        s0, s1, s2, s3 = kernels.advance_forced(m, bP, 0, s0, s1, s2, s3, u, 0.0, 0.0)
        if j > H // 2:
            ok = evaluate_row(kind, c, s0, s1, s2, s3, 0.0).holding
            if ok and np.isfinite(s0) and np.isfinite(s1) and np.isfinite(s2) and np.isfinite(s3):
                held += 1.0
    return held / (H - H // 2)


@njit(cache=True, inline="always")
def _decide(
    pk: int, pg: FloatArray, pP: FloatArray, plim: float, bk: int, bg: FloatArray,
    bP: FloatArray, binteg: tuple[Any, ...], blim: float, rk: int, rg: FloatArray, rplant: int,
    mode: np.ndarray, n_switches: np.ndarray, first_switch: np.ndarray, updates: np.ndarray,
    a_primary: FloatArray, a_balancer: FloatArray, shaping: FloatArray,
    episode_bonus: FloatArray, i: int, kind: int, bound: float, c: TaskConstants,
    e: tuple[float, float, float, float], x: tuple[float, float, float, float], shape: bool,
) -> float:  # fmt: skip  # pragma: no cover - compiled
    """Row ``i``'s mode and next action from its estimate ``e``; returns a switch's bonus.

    The true state ``x`` is for the look-ahead; the bonus is the shaping bonus of a mode
    change (0 without shaping, or if not ``shape``: a switch at an episode's start earns
    nothing).  The arguments are the :class:`~hppo.envs.plans.Control`'s laws and arrays,
    taken apart (records of arrays cost a reference count update of each array per call;
    and no call may take more than 30 arguments, or Python passes them as ``*args``, which
    numba can neither inline nor call cheaply).
    """
    if rk == rules.NO_RULE and pk == laws.HELD:
        return 0.0  # nothing to decide: the held action acts
    v0, v1, v2, v3 = kernels.seen(kind, e[0], e[1], e[2], e[3], bound)
    change = 0
    if rk != rules.NO_RULE:
        now = mode[i]
        new = rules.rule_update(rk, rg, rplant, now, v0, v1, v2, v3)
        change = int(new) - int(now)
        if change > 0 and first_switch[i] < 0:
            first_switch[i] = updates[i]
        if change != 0:
            n_switches[i] += 1
        mode[i] = new
        updates[i] += 1
    if mode[i]:
        a_balancer[i] = laws.action(laws.control(bk, bg, bP, kind, blim, v0, v1, v2, v3), blim)
    elif pk != laws.HELD:
        a_primary[i] = laws.action(laws.control(pk, pg, pP, kind, plim, v0, v1, v2, v3), plim)
    bonus = 0.0
    if shape and shaping.shape[0] and change != 0:
        b = shaping[0]
        if change > 0:
            bonus = b * _lookahead(bk, bg, bP, binteg, blim, int(shaping[1]), kind, c, x[0], x[1],
                                   x[2], x[3])  # fmt: skip
        else:
            bonus = -b
        episode_bonus[i] += bonus
    return bonus


@njit(cache=True)
def start_rows(
    sim: tuple[Any, ...], control: tuple[Any, ...], rows: np.ndarray
) -> None:  # pragma: no cover - compiled
    """Rows ``rows`` start episodes: their modes reset and their first decision made.

    Modes reset (swing-up, no switches), and the first decision from their first estimate
    (:func:`_decide`).
    """
    step_args, task, state, _, filt, _, bound = sim
    m = kernels.Integration(*step_args[2])
    c, s = TaskConstants(*task), EpisodeState(*state)
    x = s.x
    fk, x_hat = filt[0], filt[1]
    primary, balancer, rule, mode, n_sw, first, upd, a_p, a_b, shaping, ep_bonus, carry = control
    pk, pg, pP, _, plim = primary
    bk, bg, bP, binteg, blim = balancer
    rk, rg, rplant, _ = rule
    for k in range(rows.shape[0]):
        i = rows[k]
        mode[i] = False
        n_sw[i] = 0
        first[i] = -1
        upd[i] = 0
        ep_bonus[i] = 0.0
        carry[i] = 0.0  # a switch at the start carries nothing: no action was applied yet
        est = x if fk == filtering.TRUE_STATE else x_hat
        e = (est[i, 0], est[i, 1], est[i, 2], est[i, 3])
        _decide(pk, pg, pP, plim, bk, bg, bP, binteg, blim, rk, rg, rplant, mode, n_sw, first,
                upd, a_p, a_b, shaping, ep_bonus, i, m.kind, bound, c, e,
                (x[i, 0], x[i, 1], x[i, 2], x[i, 3]), False)  # fmt: skip


@njit(cache=True)
def run_block(
    sim: tuple[Any, ...], control: tuple[Any, ...], held: FloatArray, periods: int,
    live: np.ndarray, acc: FloatArray, rec_x: FloatArray, rec_u: FloatArray,
    rec_mode: FloatArray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, FloatArray]:  # fmt: skip
    """Up to ``periods`` control periods of every ``live`` row (see the module docstring).

    ``held`` (n,): the held action of a ``HELD`` primary law.  Each period's reward
    (plus any shaping bonus) is added to ``acc`` (n,) in place, except the bonus of the
    block's last decision, returned apart (``final_bonus``: the vector env adds it after
    rounding the block's reward to float32, as the Python path does).  ``rec_x`` (n, K + 1,
    4), ``rec_u``, ``rec_mode`` (n, K + 1): the trajectory, written at each row's period
    index when not empty (sample ``k``: the state before period ``k``, its input and mode;
    the state an episode ends in at its length).

    Returns per row: terminated, truncated, end reason, success (of the period its episode
    ended in, in this block) and ``final_bonus``.  Every record is taken apart here, once
    per call (see :func:`_decide`).
    """
    step_args, task, state, hooks, filt, draws, bound = sim
    P, _, m = kernels.parts(step_args)
    c, s = TaskConstants(*task), EpisodeState(*state)
    x, t, steps, u_now, hold_ok, vert, max_vert = (
        s.x,
        s.t,
        s.steps,
        s.u,
        s.hold_ok,
        s.verticality,
        s.max_verticality,
    )
    h = hk.Hooks(*hooks)
    a_ops, act, a_buf, a_head, t_std, r_k, r_last = (
        h.actuate,
        h.actuator,
        h.actuator_buffer,
        h.actuator_head,
        h.torque_std,
        h.response_k,
        h.response_last,
    )
    imp, mu, sigma, amp, forces = h.impulse, h.pulse_mu, h.pulse_sigma, h.pulse_amp, h.has_forces
    m_ops, n_std, d_buf, d_at, d_steps, d_fresh, d_rates = (
        h.measure,
        h.noise_std,
        h.delay_buffer,
        h.delay_at,
        h.delay_steps,
        h.delay_fresh,
        h.delay_rates,
    )
    (fk, x_hat, f_lag, f_inputs, f_forces, gain, channels, angles, f_delays, f_scores,
     f_current, f_select, fP, finteg) = filt  # fmt: skip
    fm = kernels.Integration(*finteg)
    d_fn, u_fn, states = draws
    primary, balancer, rule, mode, n_sw, first, upd, a_p, a_b, shaping, ep_bonus, carry = control
    pk, pg, pP, _, plim = primary
    bk, bg, bP, binteg, blim = balancer
    rk, rg, rplant, factor = rule
    shaped = shaping.shape[0] > 0
    record = rec_x.shape[0] > 0
    actuated, delayed = a_ops.shape[0] > 0, d_buf.shape[0] > 0
    decides = not (rk == rules.NO_RULE and pk == laws.HELD)
    lim = c.input_limit
    n = x.shape[0]
    terminated = np.zeros(n, dtype=np.bool_)
    truncated = np.zeros(n, dtype=np.bool_)
    reason = np.zeros(n, dtype=np.int64)
    success = np.zeros(n, dtype=np.bool_)
    final_bonus = np.zeros(n)
    for i in range(n):
        if not live[i]:
            continue
        st = states[i] if states.shape[0] else 0
        s0, s1, s2, s3 = x[i, 0], x[i, 1], x[i, 2], x[i, 3]
        step, ok_so_far, mv, ui = steps[i], hold_ok[i], max_vert[i], u_now[i]
        for j in range(periods):
            if mode[i]:
                a = a_b[i]
                if factor != 0.0:  # the hand-over: what is still carried, shrinking
                    a = rules.carried(a, carry[i])
                    carry[i] *= factor
            elif pk == laws.HELD:
                a = held[i]
            else:
                a = a_p[i]
            if record:
                rec_x[i, step, 0], rec_x[i, step, 1] = s0, s1
                rec_x[i, step, 2], rec_x[i, step, 3] = s2, s3
                rec_mode[i, step] = 1.0 if mode[i] else 0.0
            u = u_cmd = a * lim
            if actuated:  # (passing the hooks' arrays costs time even when there is nothing to do)
                u = hk.actuate_row(a_ops, act, a_buf, a_head, t_std, r_k, r_last, i, u_cmd, lim,
                                   d_fn, u_fn, st)  # fmt: skip
            w0, w1 = hk.force_row(imp, mu, sigma, amp, i, step * m.dt) if forces else (0.0, 0.0)
            ui = kernels.clamp(u, lim)
            p = period(m, P, c, i, s0, s1, s2, s3, ui, step, ok_so_far, w0, w1)
            if record:
                rec_u[i, step] = ui
            s0, s1, s2, s3, step, ok_so_far = p.s0, p.s1, p.s2, p.s3, p.step, p.hold_ok
            mv = max(mv, p.verticality)
            vert[i] = p.verticality
            if delayed:
                hk.advanced_row(d_buf, d_at, d_fresh, i, s0, s1, s2, s3)
            if fk != filtering.TRUE_STATE:
                y0, y1, y2, y3 = hk.measure_row(m_ops, n_std, d_buf, d_at, d_steps, d_fresh,
                                                d_rates, i, s0, s1, s2, s3, d_fn, u_fn,
                                                st)  # fmt: skip
                filtering.update_row(fk, x_hat, f_lag, f_inputs, f_forces, gain, channels, angles,
                                     f_delays, f_scores, f_current, f_select, fP, fm, i, y0, y1,
                                     y2, y3, u_cmd)  # fmt: skip
            if p.terminated or p.truncated:
                acc[i] += p.reward
                terminated[i], truncated[i] = p.terminated, p.truncated
                reason[i], success[i] = p.reason, p.success
                if record:
                    rec_x[i, step, 0], rec_x[i, step, 1] = s0, s1
                    rec_x[i, step, 2], rec_x[i, step, 3] = s2, s3
                break
            xs = (s0, s1, s2, s3)
            e = xs if fk == filtering.TRUE_STATE else (x_hat[i, 0], x_hat[i, 1], x_hat[i, 2],
                                                       x_hat[i, 3])  # fmt: skip
            bonus = 0.0
            if decides:
                was = mode[i]
                bonus = _decide(pk, pg, pP, plim, bk, bg, bP, binteg, blim, rk, rg, rplant, mode,
                                n_sw, first, upd, a_p, a_b, shaping, ep_bonus, i, m.kind, bound,
                                c, e, xs, True)  # fmt: skip
                if factor != 0.0 and mode[i] and not was:  # a switch to the balancer
                    carry[i] = a - a_b[i]
            if not shaped:
                acc[i] += p.reward
            elif j == periods - 1:
                acc[i] += p.reward
                final_bonus[i] = bonus
            else:
                acc[i] += p.reward + bonus
        x[i, 0], x[i, 1], x[i, 2], x[i, 3] = s0, s1, s2, s3
        steps[i], t[i], u_now[i], hold_ok[i] = step, step * m.dt, ui, ok_so_far
        max_vert[i] = mv
    return terminated, truncated, reason, success, final_bonus
