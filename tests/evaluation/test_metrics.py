"""Per-episode metrics (hppo.evaluation.metrics) on hand-made records."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hppo.config.commands import register_configs
from hppo.evaluation import simulate as simulation
from hppo.evaluation.metrics import episode_metrics

register_configs()


def record(
    err_deg: Any,
    *,
    dt: float = 0.1,
    v: Any = None,
    u: Any = None,
    mode: Any = None,
    cart_x: Any = None,
    switched: bool = False,
    impulse: tuple[float, float] | None = None,
) -> simulation.EvalResult:
    """One episode of L = len(err_deg) - 1 steps, one angle, from hand-made samples."""
    e = np.deg2rad(np.asarray(err_deg, dtype=float))
    K = e.size
    L = K - 1
    uu = np.full(K, np.nan)
    if u is not None:
        uu[:L] = u
    return simulation.EvalResult(
        dt=dt,
        angle_errors=e.reshape(1, K, 1),
        verticality=np.asarray(np.cos(e) if v is None else v, dtype=float).reshape(1, K),
        u=uu.reshape(1, K),
        cart_x=None if cart_x is None else np.asarray(cart_x, dtype=float).reshape(1, K),
        mode=np.full((1, K), np.nan) if mode is None else np.asarray(mode, float).reshape(1, K),
        steps=np.array([L]),
        end_reason=np.array(["time_limit"]),
        success=np.array([True]),
        switched=switched,
        impulse=impulse,
    )


# -- metrics on hand-made records ------------------------------------------------------------


def test_rms_angle_error_whole_episode_and_after_swingup() -> None:
    errs = [1.0, 2.0, 3.0, 4.0]
    m = episode_metrics(record(errs), balanced_from="start").iloc[0]
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt(np.mean(np.square(errs))))
    # swing-up: first sample with |e| < 20 deg is k = 2 -> balanced part is (10, 4, 2)
    m = episode_metrics(record([170.0, 30.0, 10.0, 4.0, -2.0])).iloc[0]
    assert m["swingup_time_s"] == pytest.approx(0.2)
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt((100 + 16 + 4) / 3))
    assert np.isnan(m["switch_time_s"]) and m["n_switches"] == 0
    # never swung up: no balanced part
    m = episode_metrics(record([170.0, 150.0, 90.0])).iloc[0]
    assert np.isnan(m["swingup_time_s"]) and np.isnan(m["rms_angle_error_deg"])
    assert np.isnan(m["verticality_score"])


def test_late_max_error_is_over_the_second_half() -> None:
    # L = 6 steps: samples k >= 3 are the second half -> max(|-2|, 1, 0.5, 0.2) = 2
    m = episode_metrics(record([20.0, 9.0, 5.0, -2.0, 1.0, 0.5, 0.2])).iloc[0]
    assert m["late_max_error_deg"] == pytest.approx(2.0)


def test_switch_time_count_and_balanced_part_after_switch() -> None:
    r = record([50.0, 30.0, 6.0, 3.0, 1.0, 2.0], mode=[0, 0, 1, 0, 1, 1], switched=True)
    m = episode_metrics(r).iloc[0]
    assert m["switch_time_s"] == pytest.approx(0.2)
    assert m["n_switches"] == 3  # 0->1, 1->0, 0->1 among the inputs u_0..u_4
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt((36 + 9 + 1 + 4) / 4))
    v = np.cos(np.deg2rad([6.0, 3.0, 1.0, 2.0]))
    assert m["verticality_score"] == pytest.approx(v.mean())


def test_recovery_time_of_a_synthetic_step() -> None:
    # pulse over [0.2, 0.3) s, dt 0.1: first sample after it is k = 3
    errs = [0.1, 0.1, 0.1, 2.0, 1.0, 0.6, 0.4, 0.2, 0.1, 0.0]
    m = episode_metrics(record(errs, impulse=(0.2, 0.3))).iloc[0]
    assert m["recovery_steps"] == 3 and m["recovery_time_s"] == pytest.approx(0.3)
    # leaving the tolerance again later postpones recovery
    errs2 = [0.1, 0.1, 0.1, 2.0, 0.4, 0.4, 0.7, 0.2, 0.1, 0.0]
    assert episode_metrics(record(errs2, impulse=(0.2, 0.3)))["recovery_steps"][0] == 4
    # within tolerance right after the pulse: 0
    assert episode_metrics(record([0.1] * 6, impulse=(0.2, 0.3)))["recovery_steps"][0] == 0
    # never back within 0.5 deg, or no push at all: NaN
    never = [0.1, 0.1, 0.1, 2.0, 1.0, 1.0]
    assert np.isnan(episode_metrics(record(never, impulse=(0.2, 0.3)))["recovery_time_s"][0])
    assert np.isnan(episode_metrics(record(errs))["recovery_time_s"][0])
    # episode over before the pulse ended: NaN
    assert np.isnan(episode_metrics(record([0.1] * 3, impulse=(0.2, 0.5)))["recovery_steps"][0])


def test_longest_hold() -> None:
    # hold needs v > 0.9 and |e| < 2 deg: samples 1-3 (3) and 5-9 (5, broken at 4 by v)
    errs = [5.0, 1.0, 1.0, 1.0, 1.0, 0.5, 0.5, 0.5, 0.5, 0.5, 3.0]
    v = [1.0, 1.0, 1.0, 1.0, 0.8, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
    m = episode_metrics(record(errs, v=v)).iloc[0]
    assert m["longest_hold_s"] == pytest.approx(0.4)  # 5 samples span 4 dt
    assert episode_metrics(record([5.0, 5.0]))["longest_hold_s"][0] == 0.0


def test_effort_total_variation_and_cart_excursion() -> None:
    r = record([0.0] * 5, dt=0.5, u=[0.0, 1.0, -1.0, 1.0], cart_x=[0.0, 0.5, -1.5, 1.0, 0.2])
    m = episode_metrics(r).iloc[0]
    assert m["mean_abs_u"] == pytest.approx(0.75)
    assert m["rms_u"] == pytest.approx(np.sqrt(0.75))
    assert m["tv_u_per_s"] == pytest.approx((1 + 2 + 2) / (4 * 0.5))
    assert m["max_abs_x"] == pytest.approx(1.5)
    assert np.isnan(episode_metrics(record([0.0] * 3, u=[1.0, 1.0]))["max_abs_x"][0])


def test_samples_after_the_end_are_ignored() -> None:
    r = record([1.0, 1.0, 1.0, 9.0, 9.0], u=[1.0, 1.0, 5.0, 5.0])
    r.steps = np.array([2])  # ended after 2 steps: samples 0..2, inputs 0..1
    m = episode_metrics(r, balanced_from="start").iloc[0]
    assert m["rms_angle_error_deg"] == pytest.approx(1.0)
    assert m["mean_abs_u"] == pytest.approx(1.0) and m["tv_u_per_s"] == 0.0
    assert m["duration_s"] == pytest.approx(0.2)


# -- metrics by phase (the paper's "after switching", hold band, per-phase effort) ------------


def test_settled_and_whole_episode_angle_error() -> None:
    # switch at k = 2 (dt 0.5 s): balanced part k >= 2, settled part k >= 2 + 1 s / 0.5 = 4
    errs = [90.0, 40.0, 8.0, 4.0, 1.0, -1.0, 1.0]
    r = record(errs, dt=0.5, mode=[0, 0, 1, 1, 1, 1, 1], switched=True)
    m = episode_metrics(r, settle_time=1.0).iloc[0]
    assert m["rms_angle_error_deg"] == pytest.approx(np.sqrt((64 + 16 + 1 + 1 + 1) / 5))
    assert m["settled_rms_angle_error_deg"] == pytest.approx(1.0)
    assert m["episode_rms_angle_error_deg"] == pytest.approx(np.sqrt(np.mean(np.square(errs))))
    # the episode ends before the settled part starts: NaN
    short = record([90.0, 40.0, 8.0, 4.0], dt=0.5, mode=[0, 0, 1, 1], switched=True)
    assert np.isnan(episode_metrics(short, settle_time=1.0)["settled_rms_angle_error_deg"][0])


def test_recovery_into_the_hold_band_is_sooner_than_within_half_a_degree() -> None:
    # pulse over [0.2, 0.3) s: from k = 3; within 2 deg (the band) from k = 4, within
    # 0.5 deg from k = 6
    errs = [0.1, 0.1, 0.1, 3.0, 1.5, 1.0, 0.4, 0.2, 0.1, 0.0]
    m = episode_metrics(record(errs, impulse=(0.2, 0.3))).iloc[0]
    assert (m["hold_recovery_steps"], m["recovery_steps"]) == (1, 3)
    assert m["hold_recovery_time_s"] == pytest.approx(0.1)
    # leaving the band later postpones it; the verticality is part of the band
    v = np.cos(np.deg2rad(errs))
    v[7] = 0.5
    assert episode_metrics(record(errs, v=v, impulse=(0.2, 0.3)))["hold_recovery_steps"][0] == 5
    assert np.isnan(episode_metrics(record(errs))["hold_recovery_steps"][0])  # no push


def test_effort_and_chattering_per_phase() -> None:
    # switch at k = 2: swing-up inputs u_0, u_1; balanced inputs u_2 .. u_4 (L = 5)
    r = record([90.0, 30.0, 5.0, 1.0, 1.0, 1.0], dt=0.5, u=[4.0, -4.0, 1.0, -1.0, 1.0],
               mode=[0, 0, 1, 1, 1, 1], switched=True)  # fmt: skip
    m = episode_metrics(r).iloc[0]
    assert m["swingup_mean_abs_u"] == pytest.approx(4.0)
    assert m["swingup_tv_u_per_s"] == pytest.approx(8.0 / (2 * 0.5))  # the jump 4 -> -4
    assert m["balanced_mean_abs_u"] == pytest.approx(1.0)
    assert m["balanced_tv_u_per_s"] == pytest.approx(4.0 / (3 * 0.5))  # 1 -> -1 -> 1
    # the phases split the episode: the switch's jump (-4 -> 1) is in neither
    assert m["tv_u_per_s"] == pytest.approx((8 + 5 + 4) / (5 * 0.5))
    # the balance task has no swing-up part; an episode never balanced no balanced part
    b = episode_metrics(r, balanced_from="start").iloc[0]
    assert np.isnan(b["swingup_mean_abs_u"]) and b["balanced_mean_abs_u"] == pytest.approx(2.2)
    never = episode_metrics(record([170.0, 160.0, 150.0], u=[2.0, 2.0])).iloc[0]
    assert never["swingup_mean_abs_u"] == 2.0 and np.isnan(never["balanced_mean_abs_u"])


def test_verticality_within_steps_of_the_switch() -> None:
    v = [0.1, 0.5, 0.91, 0.95, 0.97, 0.99, 0.96, 0.99]
    r = record([0.0] * 8, v=v, mode=[0, 0, 1, 1, 1, 1, 1, 1], switched=True)
    m = episode_metrics(r, vertical_steps=2).iloc[0]
    assert m["early_verticality"] == pytest.approx(0.97)  # max over k = 2 .. 4
    assert m["steps_to_vertical"] == 3  # v_5 = 0.99 > 0.98, 3 samples after the switch
    m = episode_metrics(r, vertical_steps=3, vertical_bar=0.995).iloc[0]
    assert m["early_verticality"] == pytest.approx(0.99) and np.isnan(m["steps_to_vertical"])


def test_held_is_the_balance_tasks_fall_bar_over_the_hold_window() -> None:
    """held: no angle error >= angle_limit (12 deg) in the last hold_window seconds of an
    episode run to its end; errors of 5 deg there fail the 2 deg success bar, not held."""
    from dataclasses import replace

    from hppo.evaluation.metrics import held
    from hppo.task_spec import TaskSpec

    spec = TaskSpec(name="swingup_balance", duration=1.0, hold_window=0.5)  # 5 of 10 steps
    swing = [170.0, 90.0, 30.0, 13.0, 11.0]  # the swing-up, before the window
    assert held(record([*swing, 5.0, -5.0, 4.0, 6.0, -3.0, 5.0]), spec)[0]
    assert not held(record([*swing, 5.0, -5.0, 13.0, 6.0, -3.0, 5.0]), spec)[0]
    assert not held(record([*swing, 5.0, -5.0, 13.0, 6.0, 3.0, 5.0][:5] + [170.0] * 6), spec)[0]
    ended = record([*swing, 5.0, -5.0, 4.0, 6.0, -3.0, 5.0])
    ended = replace(ended, end_reason=np.array(["diverged"]))
    assert not held(ended, spec)[0]  # it did not run to its time limit
    balance = replace(record([1.0, 2.0]), success=np.array([False]))
    assert not held(balance, TaskSpec(name="balance"))[0]  # balance: its own success
