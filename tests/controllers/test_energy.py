"""Closed-loop tests of the energy swing-up controllers with an LQR balancer."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pytest

from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
from hppo.controllers.base import Controller
from hppo.controllers.energy import CartPoleEnergySwingUp
from hppo.controllers.errors import state_error
from hppo.controllers.linear import lqr_design
from hppo.controllers.switched import SwitchedController
from hppo.controllers.switching import (
    LevelSetSwitch,
    VerticalitySwitch,
    default_lqr_weights,
    make_switch,
)
from hppo.plants import make_plant
from hppo.types import FloatArray

DEG = np.pi / 180.0


class LocalLQR(Controller):
    """u = -K e with e the wrapped error from upright (the test's own balancer)."""

    name: ClassVar[str] = "test_lqr"

    def __init__(self, plant: Any) -> None:
        super().__init__(plant)
        Q, R = default_lqr_weights(plant)
        A, B = plant.linearize("upright")
        self.K, self.P, _ = lqr_design(A, B, Q, R)

    def control(self, x: FloatArray) -> FloatArray:
        return -(state_error(self.plant, x) @ self.K.T)[:, 0]


def simulate(plant: Any, ctrl: Controller, x0: FloatArray, T: float) -> dict[str, FloatArray]:
    """Closed loop with saturated input; per-step angle errors, cart position, modes."""
    x = np.array(x0, dtype=np.float64)
    n, steps = x.shape[0], round(T / plant.dt)
    ctrl.reset(n)
    errs = np.empty((steps, n, len(plant.angle_index)))
    xs = np.empty((steps, n))
    modes = np.empty((steps, n), dtype=np.int64)
    for k in range(steps):
        u = np.clip(ctrl.control(x), -plant.input_limit, plant.input_limit)
        modes[k] = ctrl.mode
        x = plant.step(x, u[:, None])
        errs[k] = np.abs(plant.angle_errors(x))
        xs[k] = x[:, 0]
    return {"err": errs, "x": xs, "mode": modes, "final": x}


def held(res: dict[str, FloatArray], plant: Any, last: float, tol: float = 2 * DEG) -> FloatArray:
    k = round(last / plant.dt)
    return np.all(res["err"][-k:] < tol, axis=(0, 2))  # type: ignore[no-any-return]


def first_time_within(res: dict[str, FloatArray], plant: Any, tol: float) -> FloatArray:
    inside = np.all(res["err"] < tol, axis=2)
    t = (np.argmax(inside, axis=0) + 1) * plant.dt
    return np.where(inside.any(axis=0), t, np.inf)


# -- cart-pole ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def cartpole() -> Any:
    return make_plant("cartpole", "paper")


def cartpole_bench(plant: Any, rule: Any) -> SwitchedController:
    return SwitchedController(plant, CartPoleEnergySwingUp(plant), LocalLQR(plant), rule)


def test_cartpole_energy_pumps_towards_upright_energy(cartpole: Any) -> None:
    ctrl = CartPoleEnergySwingUp(cartpole)
    x = np.array([[0.0, 0.0, 0.3, 0.0], [0.0, 0.0, 0.0, 1.0]])
    e0 = np.abs(ctrl.pendulum_energy(x) - ctrl.upright_energy)
    for _ in range(30):
        x = cartpole.step(x, np.clip(ctrl.control(x), -20, 20)[:, None])
    assert np.all(np.abs(ctrl.pendulum_energy(x) - ctrl.upright_energy) < e0)
    assert ctrl.upright_energy == pytest.approx(0.5 * 9.8 * 0.5)


def test_cartpole_force_realises_desired_acceleration(cartpole: Any) -> None:
    ctrl = CartPoleEnergySwingUp(cartpole, accel_limit=2.0)
    rng = np.random.default_rng(3)
    x = np.column_stack(
        [
            rng.uniform(-0.1, 0.1, 50),
            rng.uniform(-0.1, 0.1, 50),
            rng.uniform(-np.pi, np.pi, 50),
            rng.uniform(-1, 1, 50),
        ]
    )
    u = ctrl.control(x)
    assert np.all(np.abs(u) < cartpole.input_limit)  # unsaturated at a_max = 2 m/s^2
    xdd = cartpole.derivatives(x, u[:, None])[:, 1]
    np.testing.assert_allclose(xdd, ctrl.desired_acceleration(x), atol=1e-9)


def test_cartpole_kick_from_rest_at_hanging(cartpole: Any) -> None:
    for smoothing in (0.0, 0.5):
        ctrl = CartPoleEnergySwingUp(cartpole, smoothing=smoothing)
        assert abs(ctrl.control(cartpole.hanging[None])[0]) > 1.0


def test_cartpole_swingup_from_hanging_within_1_8_s(cartpole: Any) -> None:
    ctrl = cartpole_bench(cartpole, VerticalitySwitch(cartpole, threshold=0.9))
    res = simulate(cartpole, ctrl, cartpole.hanging[None], 20.0)
    t20 = first_time_within(res, cartpole, 20 * DEG)[0]
    print(
        f"cartpole paper: hanging -> 20 deg of upright in {t20:.2f} s, "
        f"switch at step {ctrl.first_switch_step[0]}"
    )
    assert t20 <= 1.8  # measured 1.34 s
    assert held(res, cartpole, 10.0)[0]
    assert np.max(np.abs(res["x"])) < cartpole.track_limit


@pytest.mark.parametrize("kind", ["verticality", "levelset"])
def test_cartpole_random_starts_hold(cartpole: Any, kind: str) -> None:
    rng = np.random.default_rng(0)
    n = 200
    x0 = np.column_stack(
        [
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-0.5, 0.5, n),
            rng.uniform(-np.pi, np.pi, n),
            rng.uniform(-2, 2, n),
        ]
    )
    bal = LocalLQR(cartpole)
    rule: Any = (
        VerticalitySwitch(cartpole, threshold=0.9)
        if kind == "verticality"
        else LevelSetSwitch(cartpole, bal.P, c=10.0)
    )
    ctrl = SwitchedController(cartpole, CartPoleEnergySwingUp(cartpole), bal, rule)
    res = simulate(cartpole, ctrl, x0, 20.0)
    ok = held(res, cartpole, 10.0) & np.all(np.abs(res["x"]) < cartpole.track_limit, axis=0)
    t20 = first_time_within(res, cartpole, 20 * DEG)
    print(
        f"cartpole paper, {kind}: success {ok.mean():.3f} of {n}, "
        f"max time to 20 deg {t20.max():.2f} s, max |x| {np.abs(res['x']).max():.2f} m"
    )
    assert ok.mean() >= 0.95


