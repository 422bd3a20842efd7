r"""Per-episode metrics of a recorded evaluation, one row per episode.

:func:`episode_metrics` turns an :class:`~hppo.evaluation.simulate.EvalResult`
into the SPEC's metrics, made precise; :func:`trajectory_table` the recorded
episodes into a tidy per-step table.  Samples ``k = 0 .. L`` of an episode
of ``L`` steps (see :mod:`hppo.envs.rollout`), ``t_k = k dt``; ``e_{kj}``
the wrapped error of angle ``j`` from upright, ``v_k`` the verticality.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pandas as pd

from hppo.controllers.switching import PAPER_VERTICALITY
from hppo.envs.tasks import DIVERGENCE_BOUND
from hppo.evaluation.simulate import EvalResult
from hppo.task_spec import TaskSpec
from hppo.types import FloatArray

#: all |angle errors| below this count as swung up [deg]
SWINGUP_ANGLE = 20.0
#: recovery tolerance on every angle error after a push [deg]
RECOVERY_TOLERANCE = 0.5
#: a hold needs verticality above the paper's switch bar (0.9) ...
HOLD_VERTICALITY = PAPER_VERTICALITY
#: ... and every angle error below this [deg]
HOLD_ANGLE = 2.0
#: the settled part of the balanced part starts this long after it [s]
SETTLE_TIME = 2.0
#: the paper's acrobot bar after the switch: verticality above this ...
VERTICAL_BAR = 0.98
#: ... within this many samples of the start of the balanced part
VERTICAL_STEPS = 30
BALANCED_FROM = ("auto", "start", "switch", "swingup")


def _first_true(mask: np.ndarray) -> FloatArray:
    """Index of the first True per row, NaN if none, shape (n,)."""
    any_ = mask.any(axis=1)
    return np.where(any_, mask.argmax(axis=1), np.nan)


def _masked_mean(a: FloatArray, mask: np.ndarray) -> FloatArray:
    cnt = mask.sum(axis=1)
    tot = np.where(mask, a, 0.0).sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(cnt > 0, tot / np.maximum(cnt, 1), np.nan)  # type: ignore[no-any-return]


def _longest_run(c: np.ndarray) -> np.ndarray:
    """Length of the longest run of consecutive True per row, shape (n,)."""
    n, K = c.shape
    if K == 0:
        return np.zeros(n, dtype=np.int64)
    idx = np.arange(K)
    last_false = np.maximum.accumulate(np.where(~c, idx, -1), axis=1)
    return (idx - last_false).max(axis=1)  # type: ignore[no-any-return]


def _switching(result: EvalResult) -> tuple[FloatArray, FloatArray]:
    """First balancer sample and number of mode changes per episode (NaN, 0 if none)."""
    n, K = result.verticality.shape
    if not result.switched:
        return np.full(n, np.nan), np.zeros(n)
    k_idx = np.arange(K)[None, :]
    before_end = k_idx < np.asarray(result.steps)[:, None]
    mode = result.mode
    with np.errstate(invalid="ignore"):
        bal_mode = (mode >= 1) & result.valid & before_end
    m = np.where(np.isfinite(mode) & before_end, mode, np.nan)
    prev = np.concatenate([np.zeros((n, 1)), m[:, :-1]], axis=1)
    prev = np.where(np.isfinite(prev), prev, 0.0)
    changes = np.isfinite(m) & (m != prev)
    return _first_true(bal_mode), changes.sum(axis=1).astype(np.float64)


def _from(result: EvalResult, b: FloatArray) -> np.ndarray:
    """Mask of the valid samples ``k >= b`` of each episode (none where ``b`` is NaN)."""
    K = result.verticality.shape[1]
    k_idx = np.arange(K)[None, :]
    with np.errstate(invalid="ignore"):
        return result.valid & np.isfinite(b)[:, None] & (k_idx >= np.nan_to_num(b, nan=K)[:, None])  # type: ignore[no-any-return]


def _rms_deg(result: EvalResult, mask: np.ndarray) -> FloatArray:
    """RMS angle error [deg] over the samples of ``mask`` (every angle), NaN if none."""
    sq = np.where(mask[:, :, None], result.angle_errors, 0.0) ** 2
    cnt = mask.sum(axis=1) * result.angle_errors.shape[2]
    with np.errstate(invalid="ignore", divide="ignore"):
        rms = np.where(cnt > 0, np.sqrt(sq.sum(axis=(1, 2)) / np.maximum(cnt, 1)), np.nan)
    return np.rad2deg(rms)  # type: ignore[no-any-return]


def _balanced_part(result: EvalResult, b: FloatArray) -> tuple[FloatArray, FloatArray]:
    """RMS angle error [deg] and mean verticality over samples ``k >= b`` of each episode."""
    bal = _from(result, b)
    return _rms_deg(result, bal), _masked_mean(result.verticality, bal)


def _early_verticality(result: EvalResult, b: FloatArray, bar: float,
                       within: int) -> tuple[FloatArray, FloatArray]:  # fmt: skip
    """Max ``v_k`` over ``k = b .. b + within`` and the first ``k - b`` with ``v_k > bar``."""
    K = result.verticality.shape[1]
    k_idx = np.arange(K)[None, :]
    after = _from(result, b)
    with np.errstate(invalid="ignore"):
        window = after & (k_idx <= np.nan_to_num(b, nan=-1.0)[:, None] + within)
        v_max = np.where(window, result.verticality, -np.inf).max(axis=1)
        first = _first_true(after & (result.verticality > bar))
    return np.where(np.isfinite(v_max), v_max, np.nan), first - b  # type: ignore[return-value]


def _recovery(result: EvalResult, within: np.ndarray) -> FloatArray:
    """Steps from the end of the push until ``within`` (n, K) holds for good."""
    n, K = result.verticality.shape
    if result.impulse is None:
        return np.full(n, np.nan)
    valid, steps = result.valid, np.asarray(result.steps)
    p = math.ceil(result.impulse[1] / result.dt - 1e-9)
    ok = within | ~valid
    stays = np.flip(np.cumprod(np.flip(ok, axis=1), axis=1), axis=1).astype(bool)
    r = _first_true(stays & valid & (np.arange(K)[None, :] >= p))
    return np.where(steps >= p, r - p, np.nan)  # type: ignore[no-any-return]


def _effort(result: EvalResult, b: FloatArray | None = None, *, before: bool = False
            ) -> tuple[FloatArray, FloatArray, FloatArray]:  # fmt: skip
    """Mean |u|, RMS u and total variation of u per second over the inputs of a phase.

    The whole episode ``k = 0 .. L-1`` when ``b`` is None; else per episode the
    inputs ``k >= b`` (``k < b`` if ``before``), all of them ``before`` a NaN
    ``b`` (never balanced) and none after it.  The total variation counts the
    pairs ``(k, k + 1)`` both in the phase and is divided by the phase's
    duration (its inputs x dt).
    """
    steps = np.asarray(result.steps, dtype=np.int64)
    k_idx = np.arange(result.u.shape[1])[None, :]
    u_valid = k_idx < steps[:, None]
    if b is not None:
        with np.errstate(invalid="ignore"):
            bb = np.nan_to_num(b, nan=np.inf)[:, None]
            u_valid &= (k_idx < bb) if before else (k_idx >= bb)
    u = np.where(u_valid, result.u, 0.0)
    nu = u_valid.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_abs = np.where(nu > 0, np.abs(u).sum(axis=1) / np.maximum(nu, 1), np.nan)
        rms = np.where(nu > 0, np.sqrt((u**2).sum(axis=1) / np.maximum(nu, 1)), np.nan)
        du = np.abs(np.diff(u, axis=1)) * (u_valid[:, 1:] & u_valid[:, :-1])
        tv = np.where(nu > 0, du.sum(axis=1) / np.maximum(nu * result.dt, 1e-300), np.nan)
    return mean_abs, rms, tv


def episode_metrics(
    result: EvalResult,
    *,
    balanced_from: str = "auto",
    swingup_angle: float = SWINGUP_ANGLE,
    recovery_tolerance: float = RECOVERY_TOLERANCE,
    hold_verticality: float = HOLD_VERTICALITY,
    hold_angle: float = HOLD_ANGLE,
    settle_time: float = SETTLE_TIME,
    vertical_bar: float = VERTICAL_BAR,
    vertical_steps: int = VERTICAL_STEPS,
) -> pd.DataFrame:
    r"""One row per episode with the SPEC's metrics, made precise.

    Columns
    -------
    success : bool
        The task's ``is_success`` at the episode's end.
    end_reason : str
        ``time_limit``, ``angle_limit``, ``track_limit``, ``swung_up``, ``diverged``
        (:mod:`hppo.envs.tasks`; the metrics of a diverged episode are over its
        samples before the divergence).
    steps, duration_s
        ``L`` and ``L dt`` [s].
    swingup_time_s
        First ``t_k`` with every ``|e_kj| < swingup_angle`` (20 deg); NaN if never.
    switch_time_s, n_switches
        First ``t_k`` whose input came from the balancer (mode 1) and the
        number of mode changes in the episode, for switching controllers;
        NaN and 0 for the others.
    rms_angle_error_deg
        :math:`\sqrt{\mathrm{mean}_{k \ge b, j}\, e_{kj}^2}` over the
        *balanced part* ``k = b .. L``: ``b`` = the switch sample for switching
        controllers, the swing-up sample otherwise, 0 for the ``balance`` task
        (``balanced_from="start"``); NaN if there is no balanced part.  From the
        switch on, so the catch transient is in it.
    settled_rms_angle_error_deg
        The same over the *settled part* ``k >= b + settle_time / dt`` (2 s
        after the balanced part starts): the paper's "angle error after
        switching", which it does not define; NaN if the episode ends first.
    episode_rms_angle_error_deg
        The same over the whole episode ``k = 0 .. L``.
    late_max_error_deg
        Max ``|e_kj|`` over the second half of the episode, ``k >= L / 2``
        (after 5 s of a 10 s episode): how well it holds once settled.
    verticality_score
        Mean ``v_k`` over the balanced part.
    longest_hold_s
        ``(m - 1) dt`` for the longest run of ``m`` consecutive samples with
        ``v_k > hold_verticality`` (0.9) and every ``|e_kj| < hold_angle``
        (2 deg), the *hold band*; 0 if no sample qualifies.
    early_verticality
        Max ``v_k`` over ``k = b .. b + vertical_steps`` (30 samples after the
        balanced part starts); NaN if there is no balanced part.
    steps_to_vertical
        First ``k - b >= 0`` with ``v_k > vertical_bar`` (0.98); NaN if never.
    recovery_steps, recovery_time_s
        With a push only (NaN otherwise): ``r - p`` steps (times dt) where
        ``p`` is the first sample at or after the end of the pulse and ``r >= p``
        the first sample from which every ``|e_kj| < recovery_tolerance``
        (0.5 deg) holds until the episode's end; NaN if never (or the episode
        ended before the pulse did).
    hold_recovery_steps, hold_recovery_time_s
        The same with "every ``|e_kj| < recovery_tolerance``" replaced by
        "in the hold band" (``v_k > hold_verticality`` and every ``|e_kj| <
        hold_angle``).
    mean_abs_u, rms_u
        Mean ``|u_k|`` and RMS ``u_k`` over ``k = 0 .. L-1`` [N or N m].
    tv_u_per_s
        Total variation :math:`\sum_k |u_{k+1} - u_k|` divided by ``L dt``.
    swingup_mean_abs_u, swingup_tv_u_per_s
        Mean ``|u_k|`` and total variation per second (the pairs ``(k, k+1)``
        of the phase over its inputs x dt) over the *swing-up part*, the
        inputs ``k < b`` (the whole episode if ``b`` is NaN); NaN if empty
        (``balanced_from="start"``).
    balanced_mean_abs_u, balanced_tv_u_per_s
        The same over the balanced part's inputs ``k = b .. L-1``; NaN if none.
    max_abs_x
        Max ``|x_k|`` of the cart [m]; NaN for the acrobot.

    Parameters
    ----------
    result : EvalResult
    balanced_from : {"auto", "start", "switch", "swingup"}
        Where the balanced part starts: ``auto`` = ``switch`` for switching
        controllers, else ``swingup``; ``run_evaluate`` passes ``start`` for
        the ``balance`` task.
    swingup_angle, recovery_tolerance, hold_verticality, hold_angle : float
        The bars named above [deg, or 1 for verticality].
    settle_time : float
        Start of the settled part after the balanced part's [s].
    vertical_bar : float
    vertical_steps : int
        The bar of ``steps_to_vertical`` and the window of ``early_verticality``.
    """
    if balanced_from not in BALANCED_FROM:
        raise ValueError(
            f"balanced_from must be auto, start, switch or swingup, got {balanced_from!r}"
        )
    n, K = result.verticality.shape
    dt, valid = result.dt, result.valid
    steps = np.asarray(result.steps, dtype=np.int64)
    abs_deg = np.rad2deg(np.abs(result.angle_errors))  # (n, K, a), NaN after the end
    with np.errstate(invalid="ignore"):
        swing_k = _first_true(np.all(abs_deg < swingup_angle, axis=2) & valid)
    switch_k, n_switches = _switching(result)
    how = balanced_from
    if how == "auto":
        how = "switch" if result.switched else "swingup"
    b = {"start": np.zeros(n), "switch": switch_k, "swingup": swing_k}[how]
    rms_deg, v_score = _balanced_part(result, b)
    settled_rms = _rms_deg(result, _from(result, b + math.ceil(settle_time / dt - 1e-9)))
    episode_rms = _rms_deg(result, valid)
    early_v, to_vertical = _early_verticality(result, b, vertical_bar, vertical_steps)
    late = valid & (np.arange(K)[None, :] >= (steps / 2.0)[:, None])
    late_max = np.where(late[:, :, None], abs_deg, -np.inf).max(axis=(1, 2))
    with np.errstate(invalid="ignore"):
        hold = (result.verticality > hold_verticality) & np.all(abs_deg < hold_angle, axis=2)
    run = _longest_run(hold & valid)
    with np.errstate(invalid="ignore"):
        rec_steps = _recovery(result, np.all(abs_deg < recovery_tolerance, axis=2))
    hold_rec = _recovery(result, hold)
    mean_abs_u, rms_u, tv = _effort(result)
    swing_u, _, swing_tv = _effort(result, b, before=True)
    bal_u, _, bal_tv = _effort(result, b)
    if result.cart_x is not None:
        max_x = np.where(valid, np.abs(np.nan_to_num(result.cart_x)), 0.0).max(axis=1)
    else:
        max_x = np.full(n, np.nan)
    return pd.DataFrame(
        {
            "success": np.asarray(result.success, dtype=bool),
            "end_reason": np.asarray(result.end_reason, dtype=str),
            "steps": steps,
            "duration_s": steps * dt,
            "swingup_time_s": swing_k * dt,
            "switch_time_s": switch_k * dt,
            "n_switches": n_switches,
            "rms_angle_error_deg": rms_deg,
            "settled_rms_angle_error_deg": settled_rms,
            "episode_rms_angle_error_deg": episode_rms,
            "late_max_error_deg": np.where(np.isfinite(late_max), late_max, np.nan),
            "verticality_score": v_score,
            "longest_hold_s": np.where(run > 0, (run - 1) * dt, 0.0),
            "early_verticality": early_v,
            "steps_to_vertical": to_vertical,
            "recovery_steps": rec_steps,
            "recovery_time_s": rec_steps * dt,
            "hold_recovery_steps": hold_rec,
            "hold_recovery_time_s": hold_rec * dt,
            "mean_abs_u": mean_abs_u,
            "rms_u": rms_u,
            "tv_u_per_s": tv,
            "swingup_mean_abs_u": swing_u,
            "swingup_tv_u_per_s": swing_tv,
            "balanced_mean_abs_u": bal_u,
            "balanced_tv_u_per_s": bal_tv,
            "max_abs_x": max_x,
        }
    )


def held(result: EvalResult, spec: TaskSpec) -> np.ndarray:
    """Whether each episode held without a fall, by the ``balance`` task's bar.

    ``balance``: its success (no angle error above ``angle_limit``).  ``swingup_balance``:
    run to its time limit with every angle error below ``angle_limit`` (12 deg, not the
    2 deg of ``success_angle``) over the last ``hold_window`` seconds: the bar that
    compares a swing-up controller's hold with a balancer's under sensor noise, where the
    2 deg bar measures the noise floor of the angles, not a fall.  ``swingup``: its success.
    """
    success = np.asarray(result.success, dtype=bool)
    if spec.name != "swingup_balance":
        return success
    steps = np.asarray(result.steps, dtype=np.int64)
    K = result.angle_errors.shape[1]
    start = steps - round(spec.hold_window / result.dt)
    window = result.valid & (np.arange(K)[None, :] >= start[:, None])
    with np.errstate(invalid="ignore"):
        over = np.rad2deg(np.abs(result.angle_errors)).max(axis=2) >= spec.angle_limit
    ran = np.asarray(result.end_reason, dtype=str) == "time_limit"
    return ran & ~(over & window).any(axis=1)  # type: ignore[no-any-return]


def divergence_warning(end_reason: Any) -> str | None:
    """One line on the episodes whose state diverged (end reason ``diverged``), or None.

    >>> divergence_warning(["time_limit", "diverged", "angle_limit"]).split(";")[0]
    '1 of 3 episodes diverged (state not finite or beyond 1e+06)'
    >>> divergence_warning(["time_limit"]) is None
    True
    """
    reasons = np.asarray(end_reason, dtype=str)
    k = int(np.sum(reasons == "diverged"))
    if k == 0:
        return None
    return (f"{k} of {reasons.size} episodes diverged (state not finite or beyond "
            f"{DIVERGENCE_BOUND:g}); their metrics stop there: check the plant model, plant.dt "
            "and the disturbance")  # fmt: skip


def trajectory_table(result: EvalResult) -> pd.DataFrame:
    """Tidy per-step table of the recorded episodes.

    Columns ``episode, step, t``, the true state channels, angle errors [deg]
    (``<angle>_error_deg``), ``u``, ``verticality`` and ``mode``.
    """
    frames = []
    for i in range(result.states.shape[0]):
        L = int(result.steps[i])
        k = np.arange(L + 1)
        d: dict[str, Any] = {"episode": i, "step": k, "t": k * result.dt}
        for j, nm in enumerate(result.state_names):
            d[nm] = result.states[i, : L + 1, j]
        for j, nm in enumerate(result.angle_names):
            d[f"{nm}_error_deg"] = np.rad2deg(result.angle_errors[i, : L + 1, j])
        d["u"] = result.u[i, : L + 1]
        d["verticality"] = result.verticality[i, : L + 1]
        d["mode"] = result.mode[i, : L + 1]
        frames.append(pd.DataFrame(d))
    if not frames:
        cols = ["episode", "step", "t", *result.state_names]
        cols += [f"{a}_error_deg" for a in result.angle_names] + ["u", "verticality", "mode"]
        return pd.DataFrame(columns=cols)
    return pd.concat(frames, ignore_index=True)
