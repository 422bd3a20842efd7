"""The pendubot's energy swing-up: its inner loop, its energy pumping and the bench."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hppo.config import builders
from hppo.config.commands import register_configs
from hppo.config.compose import compose
from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
from hppo.controllers.pendubot_energy import PENDUBOT_PRESET_DEFAULTS, PendubotEnergySwingUp
from hppo.controllers.switched import SwitchedController
from hppo.disturbances import make_disturbance
from hppo.estimation import make_estimator
from hppo.evaluation.simulate import simulate
from hppo.plants import make_plant, wrap_angle
from hppo.task_spec import TaskSpec

register_configs()


@pytest.fixture(scope="module")
def pendubot() -> Any:
    return make_plant("pendubot")


def _v1(plant: Any, c: PendubotEnergySwingUp, x: np.ndarray) -> np.ndarray:
    """The outer loop's shoulder acceleration, written out again in numpy."""
    e_top = plant.energy(plant.upright[None])[0]
    return (-c.kp * wrap_angle(x[:, 0] - np.pi) - c.kd * x[:, 2]
            + c.energy_gain * (plant.energy(x) - e_top) * x[:, 3])  # fmt: skip


def test_the_torque_makes_the_shoulder_accelerate_as_the_outer_loop_asks(pendubot: Any) -> None:
    """Collocated PFL: wherever the torque is within the limit, theta1_ddot == v1."""
    c = PendubotEnergySwingUp(pendubot)
    rng = np.random.default_rng(100)
    x = np.column_stack([rng.uniform(-np.pi, np.pi, (400, 2)), rng.uniform(-8, 8, (400, 2))])
    tau = c.control(x)
    inside = np.abs(tau) < pendubot.input_limit - 1e-9
    assert inside.sum() > 40 and (~inside).sum() > 0  # both regimes are exercised
    acc = pendubot.derivatives(x, tau[:, None])[:, 2]
    np.testing.assert_allclose(acc[inside], _v1(pendubot, c, x)[inside], rtol=1e-9, atol=1e-9)
    np.testing.assert_array_equal(np.abs(tau[~inside]), pendubot.input_limit)


def test_it_pumps_energy_from_hanging_at_rest(pendubot: Any) -> None:
    """No kick needed: at rest hanging it pushes, and in 1 s the energy gets most of the way up."""
    c = PendubotEnergySwingUp(pendubot)
    x = pendubot.hanging[None].copy()
    assert abs(c.control(x)[0]) > 0.1
    e0, top = pendubot.energy(x)[0], c.top_energy
    for _ in range(round(1.0 / pendubot.dt)):
        x = pendubot.step(x, np.clip(c.control(x), -6, 6)[:, None])
    assert (pendubot.energy(x)[0] - e0) / (top - e0) > 0.5


def test_controller_energy_picks_it_with_the_presets_defaults_and_swings_up() -> None:
    """``controller=energy plant=pendubot``: from hanging, handed over, held (validation seed)."""
    cfg = compose("evaluate", ["plant=pendubot", "controller=energy"])
    plant = builders.build_plant(cfg.plant)
    spec = TaskSpec(name="swingup_balance", duration=12.0, hold_window=2.0)
    ctrl = builders.config_controller(cfg, plant, spec)
    assert isinstance(ctrl, SwitchedController)
    swing = ctrl.swingup
    assert isinstance(swing, PendubotEnergySwingUp) and swing.defaults_from == "pendubot/realaigym"
    assert swing.kp == PENDUBOT_PRESET_DEFAULTS["realaigym"]["kp"]
    r = simulate(plant, spec, make_disturbance("none"), ctrl, episodes=4, seed=100, record=0,
                 estimator=make_estimator("kalman"))  # fmt: skip
    assert np.all(r.success)


def test_each_plants_swingup_refuses_the_other_and_bad_gains(pendubot: Any) -> None:
    with pytest.raises(ValueError, match="designed for plant"):
        PendubotEnergySwingUp(make_plant("acrobot", "realaigym"))
    with pytest.raises(ValueError, match="designed for plant"):
        AcrobotEnergySwingUp(pendubot)
    with pytest.raises(ValueError, match="kd must be finite and > 0"):
        PendubotEnergySwingUp(pendubot, kd=0.0)