# -- acrobot --------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def acrobot() -> Any:
    return make_plant("acrobot", "paper")


def test_acrobot_inner_loop_linearises_elbow(acrobot: Any) -> None:
    ctrl = AcrobotEnergySwingUp(acrobot)
    rng = np.random.default_rng(4)
    x = np.column_stack([rng.uniform(-np.pi, np.pi, (40, 2)), rng.uniform(-0.5, 0.5, (40, 2))])
    acro = make_plant("acrobot", "paper", input_limit=1e4)  # the largest a plant takes
    c2 = AcrobotEnergySwingUp(acro)
    qdd = acro.derivatives(x, c2.control(x)[:, None])[:, 3]
    np.testing.assert_allclose(qdd, c2.outer_loop(x), rtol=1e-9, atol=1e-8)
    assert ctrl.top_energy == pytest.approx(float(acrobot.energy(acrobot.upright[None])[0]))


def test_acrobot_kick_from_rest(acrobot: Any) -> None:
    ctrl = AcrobotEnergySwingUp(acrobot, kick=2.0)
    assert ctrl.control(acrobot.hanging[None])[0] == 2.0
    assert abs(ctrl.control(acrobot.upright[None])[0]) < 1e-9  # at rest on top: no kick


def acrobot_starts(n: int, seed: int) -> FloatArray:
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-1, 1, (n, 2))])


def test_acrobot_levelset_vs_paper_switch(acrobot: Any) -> None:
    x0 = np.vstack([acrobot.hanging[None], acrobot_starts(100, 1)])
    out = {}
    for kind in ("levelset", "paper"):
        bal = LocalLQR(acrobot)
        rule: Any = (
            LevelSetSwitch(acrobot, bal.P, c=1.0)
            if kind == "levelset"
            else VerticalitySwitch(acrobot, threshold=0.9)
        )
        ctrl = SwitchedController(acrobot, AcrobotEnergySwingUp(acrobot), bal, rule)
        res = simulate(acrobot, ctrl, x0, 20.0)
        out[kind] = held(res, acrobot, 10.0)
        print(
            f"acrobot paper, {kind} switch: hanging held={out[kind][0]}, "
            f"random starts held {out[kind][1:].mean():.2f} of 100, "
            f"switched {np.mean(ctrl.first_switch_step >= 0):.2f}"
        )
    # measured on the paper preset with this small latched level (c = 1) and the hybrid
    # swing-up: level set 0.89, paper switch 0.78 (with the energy swing-up's c = 8, a fall-back and
    # the designed SMC the bench reaches 0.99: test_acrobot_bench.py)
    assert out["levelset"][0] and out["paper"][0]
    assert out["levelset"][1:].mean() >= 0.85
    assert out["paper"][1:].mean() < out["levelset"][1:].mean()


