"""The stationary noise response through the filter and its LQG floor (estimation.analysis)."""

from __future__ import annotations

import numpy as np
import pytest

from hppo.config.controllers import build_balancer
from hppo.disturbances import make_disturbance
from hppo.disturbances.sensor import default_sensor_std
from hppo.envs.tasks import TaskSpec
from hppo.estimation import KalmanFilter, make_estimator
from hppo.estimation.analysis import estimator_report, noise_floor, noise_response
from hppo.evaluation.simulate import simulate
from hppo.plants import make_plant


def _designed(plant_name: str, scale: float) -> tuple[object, KalmanFilter, np.ndarray]:
    plant = make_plant(plant_name)
    std = default_sensor_std(plant) * scale
    kf = KalmanFilter()
    kf.design(plant, std)
    return plant, kf, std


# with a disturbance observer too (the loop on its own model, analysis.filter_model): at 30
# N m/s it spreads the angles about 25 % more, so the plain filter's prediction would miss
@pytest.mark.parametrize(("observer", "rtol"), [(0.0, 0.25), (30.0, 0.1)])
def test_the_prediction_matches_the_compiled_balance_under_noise(observer: float,
                                                                 rtol: float) -> None:  # fmt: skip
    # the designed SMC balancing the nonlinear acrobot through the filter at 3x encoder
    # noise: the true elbow's RMS error after the start transient is the linear prediction
    plant = make_plant("acrobot")
    spec = TaskSpec(name="balance", start_spread=0.001, duration=8.0)
    smc = build_balancer(plant, {"name": "smc", "variant": "designed"})
    est = make_estimator("kalman", disturbance_std=observer)
    res = simulate(plant, spec, make_disturbance("sensor_noise", scale=3.0), smc, episodes=8,
                   seed=3, record=0, estimator=est)  # fmt: skip
    assert res.success.all()  # never near the balance task's 12 deg limit
    late = res.t >= 2.0
    rms = np.sqrt(np.mean(res.angle_errors[:, late, :] ** 2, axis=(0, 1)))
    assert isinstance(est, KalmanFilter)  # designed for the scenario's noise when bound
    pred = noise_response(plant, est, smc.boundary_layer_gain(), est.sensor_std)["state_std"]
    np.testing.assert_allclose(rms, pred[list(plant.angle_index)], rtol=rtol)


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot"])
def test_the_floor_is_below_every_balancer_and_scales_with_the_noise(plant_name: str) -> None:
    for scale in (1.0, 10.0):
        plant, kf, std = _designed(plant_name, scale)
        floor = noise_floor(plant, std)
        assert floor.shape == (len(plant.angle_index),) and np.all(floor > 0)
        for name in ("lqr", "smc"):
            law = build_balancer(plant, {"name": name, "variant": "designed"})
            G = law.K if name == "lqr" else law.boundary_layer_gain()  # type: ignore[attr-defined]
            got = noise_response(plant, kf, G, std)["state_std"][list(plant.angle_index)]
            assert np.sum(floor**2) < np.sum(got**2), (name, scale, floor, got)
    plant, _, std = _designed(plant_name, 1.0)
    np.testing.assert_allclose(noise_floor(plant, 10 * std), 10 * noise_floor(plant, std),
                               rtol=1e-3)  # fmt: skip


def test_an_unstable_loop_has_no_stationary_spread() -> None:
    plant, kf, std = _designed("acrobot", 1.0)
    r = noise_response(plant, kf, np.zeros((1, 4)), std)  # no feedback: upright falls
    assert np.all(np.isinf(r["state_std"])) and np.isinf(r["input_std"])


def test_the_linearize_report_gives_each_law_its_noise_and_the_floor() -> None:
    plant, kf, _ = _designed("acrobot", 10.0)
    smc = build_balancer(plant, {"name": "smc", "variant": "designed"})
    rep = estimator_report(plant, kf, {"smc": smc.boundary_layer_gain()})  # type: ignore[attr-defined]
    floor, smc_std = rep["noise_floor_angle_std_deg"], rep["lqg"]["smc"]["noise_angle_std_deg"]
    assert len(floor) == len(smc_std) == 2
    # at 10x the encoder, even the floor's elbow wanders past the swing-up task's 2 deg bar
    # within its 10 s window (a std above 2/3 deg); the designed SMC's, more
    assert 2 / 3 < floor[1] < smc_std[1]
