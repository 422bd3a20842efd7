"""The Kalman filter: design, estimation quality, wrapped angles, batching, and the chain."""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np
import pytest

from hppo.config.controllers import build_balancer
from hppo.controllers.linear import c2d, kalman_design
from hppo.disturbances import make_disturbance
from hppo.disturbances.sensor import default_sensor_std, sensor_stds
from hppo.envs.tasks import TaskSpec
from hppo.estimation import KalmanFilter, make_estimator
from hppo.estimation.analysis import estimator_report
from hppo.evaluation.simulate import simulate
from hppo.plants import make_plant
from hppo.plants.base import wrap_angle


def _run(plant_name: str, x0: np.ndarray, steps: int, std: np.ndarray, seed: int = 0,
         measured: str = "positions") -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """True states, noisy measurements and estimates of an unforced run of the nominal plant."""
    plant = make_plant(plant_name)
    kf = KalmanFilter(measured=measured)
    n = x0.shape[0]
    kf.bind(plant, n, std)
    rng = np.random.default_rng(seed)
    x = x0.copy()
    u = np.zeros(n)
    xs, ys, es = [], [], []
    angles = list(plant.angle_index)

    def measure(x: np.ndarray) -> np.ndarray:  # an encoder reads angles modulo 2 pi
        y = x + rng.standard_normal(x.shape) * std
        y[:, angles] = wrap_angle(y[:, angles])
        return y

    y = measure(x)
    kf.reset_rows(np.arange(n), y)
    for _ in range(steps):
        x = plant.step(x, u.reshape(-1, 1))
        y = measure(x)
        kf.update(np.arange(n), y, u)
        xs.append(x)
        ys.append(y)
        es.append(kf.estimate())
    return np.array(xs), np.array(ys), np.array(es)


def test_current_gain_is_python_controls_predictor_gain_mapped_back() -> None:
    # dlqe returns the predictor gain L = A P C'(C P C' + R)^-1; ours is M = P C'(...)^-1
    plant = make_plant("acrobot")
    A, B = plant.linearize("upright")
    Ad, _ = c2d(A, B, plant.dt)
    G = c2d(A, np.eye(4)[:, [2, 3]], plant.dt)[1]
    C = np.eye(4)[[0, 1]]
    Q, R = np.eye(2), np.diag([1e-6, 1e-6])
    M, _, poles = kalman_design(Ad, G, C, Q, R)
    L, _, _ = ct.dlqe(Ad, G, C, Q, R)
    np.testing.assert_allclose(Ad @ M, L, rtol=1e-9, atol=1e-12)
    est = np.linalg.eigvals((np.eye(4) - M @ C) @ Ad)
    np.testing.assert_allclose(np.sort(np.abs(poles)), np.sort(np.abs(est)))
    assert np.all(np.abs(poles) < 1)


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot"])
def test_rates_are_estimated_from_positions_better_than_finite_differences(
    plant_name: str,
) -> None:
    plant = make_plant(plant_name)
    std = default_sensor_std(plant)
    rng = np.random.default_rng(3)
    x0 = plant.upright + rng.uniform(-0.02, 0.02, (64, 4))
    xs, ys, es = _run(plant_name, x0, 60, std)
    rates = list(plant.rate_index)
    err = es[20:, :, rates] - xs[20:, :, rates]  # after the filter's transient
    raw = ys[20:, :, rates] - xs[20:, :, rates]  # a rate sensor at the encoder level
    assert np.sqrt(np.mean(err**2)) < 0.5 * np.sqrt(np.mean(raw**2))


def test_noise_free_angles_give_the_true_rates_after_a_transient() -> None:
    plant = make_plant("acrobot")
    x0 = np.array([[np.pi - 0.05, 0.03, 0.4, -0.3]])
    xs, _, es = _run("acrobot", x0, 80, np.zeros(4))
    np.testing.assert_allclose(es[-1], xs[-1], atol=1e-3)
    assert np.abs(es[0, 0, 2:] - xs[0, 0, 2:]).max() > 0.01  # it did start wrong (rates = 0)
    assert plant.n_state == 4