def test_acrobot_swingup_from_hanging_holds(acrobot: Any) -> None:
    bal = LocalLQR(acrobot)
    ctrl = SwitchedController(
        acrobot, AcrobotEnergySwingUp(acrobot), bal, LevelSetSwitch(acrobot, bal.P, c=1.0)
    )
    res = simulate(acrobot, ctrl, acrobot.hanging[None], 20.0)
    assert held(res, acrobot, 10.0)[0]


def test_acrobot_pumping_out_of_rest_at_hanging(acrobot: Any) -> None:
    """From rest at hanging (after the kick): hybrid and Xin-Kaneda pump, atan does not."""
    reached = {}
    for variant in ("hybrid", "xin_kaneda", "atan"):
        ctrl = AcrobotEnergySwingUp(acrobot, variant=variant)
        x = acrobot.hanging[None].copy()
        e = np.empty(400)
        for k in range(400):  # 4 s
            x = acrobot.step(x, ctrl.control(x)[:, None])
            e[k] = acrobot.energy(x)[0]
        span = ctrl.top_energy - ctrl.bottom_energy
        reached[variant] = float((e.max() - ctrl.bottom_energy) / span)
    print(f"acrobot paper, max energy within 4 s as fraction of bottom-to-top: {reached}")
    assert reached["hybrid"] > 0.9 and reached["xin_kaneda"] > 0.9
    assert reached["atan"] < 0.01


def test_acrobot_xin_kaneda_gain_bound(acrobot: Any) -> None:
    ctrl = AcrobotEnergySwingUp(acrobot, variant="xin_kaneda")
    assert ctrl.xk_kd == pytest.approx(1.12 * ctrl.xk_kd_min)
    # the bound: E - E_top + k_D g2 > 0 at every state of energy >= E_bottom
    th2 = np.linspace(-np.pi, np.pi, 73)
    x = np.column_stack([np.zeros_like(th2), th2, np.zeros_like(th2), np.zeros_like(th2)])
    g2 = acrobot.derivatives(x, np.ones(73))[:, 3] - acrobot.derivatives(x, np.zeros(73))[:, 3]
    assert np.all(ctrl.bottom_energy - ctrl.top_energy + ctrl.xk_kd * g2 > 0)
    with pytest.raises(ValueError, match="xk_kd must be >"):
        AcrobotEnergySwingUp(acrobot, xk_kd=0.9 * ctrl.xk_kd_min)
    with pytest.raises(ValueError, match="pump_fraction"):
        AcrobotEnergySwingUp(acrobot, pump_fraction=1.5)
    with pytest.raises(ValueError, match="variant"):
        AcrobotEnergySwingUp(acrobot, variant="bogus")


def test_acrobot_hybrid_selects_law_by_energy(acrobot: Any) -> None:
    ctrl = AcrobotEnergySwingUp(acrobot)
    xk = AcrobotEnergySwingUp(acrobot, variant="xin_kaneda")
    at = AcrobotEnergySwingUp(acrobot, variant="atan")
    # near the bottom, near the top energy, and well above it (spinning)
    x = np.array([[0.3, 0.1, 0.2, 0.0], [np.pi - 0.3, 0.1, 0.5, 0.0], [0.0, 0.0, 12.0, 0.0]])
    e = acrobot.energy(x)
    assert e[0] < ctrl.pump_energy and ctrl.pump_energy < e[1] < ctrl.excess_energy
    assert e[2] > ctrl.excess_energy
    v = ctrl.outer_loop(x)
    np.testing.assert_allclose(v[[0, 2]], xk.outer_loop(x)[[0, 2]])
    np.testing.assert_allclose(v[1], at.outer_loop(x)[1])


# -- acrobot, per-preset defaults --------------------------------------------------------------

#: the generic defaults, as they were before presets could replace them (tuned on ``paper``)
GENERIC = {"variant": "hybrid", "kick": 1.0, "kp": 50.0, "kd": 10.0, "energy_gain": 5.0,
           "alpha": 2.0, "rate_scale": 1.0, "xk_kp": 10.0, "xk_kv": 0.7, "pump_fraction": 0.6,
           "excess_fraction": 0.2}  # fmt: skip
#: the RealAIGym robustness protocol's bar on the final state (rad, rad, rad/s, rad/s)
REALAIGYM_BAR = np.array([0.35, 0.35, 1.0, 1.0])


