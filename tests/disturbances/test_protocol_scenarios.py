"""The robustness-protocol scenarios: torque noise, torque response, measurement delay,
torque pulses and a true plant with other parameters; per-row levels in one batch."""

from __future__ import annotations

import numpy as np
import pytest

from hppo.disturbances import (
    MeasurementDelay,
    Pulses,
    SensorNoise,
    TorqueNoise,
    TorqueResponse,
    TrueParams,
    make_disturbance,
)
from hppo.envs.rollout import evaluation_batch, seed_rows
from hppo.envs.tasks import TaskSpec
from hppo.plants import make_plant


def _rngs(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(seed + i) for i in range(n)]


def test_torque_noise_per_row_has_each_rows_spread_and_zero_is_exact() -> None:
    plant = make_plant("acrobot", "realaigym")
    levels = np.repeat([0.0, 0.3, 1.1], 3000)
    d = TorqueNoise(levels)
    d.bind(plant, levels.size)
    u = np.full((levels.size, 1), 0.7)
    out = d.actuate(u, _rngs(0, levels.size))[:, 0]
    by_level = out.reshape(3, 3000)
    np.testing.assert_array_equal(by_level[0], 0.7)  # no noise: the command itself
    np.testing.assert_allclose(by_level.std(axis=1)[1:], [0.3, 1.1], rtol=0.05)
    np.testing.assert_allclose(by_level.mean(axis=1)[1:], 0.7, atol=0.05)
    # row i of the batch is the same draw as a batch of that one level seeded alike
    single = TorqueNoise(1.1)
    single.bind(plant, 1)
    row = 6000 + 17
    assert single.actuate(np.array([[0.7]]), _rngs(row, 1))[0, 0] == out[row]


def test_torque_response_lags_overshoots_and_stays_within_the_limit() -> None:
    plant = make_plant("acrobot", "realaigym")  # |u| <= 6 N m
    d = TorqueResponse(np.array([1.0, 0.5, 0.1, 2.0]))
    d.bind(plant, 4)
    d.reset_rows(np.arange(4), np.zeros((4, 4)), _rngs(0, 4))
    seen = [d.actuate(np.full((4, 1), 4.0), _rngs(0, 4))[:, 0] for _ in range(3)]
    np.testing.assert_allclose(seen[0], [4.0, 2.0, 0.4, 6.0])  # k = 2 overshoots to 8: clipped
    np.testing.assert_allclose(seen[1], [4.0, 3.0, 0.76, 2.0 * 4 - 6.0])  # u_prev + k (u - u_prev)
    np.testing.assert_allclose(seen[2][:3], [4.0, 3.5, 0.4 + 0.9 * 0.76])
    d.reset_rows(np.array([1]), np.zeros((1, 4)), _rngs(0, 1))  # a new episode starts from 0
    assert d.actuate(np.full((4, 1), 4.0), _rngs(0, 4))[1, 0] == 2.0
    with pytest.raises(ValueError, match=r"torque_response.k must be finite and > 0"):
        TorqueResponse(0.0)


def _assert_whole_periods_late(plant, spec, d, n, periods):  # type: ignore[no-untyped-def]
    """Every row's measurement is the true state of its own ``d.steps`` periods ago."""
    batch = evaluation_batch(plant, spec, d, n)
    seed_rows(batch, 0, np.array([0.3, -0.2, 0.0, 0.0]))
    history = [batch.x.copy()]
    for k in range(periods):
        y = d.measure(batch.x, batch.rngs)
        for row, lag in enumerate(d.steps):
            np.testing.assert_array_equal(y[row], history[max(k - lag, 0)][row])
        batch.step(np.full((n, 1), 0.5))
        history.append(batch.x.copy())


def test_measurement_delay_reports_the_state_of_whole_periods_ago() -> None:
    plant = make_plant("acrobot", "realaigym")
    spec = TaskSpec(name="swingup_balance", duration=0.2, hold_window=0.2, start_spread=0.0)
    delays = np.array([0.0, 0.002, 0.01, 0.04])
    d = MeasurementDelay(delays)
    _assert_whole_periods_late(plant, spec, d, 4, 40)
    np.testing.assert_array_equal(d.steps, [0, 1, 5, 20])  # int(delay / dt), as RealAIGym
    rates_only = MeasurementDelay(0.01, channels="rates")
    batch = evaluation_batch(plant, spec, rates_only, 1)
    seed_rows(batch, 0, np.array([0.3, -0.2, 0.0, 0.0]))
    for _ in range(8):
        batch.step(np.full((1, 1), 0.5))
    y = rates_only.measure(batch.x, batch.rngs)
    np.testing.assert_array_equal(y[:, :2], batch.x[:, :2])
    assert not np.array_equal(y[:, 2:], batch.x[:, 2:])


def test_pulses_follow_the_published_profile_rules() -> None:
    plant = make_plant("acrobot", "realaigym")
    p = Pulses()  # 3 per joint, 1 s apart, sigma 0.05 .. 0.1 s, 0.5 .. 5 N m, in (0, 10 s)
    n = 400
    p.bind(plant, n)
    p.reset_rows(np.arange(n), np.zeros((n, 4)), _rngs(5, n))
    mu = np.sort(p.mu.reshape(n, -1), axis=1)
    assert np.all(mu[:, 0] >= 1.0) and np.all(np.diff(mu, axis=1) >= 1.0 - 1e-12)
    assert np.all(mu[:, -1] < 10.0)
    assert np.all((p.sigma >= 0.05) & (p.sigma <= 0.1))
    assert np.all((np.abs(p.amp) >= 0.5) & (np.abs(p.amp) <= 5.0))
    assert 0.4 < np.mean(p.amp > 0) < 0.6  # either sign
    # the force is the sum of the Gaussians; one pulse carries a sigma sqrt(2 pi) of impulse
    t = np.arange(0, 10, 0.002)
    w = np.stack([p.force(np.full(n, tk))[:3] for tk in t])  # (T, 3 rows, 2 joints)
    area = w.sum(axis=0) * 0.002
    expect = (p.amp * p.sigma * np.sqrt(2 * np.pi)).sum(axis=2)[:3]
    np.testing.assert_allclose(area, expect, rtol=1e-6)
    with pytest.raises(ValueError, match=r"need pulses.horizon > 7 s"):
        Pulses(horizon=5.0)