def test_an_angle_crossing_pi_does_not_jump_the_estimate() -> None:
    # upright acrobot link 1 at pi: measurements wrap between -pi and +pi
    x0 = np.array([[np.pi - 1e-4, 0.0, 0.005, 0.0]])
    xs, ys, es = _run("acrobot", x0, 30, np.array([1e-3, 1e-3, 0.0, 0.0]))
    assert np.ptp(np.sign(ys[:, 0, 0])) == 2  # the measurement did wrap
    d = np.angle(np.exp(1j * (es[:, 0, 0] - xs[:, 0, 0])))
    assert np.abs(d).max() < 0.01
    assert np.abs(es[5:, 0, 2] - xs[5:, 0, 2]).max() < 0.2  # the rate is not thrown by 2 pi


def test_rows_equal_single_row_runs() -> None:
    plant = make_plant("cartpole")
    x0 = plant.upright + np.random.default_rng(1).uniform(-0.05, 0.05, (3, 4))
    std = default_sensor_std(plant)
    kf = KalmanFilter()
    kf.bind(plant, 3, std)
    singles = [KalmanFilter() for _ in range(3)]
    for i, s in enumerate(singles):
        s.bind(plant, 1, std)
        s.reset_rows(np.array([0]), x0[i : i + 1])
    kf.reset_rows(np.arange(3), x0)
    y = x0.copy()
    for k in range(10):
        y = plant.step(y, np.zeros((3, 1))) + 1e-3 * k
        u = np.array([0.5, -1.0, 2.0])
        kf.update(np.arange(3), y, u)
        for i, s in enumerate(singles):
            s.update(np.array([0]), y[i : i + 1], u[i : i + 1])
    np.testing.assert_allclose(kf.estimate(), np.vstack([s.estimate() for s in singles]),
                               rtol=0, atol=1e-13)  # fmt: skip


def test_a_filter_told_the_delay_tracks_the_present_state() -> None:
    """Measurements 10 periods late (noise free): the filter that assumes the delay tells the
    state now, nearly; the one that does not tells the state 10 periods ago."""
    plant = make_plant("acrobot", "realaigym")
    D, n = 10, 2
    x = np.array([[np.pi - 0.05, 0.03, 0.4, -0.3], [np.pi + 0.02, -0.04, -0.2, 0.5]])
    filters = {d: KalmanFilter(delay=d * plant.dt) for d in (0, D)}
    for kf in filters.values():
        kf.bind(plant, n, np.full(4, 1e-4))
        kf.reset_rows(np.arange(n), x)
    assert filters[D].delay_steps == D and filters[0].delay_steps == 0
    past = [x.copy()] * (D + 1)
    err = {0: [], D: []}
    for k in range(300):
        u = 0.3 * np.sin(0.05 * k) * np.ones(n)
        x = plant.step(x, u.reshape(-1, 1))
        past = [*past[1:], x.copy()]
        for d, kf in filters.items():
            kf.update(np.arange(n), past[0], u)  # the state D periods ago
            if k > 150:
                err[d].append(np.abs(kf.estimate() - x).max())
    assert max(err[D]) < 1e-3 < min(err[0]), (max(err[D]), min(err[0]))
    assert filters[D].describe()["delay"] == pytest.approx(D * plant.dt)
    assert "delay" not in filters[0].describe()  # as before: a filter without one


def _late(kf: KalmanFilter, plant: Any, x: np.ndarray, late: int, periods: int,
          std: float = 1e-4, seed: int = 0) -> tuple[list[Any], list[Any]]:  # fmt: skip
    """Feed ``kf`` (bound) the angles of a run swung by a sine torque (1 Hz, 1.3 Hz on a
    second row) ``late`` periods late, noise ``std``; the true states and the filter's told
    members, period by period."""
    rng = np.random.default_rng(seed)
    n = len(x)
    kf.reset_rows(np.arange(n), x)
    past = [x.copy()] * (late + 1)
    states, told = [], []
    for k in range(periods):
        u = 2.0 * np.sin(2 * np.pi * k * plant.dt * np.array([1.0, 1.3])[:n])
        x = plant.step(x, u.reshape(-1, 1))
        past = [*past[1:], x.copy()]
        kf.update(np.arange(n), past[0] + std * rng.standard_normal(x.shape), u)
        states.append(x)
        told.append(kf.current.copy())
    return states, told


