"""The compiled laws equal the numpy formulas they replaced (to 1e-12), on every preset.

The numpy code below is each law as the controllers computed it before the laws were
compiled (hppo 0.1.0 at ffc4832), kept here as the reference: the same formulas in
batched numpy, so the compiled code differs from it only in the order of a few sums.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
from hppo.controllers.energy import CartPoleEnergySwingUp
from hppo.controllers.errors import state_error
from hppo.controllers.lqr import LQRController
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.controllers.switching import make_switch
from hppo.plants import make_plant
from hppo.plants.base import wrap_angle

REST_TOL = 1e-9


def _affine(plant: Any, x: np.ndarray, index: int) -> tuple[Any, Any, Any]:
    n = x.shape[0]
    f0 = plant.dynamics(0.0, x, np.zeros((n, 1)), plant.params)
    f1 = plant.dynamics(0.0, x, np.ones((n, 1)), plant.params)
    return f0, f0[:, index], (f1 - f0)[:, index]


def numpy_smc(c: SlidingModeController, x: np.ndarray) -> np.ndarray:
    si, s = c.surfaces(x)
    reach = c.eta * np.clip(s / c.phi, -1.0, 1.0)
    if c.variant == "paper":
        return -(si @ np.asarray(c.gains)) - reach  # type: ignore[no-any-return]
    n = x.shape[0]
    f0 = c.plant.derivatives(x, np.zeros((n, 1)))
    g = c.plant.derivatives(x, np.ones((n, 1))) - f0
    cf0, cg = f0 @ c.c, g @ c.c
    cg = np.where(cg >= c.min_gain_ratio, cg, c.min_gain_ratio)
    return -(cf0 + c.k * s + reach) / cg  # type: ignore[no-any-return]


def numpy_cartpole_energy(c: CartPoleEnergySwingUp, x: np.ndarray) -> np.ndarray:
    z = x[:, 3] * np.cos(x[:, 2])
    s = np.tanh(z / c.smoothing) if c.smoothing > 0 else np.sign(z)
    s = np.where(np.abs(z) <= REST_TOL, 1.0, s)
    e_up = c.upright_energy
    a = (c.energy_gain * (c.pendulum_energy(x) - e_up) / e_up * s - c.position_gain * x[:, 0]
         - c.velocity_gain * x[:, 1])  # fmt: skip
    a = np.clip(a, -c.accel_limit, c.accel_limit)
    _, f0, g = _affine(c.plant, x, 1)
    return np.clip((a - f0) / g, -c.plant.input_limit, c.plant.input_limit)  # type: ignore[no-any-return]


def numpy_acrobot_outer(c: AcrobotEnergySwingUp, x: np.ndarray) -> np.ndarray:
    e_err = c.plant.energy(x) - c.top_energy
    th2 = wrap_angle(x[:, 1])

    def atan() -> np.ndarray:
        es = 0.5 * (c.top_energy - c.bottom_energy)
        scale = (np.ones_like(e_err) if np.isinf(c.energy_gain)
                 else np.clip(-c.energy_gain * e_err / es, -1.0, 1.0))  # fmt: skip
        th2_d = c.alpha * (2.0 / np.pi) * np.arctan(x[:, 2] / c.rate_scale) * scale
        return c.kp * (th2_d - th2) - c.kd * x[:, 3]  # type: ignore[no-any-return]

    def xk() -> np.ndarray:
        _, f02, g2 = _affine(c.plant, x, 3)
        pd = c.xk_kv * x[:, 3] + c.xk_kp * th2
        return (f02 * e_err - g2 * pd) / (e_err + c.xk_kd * g2)  # type: ignore[no-any-return]

    if c.variant == "atan":
        return atan()
    if c.variant == "xin_kaneda":
        return xk()
    if c.variant == "hybrid":
        e = e_err + c.top_energy
        return np.where((e < c.pump_energy) | (e > c.excess_energy), xk(), atan())  # type: ignore[no-any-return]
    return -c.kp * th2 - c.kd * x[:, 3] + c.energy_gain * e_err * np.clip(x[:, 2], -1, 1)  # type: ignore[no-any-return]


def numpy_acrobot_energy(c: AcrobotEnergySwingUp, x: np.ndarray) -> np.ndarray:
    f0, _, _ = _affine(c.plant, x, 3)
    M = c.plant.mass_matrix(x)  # type: ignore[attr-defined]
    b = -np.einsum("nij,nj->ni", M, f0[:, 2:4])
    m11, m12, m21, m22 = M[:, 0, 0], M[:, 0, 1], M[:, 1, 0], M[:, 1, 1]
    tau = (m22 - m21 * m12 / m11) * numpy_acrobot_outer(c, x) + b[:, 1] - m21 / m11 * b[:, 0]
    at_rest = (np.abs(x[:, 2]) <= REST_TOL) & (np.abs(x[:, 3]) <= REST_TOL)
    at_rest &= c.plant.energy(x) < c.top_energy - 1e-9
    tau = np.where(at_rest, c.kick, tau)
    return np.clip(tau, -c.plant.input_limit, c.plant.input_limit)  # type: ignore[no-any-return]


def _states(plant: Any, n: int = 400, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = rng.uniform(-np.pi, np.pi, (n, 4)) * np.array([1.0, 1.0, 1.0, 1.0])
    x[:, [i for i in range(4) if i in plant.rate_index]] *= 3.0
    x[: n // 4] = plant.upright + 0.2 * rng.standard_normal((n // 4, 4))
    x[-3:] = [plant.hanging, plant.upright, plant.hanging + np.array([0.1, 0, 0, 0])]
    return x


PRESETS = [
    ("cartpole", "paper"), ("cartpole", "gymnasium"), ("acrobot", "paper"),
    ("acrobot", "spong1994"), ("acrobot", "realaigym"), ("acrobot", "gymnasium"),
]  # fmt: skip


def _close(got: np.ndarray, want: np.ndarray) -> None:
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(want).max()))


@pytest.mark.parametrize(("name", "preset"), PRESETS)
def test_balancers_equal_their_numpy_formulas(name: str, preset: str) -> None:
    plant = make_plant(name, preset)
    x = _states(plant)
    lqr = LQRController(plant)
    _close(lqr.control(x), -(state_error(plant, x) @ lqr.K[0]))
    for variant in ("designed", "paper"):
        smc = SlidingModeController(plant, variant=variant)
        _close(smc.control(x), numpy_smc(smc, x))


@pytest.mark.parametrize(("name", "preset"), PRESETS)
def test_energy_swingups_equal_their_numpy_formulas(name: str, preset: str) -> None:
    plant = make_plant(name, preset)
    x = _states(plant)
    if name == "cartpole":
        for smoothing in (0.0, 0.5):
            c = CartPoleEnergySwingUp(plant, smoothing=smoothing)
            _close(c.control(x), numpy_cartpole_energy(c, x))
        return
    for variant in AcrobotEnergySwingUp.VARIANTS:
        a = AcrobotEnergySwingUp(plant, variant=variant)
        _close(a.outer_loop(x), numpy_acrobot_outer(a, x))
        _close(a.control(x), numpy_acrobot_energy(a, x))
    kicked = AcrobotEnergySwingUp(plant)
    assert kicked.control(plant.hanging[None])[0] == kicked.kick


@pytest.mark.parametrize(("name", "preset"), PRESETS)
def test_switch_rules_equal_their_numpy_formulas(name: str, preset: str) -> None:
    plant = make_plant(name, preset)
    x = _states(plant)
    rng = np.random.default_rng(1)
    balancing = rng.random(len(x)) < 0.5
    rule = make_switch("levelset", plant, c=5.0, release_c=20.0)
    e = state_error(plant, x)
    V = np.einsum("ni,ij,nj->n", e, rule.P, e)
    _close(rule.value(x), V)
    far = np.abs(V - 5.0) > 1e-9 * V.max()  # not on the level itself (rounding decides)
    want = np.where(balancing, V <= 20.0, V < 5.0)
    np.testing.assert_array_equal(rule.update(x, balancing)[far], want[far])
    v = plant.verticality(x)
    for kind in ("verticality", "hysteresis"):
        r = make_switch(kind, plant)
        want = (
            balancing | (v > r.threshold)
            if r.latch
            else np.where(balancing, v >= r.release, v > r.threshold)
        )
        np.testing.assert_array_equal(r.update(x, balancing), want)


def test_a_bad_state_batch_names_the_shape() -> None:
    plant = make_plant("acrobot")
    with pytest.raises(ValueError, match=r"x must have shape \(n, 4\)"):
        LQRController(plant).control(np.zeros((3, 5)))