def test_true_params_change_only_the_simulated_plant_per_row() -> None:
    plant = make_plant("acrobot", "realaigym")
    d = TrueParams({"joint_friction_1": np.array([0.0, -0.1, 0.1]), "link_mass_2": 0.7})
    d.bind(plant, 3)
    p = d.params()
    np.testing.assert_array_equal(p.joint_friction_1, [0.0, -0.1, 0.1])
    assert plant.params.joint_friction_1 == 0.0  # the controller's model is untouched
    x = np.tile([0.4, 0.1, 1.0, -0.5], (3, 1))
    batched = plant.step(x, np.zeros((3, 1)), params=p)
    for i in range(3):
        one = plant.step(x[i : i + 1], np.zeros((1, 1)), params=p.row(i))
        np.testing.assert_array_equal(batched[i], one[0])
    bad = TrueParams({"link_massss": 1.0})
    with pytest.raises(ValueError, match=r"\['link_massss'\] are not acrobot parameters"):
        bad.bind(plant, 1)


def test_per_row_sensor_noise_on_the_rates_only_leaves_the_estimator_undesigned_for_it() -> None:
    plant = make_plant("acrobot", "realaigym")
    levels = np.repeat([0.0, 0.5], 2000)
    d = SensorNoise(angle_std=np.zeros(4000), rate_std=levels)
    d.bind(plant, 4000)
    y = d.measure(np.zeros((4000, 4)), _rngs(0, 4000))
    assert np.all(y[:, :2] == 0) and np.all(y[:2000, 2:] == 0)
    np.testing.assert_allclose(y[2000:, 2:].std(axis=0), 0.5, rtol=0.05)
    assert d.measurement_std() is None  # a test's noise level is not told to the estimator
    sub = d.measure(np.zeros((2, 4)), _rngs(0, 2), rows=np.array([0, 3999]))
    assert np.all(sub[0] == 0) and np.all(sub[1, 2:] != 0)


def test_new_scenarios_compose_from_the_command_line_names() -> None:
    for name in ("torque_noise", "torque_response", "measurement_delay", "pulses",
                 "true_params"):  # fmt: skip
        assert make_disturbance(name).name == name
    both = make_disturbance("combined", parts={"measurement_delay": {"delay": 0.004},
                                               "sensor_noise": {"rate_std": 0.1}})  # fmt: skip
    assert [p.name for p in both.parts] == ["measurement_delay", "sensor_noise"]
    with pytest.raises(ValueError, match="at most one scenario that changes the plant"):
        make_disturbance("combined", parts={"param_mismatch": {}, "true_params": {}})


def test_level_ranges_draw_each_episodes_level_from_its_own_generator() -> None:
    plant = make_plant("acrobot", "realaigym")  # dt 0.002 s
    n = 2000
    noise = TorqueNoise(std_range=[0.2, 1.1])
    response = TorqueResponse(k_range=[0.1, 2.0])
    delay = MeasurementDelay(delay_range=[0.0, 0.04])
    for d in (noise, response, delay):
        d.bind(plant, n)
        d.reset_rows(np.arange(n), np.zeros((n, 4)), _rngs(3, n))
    levels = (noise._std, response._k, delay.steps * plant.dt)
    for got, (lo, hi) in zip(levels, [(0.2, 1.1), (0.1, 2.0), (0.0, 0.04)]):
        assert got.min() >= lo - 1e-12 and got.max() <= hi + 1e-12
        assert got.max() - got.min() > 0.9 * (hi - lo)  # spread over the range, per row
    assert delay.steps.max() == 19 and delay._buf.shape[1] == 21  # room for the longest, 20
    # a level is one uniform draw of the row's generator at its episode start
    np.testing.assert_allclose(noise._std[7], 0.2 + 0.9 * np.random.default_rng(10).random())
    # a new episode in one row draws again there and leaves the other rows' levels alone
    before = noise._std.copy()
    noise.reset_rows(np.array([5]), np.zeros((1, 4)), _rngs(99, 1))
    assert noise._std[5] != before[5]
    np.testing.assert_array_equal(np.delete(noise._std, 5), np.delete(before, 5))
    # the delayed measurement follows each row's own drawn delay
    spec = TaskSpec(name="swingup_balance", duration=0.2, hold_window=0.2, start_spread=0.0)
    d = MeasurementDelay(delay_range=[0.0, 0.04])
    _assert_whole_periods_late(plant, spec, d, 8, 30)
    assert len(set(d.steps.tolist())) > 1
    assert d.describe()["delay_range"] == [0.0, 0.04]
    with pytest.raises(ValueError, match=r"low <= high"):
        TorqueNoise(std_range=[0.5, 0.1])
    with pytest.raises(ValueError, match=r"k_range must be finite"):
        TorqueResponse(k_range=[0.0, 1.0])
    with pytest.raises(ValueError, match=r"\[low, high\]"):
        MeasurementDelay(delay_range=[0.01])