def test_a_bank_tells_the_member_of_the_delay_it_meets_and_tracks_the_present_state() -> None:
    """A bank of four assumed delays, measurements 0, 10 or 15 periods late: within 100
    periods of a swing it tells the member of the true delay, moving only towards it (no
    back and forth), and that member's estimate is the state now, exactly the single
    filter's told that delay."""
    plant = make_plant("acrobot", "realaigym")
    x0 = np.tile(plant.hanging, (2, 1)) + np.array([[0.1, -0.1, 0.0, 0.0], [-0.05, 0.1, 0.0, 0.0]])
    for late, member in ((10, 2), (0, 0), (15, 3)):
        kf = KalmanFilter(delays=[d * plant.dt for d in (0, 5, 10, 15)])
        kf.bind(plant, 2, np.full(4, 1e-4))
        states, told = _late(kf, plant, x0.copy(), late, 500)
        path = np.array(told)
        assert np.all(path[100:] == member), (late, path[100:].min(), path[100:].max())
        assert np.all(np.diff(path, axis=0) >= 0)  # only towards the true delay
        single = KalmanFilter(delay=late * plant.dt)
        single.bind(plant, 2, np.full(4, 1e-4))
        _late(single, plant, x0.copy(), late, 500)
        np.testing.assert_array_equal(kf.estimate(), single.estimate())  # its member, exactly
        assert np.abs(kf.estimate() - states[-1]).max() < 1e-2
    assert kf.describe()["delay"] == pytest.approx([0.0, 0.01, 0.02, 0.03])
    assert kf.describe()["delay_memory"] == 2.0 and kf.describe()["delay_switch"] == 0.5


def test_a_bank_of_one_delay_is_the_single_filter_bit_for_bit() -> None:
    plant = make_plant("pendubot", "realaigym")
    x0 = plant.hanging + np.array([[0.3, -0.2, 0.0, 0.0]])
    out = []
    for kw in ({"delay": 0.01}, {"delays": [0.01]}):
        kf = KalmanFilter(disturbance_std=3.0, **kw)  # type: ignore[arg-type]
        kf.bind(plant, 1, np.full(4, 1e-3))
        _late(kf, plant, x0.copy(), 3, 200, std=1e-3)
        out.append((kf.estimate(), kf.forces.copy()))
    for a, b in zip(*out):
        np.testing.assert_array_equal(a, b)


def _forced(plant_name: str, w: np.ndarray, delay: int, **kw: float | str) -> tuple[Any, ...]:
    """Constant generalised forces ``w`` the model lacks, from hanging, noise-free angles
    ``delay`` periods late: the filters' final estimates, their forces and the true state."""
    plant = make_plant(plant_name, "realaigym" if plant_name != "cartpole" else None)
    x = np.tile(plant.hanging, (1, 1)) + np.array([[0.1, -0.1, 0.0, 0.0]])
    kf = KalmanFilter(delay=delay * plant.dt, **kw)  # type: ignore[arg-type]
    kf.bind(plant, 1, np.array([1e-4, 1e-4, 1e-4, 1e-4]))
    kf.reset_rows(np.array([0]), x)
    past = [x.copy()] * (delay + 1)
    for k in range(1500):
        u = np.array([0.2 * np.sin(0.01 * k)])
        x = plant.step(x, u.reshape(-1, 1), w=w)
        past = [*past[1:], x.copy()]
        kf.update(np.array([0]), past[0], u)
    return kf.estimate()[0], kf.forces[0].copy(), x[0], kf


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot", "pendubot"])
def test_the_disturbance_observer_finds_constant_forces_the_filter_takes_for_rates(
    plant_name: str,
) -> None:
    """A push the model lacks: the plain filter's rates stay off; the observer's estimate of
    the forces converges to them and its state to the true one, also when told a delay."""
    w = np.array([[0.3, -0.2]])
    est, forces, x, kf = _forced(plant_name, w, 0)
    assert np.abs(est - x).max() > 0.01 and not forces.any()  # no observer: rates off
    for delay in (0, 5):
        est, forces, x, kf = _forced(plant_name, w, delay, disturbance_std=30.0)
        np.testing.assert_allclose(forces, w[0], atol=1e-3)
        np.testing.assert_allclose(est, x, atol=1e-4)
    assert kf.M.shape == (6, 2) and np.all(np.abs(kf.poles) < 1)
    assert kf.describe()["disturbance_std"] == 30.0


