"""The acrobot classical bench: energy swing-up, a balancer and a switch rule, measured.

Bars (``paper`` preset, 10 N m, dt 0.01 s, RK4; 20 s episodes; success = both
angle errors below 2 deg over the last 10 s):

- from hanging (exactly at rest, and with U(-0.05, 0.05) on every channel):
  energy swing-up + designed SMC + level-set switch holds;
- over 100 random starts (both angles U(-pi, pi], both rates U(-1, 1) rad/s)
  it holds in >= 95 %;
- the paper's switch (verticality > 0.9, latched) is measured beside it;
- ``spong1994`` (20 N m, joint friction): energy swing-up + LQR from hanging.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
from hppo.controllers.lqr import LQRController
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.controllers.switched import SwitchedController
from hppo.controllers.switching import make_switch
from hppo.plants import make_plant
from hppo.types import FloatArray

DEG = np.pi / 180.0
T_EPISODE, T_HOLD = 20.0, 10.0


def run(plant: Any, balancer: Any, rule: Any, x0: FloatArray) -> dict[str, FloatArray]:
    """Batched closed loop (saturated torque): held flags, first switch time [s], switches."""
    ctrl = SwitchedController(plant, AcrobotEnergySwingUp(plant), balancer, rule)
    x = np.array(x0, dtype=np.float64)
    n, steps, k_hold = x.shape[0], round(T_EPISODE / plant.dt), round(T_HOLD / plant.dt)
    ctrl.reset(n)
    worst = np.zeros((n, 2))
    for k in range(steps):
        u = np.clip(ctrl.control(x), -plant.input_limit, plant.input_limit)
        x = plant.step(x, u[:, None])
        if k >= steps - k_hold:
            worst = np.maximum(worst, np.abs(plant.angle_errors(x)))
    first = ctrl.first_switch_step
    return {
        "held": np.all(worst < 2 * DEG, axis=1),
        "worst": worst,
        "t_switch": np.where(first >= 0, first * plant.dt, np.inf),
        "n_switches": ctrl.n_switches,
    }


def hanging_starts(plant: Any, n: int, seed: int) -> FloatArray:
    """Exactly hanging at rest, then ``n`` starts hanging + U(-0.05, 0.05) per channel."""
    rng = np.random.default_rng(seed)
    return np.vstack([plant.hanging[None], plant.hanging + rng.uniform(-0.05, 0.05, (n, 4))])


def random_starts(n: int, seed: int) -> FloatArray:
    """Both angles U(-pi, pi], both rates U(-1, 1) rad/s."""
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-1, 1, (n, 2))])


@pytest.fixture(scope="module")
def paper() -> Any:
    return make_plant("acrobot", "paper")


def levelset(plant: Any) -> Any:
    c = make_switch("levelset", plant, "energy").c  # the energy swing-up's level (8 on paper)
    return make_switch("levelset", plant, "energy", release_c=2 * c)


def test_paper_from_hanging_levelset_smc(paper: Any) -> None:
    x0 = hanging_starts(paper, 20, seed=0)
    res = run(paper, SlidingModeController(paper, variant="designed"), levelset(paper), x0)
    print(
        f"acrobot paper, energy + designed SMC + level set: from rest at hanging "
        f"switch at {res['t_switch'][0]:.2f} s, held={res['held'][0]}, worst error over "
        f"last 10 s {np.degrees(res['worst'][0]).round(3).tolist()} deg; hanging + U(-0.05, "
        f"0.05): held {res['held'][1:].mean():.2f} of 20, latest switch "
        f"{res['t_switch'][1:].max():.2f} s"
    )
    # measured: switch at 4.20 s, worst error (0.03, 0.13) deg; 20/20 noisy held, latest 6.49 s
    assert res["held"].all()
    assert res["t_switch"][0] < 6.0


def test_paper_random_starts_levelset_vs_paper_switch(paper: Any) -> None:
    x0 = random_starts(100, seed=1)
    rules: dict[str, tuple[Any, Any]] = {
        "level set + designed SMC": (
            SlidingModeController(paper, variant="designed"),
            levelset(paper),
        ),
        "level set + LQR": (LQRController(paper), levelset(paper)),
        "paper switch (v > 0.9, latched) + designed SMC": (
            SlidingModeController(paper, variant="designed"),
            make_switch("verticality", paper),
        ),
    }
    rate = {}
    for name, (bal, rule) in rules.items():
        res = run(paper, bal, rule, x0)
        rate[name] = float(res["held"].mean())
        ts = res["t_switch"][np.isfinite(res["t_switch"])]
        print(
            f"acrobot paper, {name}: held {rate[name]:.2f} of 100 random starts, "
            f"switched {ts.size}, median switch {np.median(ts):.2f} s"
        )
    # measured: level set + SMC 0.99, level set + LQR 0.99, paper switch + SMC 0.82
    assert rate["level set + designed SMC"] >= 0.95
    assert rate["level set + LQR"] >= 0.95
    assert rate["paper switch (v > 0.9, latched) + designed SMC"] < rate["level set + designed SMC"]


def test_spong1994_from_hanging_energy_lqr() -> None:
    plant = make_plant("acrobot", "spong1994", input_limit=20.0)
    x0 = hanging_starts(plant, 10, seed=2)
    res = run(plant, LQRController(plant), levelset(plant), x0)
    print(
        f"acrobot spong1994, energy + LQR + level set (c={levelset(plant).c:g}): from rest at "
        f"hanging switch at {res['t_switch'][0]:.2f} s, held={res['held'][0]}; hanging + "
        f"U(-0.05, 0.05): held {res['held'][1:].mean():.2f} of 10"
    )
    assert res["held"][0]
    assert res["t_switch"][0] < 8.0