@pytest.mark.parametrize("preset", ["paper", "gymnasium", "spong1994"])
def test_acrobot_other_presets_keep_the_generic_defaults(preset: str) -> None:
    plant = make_plant("acrobot", preset)
    d = AcrobotEnergySwingUp(plant).describe()
    assert d["defaults"] == "generic"
    assert {k: d[k] for k in GENERIC} == GENERIC
    ctrl = AcrobotEnergySwingUp(plant)
    assert ctrl.xk_kd == pytest.approx(1.12 * ctrl.xk_kd_min)
    levels = {"paper": 8.0, "spong1994": 20.0}
    assert make_switch("levelset", plant, "energy").c == levels.get(preset, 1.0)


def test_acrobot_realaigym_defaults_and_explicit_gains() -> None:
    from hppo.controllers.acrobot_energy import ACROBOT_DEFAULTS, ACROBOT_PRESET_DEFAULTS

    plant = make_plant("acrobot", "realaigym")
    table = ACROBOT_PRESET_DEFAULTS[("acrobot", "realaigym")]
    ctrl = AcrobotEnergySwingUp(plant)
    d = ctrl.describe()
    assert d["defaults"] == "acrobot/realaigym"
    for k, v in table.items():
        if k == "xk_kd_margin":
            assert ctrl.xk_kd == pytest.approx(v * ctrl.xk_kd_min)
        else:
            assert d[k] == v, k
    # what the table leaves out stays generic; a given gain wins over both
    assert d["kick"] == ACROBOT_DEFAULTS["kick"] and d["variant"] == "hybrid"
    assert AcrobotEnergySwingUp(plant, kp=50.0).kp == 50.0
    assert AcrobotEnergySwingUp(plant, variant="atan").describe()["alpha"] == table["alpha"]
    from hppo.controllers.switching import DEFAULT_LEVELSET_C, SWINGUP_LEVELSET

    # the energy swing-up's own level (latched), not the hybrid's (PPO's)
    own = SWINGUP_LEVELSET[("acrobot", "realaigym", "energy")]
    assert own[0] != DEFAULT_LEVELSET_C[("acrobot", "realaigym")] and np.isinf(own[1])
    assert make_switch("levelset", plant, swingup="energy").c == own[0]
    assert make_switch("levelset", plant, swingup="energy").release_c is None  # latched
    assert make_switch("levelset", plant).c == DEFAULT_LEVELSET_C[("acrobot", "realaigym")]


def realaigym_run(ctrl: Any, plant: Any, T: float) -> tuple[FloatArray, FloatArray]:
    """From exactly hanging at rest: final state and the per-step energies."""
    x = np.zeros((1, 4))
    ctrl.reset(1)
    e = np.empty(round(T / plant.dt))
    for k in range(e.size):
        x = plant.step(x, np.clip(ctrl.control(x), -plant.input_limit, plant.input_limit)[:, None])
        e[k] = plant.energy(x)[0]
    return x[0], e


def test_acrobot_realaigym_generic_gains_stay_at_the_bottom() -> None:
    """Why realaigym has its own defaults: with the generic ones it never leaves hanging."""
    from hppo.controllers.acrobot_energy import ACROBOT_DEFAULTS

    plant = make_plant("acrobot", "realaigym")
    ctrl = AcrobotEnergySwingUp(plant, **ACROBOT_DEFAULTS)
    _, e = realaigym_run(ctrl, plant, 10.0)
    span = ctrl.top_energy - ctrl.bottom_energy
    assert (e.max() - ctrl.bottom_energy) / span < 0.05


def test_acrobot_realaigym_swings_up_from_exact_hanging_within_10_s() -> None:
    """Energy + designed SMC + level set (the ``controller=energy`` defaults) on realaigym:
    the final state after 10 s meets RealAIGym's bar, after one switch, and it then holds."""
    from hppo.controllers.sliding_mode import SlidingModeController

    plant = make_plant("acrobot", "realaigym")
    ctrl = SwitchedController(plant, AcrobotEnergySwingUp(plant), SlidingModeController(plant),
                              make_switch("levelset", plant, swingup="energy"))  # fmt: skip
    x, _ = realaigym_run(ctrl, plant, 10.0)
    err = np.abs(state_error(plant, x[None])[0])
    t_switch = ctrl.first_switch_step[0] * plant.dt
    print(f"acrobot realaigym: switch at {t_switch:.2f} s, final |error| {np.round(err, 4)}")
    assert np.all(err < REALAIGYM_BAR)
    assert 0 < t_switch < 6.0 and ctrl.n_switches[0] == 1  # measured 4.0 s
    assert np.all(err < [2 * DEG, 2 * DEG, 0.05, 0.05])  # settled, not just passing by