def test_a_passive_joint_observer_leaves_the_motors_joint_alone() -> None:
    """``disturbance_joints=passive``: the force on the joint the motor does not drive is
    found; the motor's joint's estimate stays 0 (its gain rows are zeros)."""
    for name, passive in (("acrobot", 0), ("pendubot", 1)):
        w = np.zeros((1, 2))
        w[0, passive] = 0.25
        est, forces, x, kf = _forced(name, w, 0, disturbance_std=30.0,
                                     disturbance_joints="passive")  # fmt: skip
        assert forces[1 - passive] == 0.0 and not kf.M[4 + 1 - passive].any()
        assert forces[passive] == pytest.approx(0.25, abs=1e-3)
        np.testing.assert_allclose(est, x, atol=1e-4)
        assert len(kf.poles) == 5  # the design's states: four and one force


def test_bad_settings_are_refused() -> None:
    for bad in (-1.0, float("nan")):
        with pytest.raises(ValueError, match=r"estimator\.disturbance_std must be between 0"):
            make_estimator("kalman", disturbance_std=bad)
    with pytest.raises(ValueError, match=r"estimator\.disturbance_joints must be one of"):
        make_estimator("kalman", disturbance_std=1.0, disturbance_joints="elbow")
    with pytest.raises(ValueError, match=r"estimator\.delay must be between 0 and 1 s"):
        make_estimator("kalman", delay=-0.01)
    bank = {"delay": 0.01, "delays": [0.01, 0.02]}
    with pytest.raises(ValueError, match=r"estimator\.delay and estimator\.delays: give one"):
        make_estimator("kalman", **bank)
    listed = "must be a list of delays"
    bad_banks = (([0.01, 0.01], "must differ"), ("0.01", listed), ([], listed),
                 ([0.0, 2.0], "must be between 0 and 1 s"))  # fmt: skip
    for bad, match in bad_banks:
        with pytest.raises(ValueError, match=rf"estimator\.delays {match}"):
            make_estimator("kalman", delays=bad)
    with pytest.raises(ValueError, match=r"estimator\.delay_memory must be > 0"):
        make_estimator("kalman", delays=[0.0, 0.01], delay_memory=0.0)
    with pytest.raises(ValueError, match=r"estimator\.delay_switch must be in \(0, 1\]"):
        make_estimator("kalman", delays=[0.0, 0.01], delay_switch=1.5)
    kf = make_estimator("kalman", delays=[0.0, 0.0001])  # the same period at 500 Hz
    with pytest.raises(ValueError, match=r"not all different in whole control periods"):
        kf.bind(make_plant("acrobot", "realaigym"), 1, np.full(4, 1e-3))
    with pytest.raises(ValueError, match=r"estimator\.measured"):
        make_estimator("kalman", measured="rates")
    with pytest.raises(ValueError, match="process_std"):
        make_estimator("kalman", process_std=0.0)
    with pytest.raises(ValueError, match="unknown estimator"):
        make_estimator("particle")


def test_sensor_levels_and_the_scenarios_noise() -> None:
    a1, r1, p1, v1 = sensor_stds("encoder", 0.01)
    a2, r2, _, _ = sensor_stds("encoder", 0.02)
    assert a1 == a2 and r1 == pytest.approx(2 * r2)  # finite differences over dt
    assert r1 == pytest.approx(np.sqrt(2) * a1 / 0.01) and v1 == pytest.approx(
        np.sqrt(2) * p1 / 0.01
    )
    assert sensor_stds("harsh", 0.01) == (0.01, 0.05, 0.0, 0.0)
    plant = make_plant("acrobot")
    d = make_disturbance("sensor_noise", scale=3.0)
    d.bind(plant, 1)
    np.testing.assert_allclose(d.measurement_std(), 3 * default_sensor_std(plant))
    both = make_disturbance("combined", parts={"sensor_noise": {}, "impulse": {}})
    both.bind(plant, 1)
    np.testing.assert_allclose(both.measurement_std(), default_sensor_std(plant))
    assert make_disturbance("none").measurement_std() is None


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot", "pendubot"])
@pytest.mark.parametrize("observer", ["none", "all", "passive"])
def test_lqg_closed_loop_is_the_union_of_controller_and_estimator_poles(
    plant_name: str, observer: str
) -> None:
    """With a disturbance observer the loop has its forces' states too (one per joint it
    estimates), and its poles are still the law's and the observer's design's."""
    plant = make_plant(plant_name)
    kf = (KalmanFilter() if observer == "none"
          else KalmanFilter(disturbance_std=1.0, disturbance_joints=observer))  # fmt: skip
    kf.bind(plant, 1, default_sensor_std(plant))
    lqr = build_balancer(plant, {"name": "lqr"})
    rep = estimator_report(plant, kf, {"lqr": lqr.K})  # type: ignore[attr-defined]
    assert rep["estimator_stable"] and rep["lqg"]["lqr"]["stable"]
    assert rep["lqg"]["lqr"]["separation_holds"]
    extra = {"none": 0, "all": 2, "passive": 1}[observer]
    assert len(rep["lqg"]["lqr"]["pole_magnitudes"]) == 8 + extra
    assert np.isfinite(rep["lqg"]["lqr"]["noise_angle_std_deg"]).all()


@pytest.mark.parametrize("controller", ["lqr", "smc"])
def test_acrobot_balancers_hold_encoder_noise_only_through_the_filter(controller: str) -> None:
    # raw encoder-level measurements (rates by finite differences) defeat the acrobot's
    # balancers; the filter's estimate lets them hold
    plant = make_plant("acrobot")
    spec = TaskSpec(name="balance", start_spread=0.01, duration=5.0)
    rates = {}
    for est in ("none", "kalman"):
        ctrl = build_balancer(plant, {"name": controller, "variant": "designed"})
        r = simulate(plant, spec, make_disturbance("sensor_noise"), ctrl, episodes=40, seed=5,
                     record=0, estimator=make_estimator(est))  # fmt: skip
        rates[est] = float(np.mean(r.success))
    assert rates["kalman"] >= 0.95 and rates["none"] < 0.6, rates


def test_handover_boundary_states_lie_on_the_level_and_are_checked() -> None:
    from hppo.controllers.switching import make_switch
    from hppo.evaluation.handover import boundary_hold_rates, boundary_states

    plant = make_plant("cartpole")
    rule = make_switch("levelset", plant)
    x = boundary_states(plant, rule, 50, seed=2)
    np.testing.assert_allclose(rule.value(x), rule.c, rtol=1e-9)
    lqr = build_balancer(plant, {"name": "lqr"})
    rep = boundary_hold_rates(plant, lqr, rule, make_estimator("kalman"), n=8, duration=4.0,
                              hold=2.0)  # fmt: skip
    assert rep["samples"] == 8 and len(rep["held"]) == 3
    assert all(0.0 <= v <= 1.0 for v in rep["held"].values())
    assert rep["held"]["nominal, exact states"] == 1.0  # inside the LQR's region
