"""The compiled control period equals the Python one, bit for bit.

Every controller x disturbance x estimator runs the same seeded episodes twice:
through :func:`hppo.envs.rollout.run_episodes` period by period in Python (the
hooks, the estimator and ``controller.predict``) and in compiled blocks
(:mod:`hppo.envs.chain`); the trajectories, ends, returns, modes and the
generators' states after must be identical.  The training envs likewise, step
by step, with switches, fall-backs and the shaping bonus.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
from hppo.controllers.energy import CartPoleEnergySwingUp
from hppo.controllers.lqr import LQRController
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.controllers.switched import SwitchedController
from hppo.controllers.switching import make_switch
from hppo.disturbances import make_disturbance
from hppo.disturbances.combined import preset_parts
from hppo.envs.rollout import Trajectory, evaluation_batch, run_episodes, seed_rows
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.estimation import make_estimator
from hppo.plants import make_plant
from hppo.rl.hybrid_env import HybridVecEnv
from hppo.rl.policy import PPOController
from hppo.rl.ppo import PPOSettings, build_ppo

#: every scenario, at settings that act within a short episode
SCENARIOS: dict[str, dict[str, Any]] = {
    "none": {},
    "impulse": {"start": 0.3, "duration": 0.2},
    "sensor_noise": {"level": "harsh"},
    "random_init": {},
    "param_mismatch": {},
    "actuator": {"delay_steps": 2},
    "torque_noise": {"std": 2.0},
    "torque_response": {"k": 0.4},
    "measurement_delay": {"delay": 0.03},
    "pulses": {"horizon": 2.0, "min_gap": 0.2, "per_coordinate": 2},
    "true_params": {"values": {"gravity": 9.0}},
}
ORDER = ["random_init", "param_mismatch", "sensor_noise", "actuator", "torque_noise",
         "torque_response", "pulses", "measurement_delay", "impulse"]  # fmt: skip


def _disturbance(plant: Any, name: str) -> Any:
    if name == "robust":  # the training mix, with the preset's parts (realaigym: every kind)
        parts = preset_parts(plant, {"random_init": {}, "param_mismatch": {}, "sensor_noise": {}},
                             ORDER)  # fmt: skip
        return make_disturbance("combined", parts=parts)
    if name == "rates_delay":
        return make_disturbance("measurement_delay", delay=0.02, channels="rates")
    if name == "noise_then_delay":
        return make_disturbance("combined", parts={
            "sensor_noise": {"level": "harsh"}, "measurement_delay": {"delay": 0.02},
            "torque_noise": {"std": 0.2}, "impulse": {"start": 0.2}, "pulses": {
                "horizon": 2.0, "min_gap": 0.2, "per_coordinate": 1}})  # fmt: skip
    return make_disturbance(name, **SCENARIOS[name])


def _policy(plant: Any, repeat: int) -> PPOController:
    """An untrained PPO policy (its initial weights), acting every ``repeat`` periods."""
    venv = BatchedVecEnv(2, plant=plant, task="swingup_balance")
    model = build_ppo(venv, PPOSettings.from_preset("paper", rollout_batch=64, batch_size=32),
                      seed=1)  # fmt: skip
    with_bias = model.policy.action_net.bias
    with_bias.data += 0.3  # push it off zero, so that it moves the plant
    return PPOController(plant, model.policy, action="continuous",
                         meta={"action_repeat": repeat})  # fmt: skip


def _swingup(plant: Any) -> Any:
    return (CartPoleEnergySwingUp if plant.name == "cartpole" else AcrobotEnergySwingUp)(plant)


def _controller(plant: Any, name: str) -> Any:
    if name == "lqr":
        return LQRController(plant)
    if name == "smc":
        return SlidingModeController(plant)
    if name == "smc_paper":
        return SlidingModeController(plant, variant="paper")
    if name == "energy":
        rule = make_switch("levelset", plant)
        return SwitchedController(plant, _swingup(plant), LQRController(plant), rule)
    if name == "energy_verticality":
        rule = make_switch("hysteresis", plant, threshold=0.6, release=0.3)
        return SwitchedController(plant, _swingup(plant), SlidingModeController(plant), rule)
    if name == "ppo":
        return _policy(plant, 5)
    if name in ("hybrid", "hybrid_handover"):  # a low switch level and a fall-back: both
        # modes, and switches (each to the balancer carrying the input over, with a hand-over)
        rule = make_switch("hysteresis", plant, threshold=-0.2, release=-0.6,
                           handover=0.05 if name == "hybrid_handover" else 0.0)  # fmt: skip
        return SwitchedController(plant, _policy(plant, 4), SlidingModeController(plant), rule)
    if name == "energy_handover":
        rule = make_switch("levelset", plant, handover=0.1)
        return SwitchedController(plant, _swingup(plant), LQRController(plant), rule)
    raise AssertionError(name)


def _run(plant: Any, spec: TaskSpec, dist: str, ctrl: str, est: str, compiled: bool,
         n: int = 6) -> tuple[Any, ...]:  # fmt: skip
    estimator = (make_estimator("kalman", delay=0.01) if est == "kalman_delay"
                 else make_estimator("kalman", delay=0.01, disturbance_std=3.0)
                 if est == "kalman_observer"
                 else make_estimator("kalman", delays=[0.0, 0.004, 0.01], delay_memory=0.1,
                                     disturbance_std=3.0)
                 if est == "kalman_bank" else make_estimator(est))  # fmt: skip
    batch = evaluation_batch(plant, spec, _disturbance(plant, dist), n, estimator)
    seed_rows(batch, 11)
    controller = _controller(plant, ctrl)
    traj = Trajectory.empty(n, batch.task.max_steps)
    ends = run_episodes(batch, controller, batch.task.max_steps, trajectory=traj,
                        compiled=compiled)  # fmt: skip
    after = np.array([r.random() for r in batch.rngs])  # the generators' states after
    first = getattr(controller, "first_switch_step", np.zeros(n))
    return (traj.x, traj.u, traj.mode, ends.steps, ends.reason, ends.success, ends.returns,
            ends.max_verticality, batch.x.copy(), after, first)  # fmt: skip


def _same(a: tuple[Any, ...], b: tuple[Any, ...]) -> None:
    names = ("x", "u", "mode", "steps", "reason", "success", "returns", "max_verticality",
             "final state", "generators", "first switch")  # fmt: skip
    for name, p, q in zip(names, a, b):
        np.testing.assert_array_equal(p, q, err_msg=name)


CONTROLLERS = ["lqr", "smc", "smc_paper", "energy", "energy_verticality", "ppo", "hybrid"]


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot"])
@pytest.mark.parametrize("ctrl", CONTROLLERS)
# the raw measurements (no estimator) with -m slow; the tests below run them by default
@pytest.mark.parametrize("est", [pytest.param("none", marks=pytest.mark.slow), "kalman"])
def test_every_controller_and_scenario_compiled_equals_python(plant_name: str, ctrl: str,
                                                              est: str) -> None:  # fmt: skip
    plant = make_plant(plant_name)
    balance = ctrl in ("lqr", "smc", "smc_paper")
    spec = TaskSpec("balance" if balance else "swingup_balance", duration=1.5 if balance else 2.5,
                    hold_window=0.5, start_spread=0.05)  # fmt: skip
    for dist in [*SCENARIOS, "robust", "rates_delay", "noise_then_delay"]:
        a = _run(plant, spec, dist, ctrl, est, compiled=True)
        b = _run(plant, spec, dist, ctrl, est, compiled=False)
        try:
            _same(a, b)
        except AssertionError as e:
            raise AssertionError(f"{plant_name} {ctrl} {dist} {est}: {e}") from None
        assert np.isfinite(a[6]).all()


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot"])
@pytest.mark.parametrize("ctrl", ["energy_handover", "hybrid_handover"])
def test_the_hand_over_compiled_equals_python(plant_name: str, ctrl: str) -> None:
    """A rule's hand-over (the input carried over at a switch) on both paths alike."""
    plant = make_plant(plant_name)
    spec = TaskSpec("swingup_balance", duration=2.5, hold_window=0.5, start_spread=0.05)
    for dist in ("none", "robust", "noise_then_delay", "actuator", "torque_response"):
        for est in ("none", "kalman"):
            try:
                _same(_run(plant, spec, dist, ctrl, est, compiled=True),
                      _run(plant, spec, dist, ctrl, est, compiled=False))  # fmt: skip
            except AssertionError as e:
                raise AssertionError(f"{plant_name} {ctrl} {dist} {est}: {e}") from None


@pytest.mark.parametrize("ctrl", ["energy", "hybrid"])
def test_realaigym_protocol_scenarios_compiled_equals_python(ctrl: str) -> None:
    """The acrobot's realaigym preset: its robust mix and the robustness protocol's kinds."""
    plant = make_plant("acrobot", "realaigym")
    spec = TaskSpec("swingup_balance", duration=1.0, hold_window=0.5)
    for dist in ["robust", "torque_response", "measurement_delay", "pulses", "noise_then_delay"]:
        # kalman_delay predicts through 5 periods; kalman_observer also estimates the forces;
        # kalman_bank: three delays' filters, the one of least innovations told
        for est in ("none", "kalman", "kalman_delay", "kalman_observer", "kalman_bank"):
            _same(_run(plant, spec, dist, ctrl, est, compiled=True),
                  _run(plant, spec, dist, ctrl, est, compiled=False))  # fmt: skip


def test_the_trajectory_shows_both_modes_and_switches() -> None:
    """The hybrid case above is not vacuous: it switches both ways and records each mode."""
    plant = make_plant("acrobot")
    spec = TaskSpec("swingup_balance", duration=2.5, hold_window=0.5)
    out = _run(plant, spec, "robust", "hybrid", "kalman", compiled=True)
    mode = out[2]
    assert np.nanmax(mode) == 1.0 and np.nanmin(mode) == 0.0
    assert (np.diff(np.nan_to_num(mode, nan=0.0), axis=1) < 0).any()  # a fall-back


def _env(kind: str, compiled: bool, plant_name: str, est: str, dist: str, **kw: Any) -> Any:
    plant = make_plant(plant_name)
    task = TaskSpec("swingup_balance", duration=1.0, hold_window=0.5)
    if kind.startswith("hybrid_near_upright"):  # starts it can catch: bonuses, fall-backs
        task = TaskSpec("balance", duration=1.0, angle_limit=90, start_spread=0.3)
    common = dict(plant=plant, task=task, disturbance=_disturbance(plant, dist),
                  estimator=make_estimator(est), **kw)  # fmt: skip
    if kind == "hybrid":
        rule = make_switch("hysteresis", plant, threshold=-0.2, release=-0.3)
        env: Any = HybridVecEnv(5, balancer=SlidingModeController(plant), rule=rule,
                                lookahead=0.3, **common)  # fmt: skip
    elif kind.startswith("hybrid_near_upright"):  # (and with a hand-over)
        rule = make_switch("levelset", plant, c=20.0, release_c=40.0,
                           handover=0.05 if kind.endswith("handover") else 0.0)  # fmt: skip
        env = HybridVecEnv(5, balancer=SlidingModeController(plant), rule=rule, lookahead=0.3,
                           **common)  # fmt: skip
    else:
        env = BatchedVecEnv(5, **common)
    if not compiled:
        env.control = None
    env.seed(7)
    return env


def _steps(env: Any, actions: np.ndarray) -> list[Any]:
    out = [env.reset()]
    for a in actions:
        env.step_async(a)
        obs, rew, done, infos = env.step_wait()
        out += [obs, rew, done]
        for info in infos:
            out += [(k, np.asarray(v)) for k, v in sorted(info.items())]
    return out


@pytest.mark.parametrize("kind", ["hybrid", "hybrid_near_upright", "hybrid_near_upright_handover",
                                  "ppo"])  # fmt: skip
@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot"])
def test_training_envs_compiled_equal_python(kind: str, plant_name: str) -> None:
    """Observations, rewards (shaping included), ends, resets and every info, step by step."""
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, (60, 5, 1)).astype(np.float32)
    for est in ("none", "kalman"):
        dists = ("torque_noise", "sensor_noise") if kind.startswith("hybrid_near") else (
            "robust", "noise_then_delay", "actuator")  # fmt: skip
        for dist in dists:
            for repeat in (1, 4):
                a = _steps(_env(kind, True, plant_name, est, dist, action_repeat=repeat), actions)
                b = _steps(_env(kind, False, plant_name, est, dist, action_repeat=repeat), actions)
                assert len(a) == len(b)
                for p, q in zip(a, b):
                    if isinstance(p, tuple):
                        assert p[0] == q[0]
                        np.testing.assert_array_equal(p[1], q[1], err_msg=f"{p[0]} {dist}")
                    else:
                        np.testing.assert_array_equal(p, q, err_msg=f"{kind} {dist} {est}")


def test_hybrid_env_check_is_not_vacuous() -> None:
    """The envs above reset, switch both ways and pay a bonus."""
    env = _env("hybrid_near_upright", True, "acrobot", "kalman", "torque_noise", action_repeat=4)
    env.reset()
    bonus, done, switches = 0.0, 0, []
    rng = np.random.default_rng(5)
    for _ in range(60):
        env.step_async(rng.uniform(-1, 1, (5, 1)).astype(np.float32))
        _, _, d, infos = env.step_wait()
        done += int(d.sum())
        switches += [i["n_switches"] for i in infos if "n_switches" in i]
        bonus += sum(abs(i.get("shaping_bonus", 0.0)) for i in infos)
    assert done > 0 and max(switches) >= 2 and bonus > 0  # a fall-back: a second switch
    # and the hand-over acts there: the same actions, other states
    actions = np.random.default_rng(5).uniform(-1, 1, (60, 5, 1)).astype(np.float32)
    plain, carried = (_steps(_env(k, True, "acrobot", "kalman", "torque_noise", action_repeat=4),
                             actions) for k in ("hybrid_near_upright",
                                                "hybrid_near_upright_handover"))  # fmt: skip
    obs = [(p, q) for p, q in zip(plain, carried) if not isinstance(p, tuple)]
    assert any(not np.array_equal(p, q) for p, q in obs)


def test_a_python_only_disturbance_runs_through_python() -> None:
    """A scenario with its own hook (no compiled form) still runs, through the Python path."""
    from hppo.disturbances.sensor import SensorNoise

    class Doubled(SensorNoise):
        def measure(self, x: Any, rngs: Any, rows: Any = None) -> Any:
            return 2.0 * super().measure(x, rngs, rows) - x

    plant = make_plant("cartpole")
    batch = evaluation_batch(plant, TaskSpec("balance", duration=0.2), Doubled(), 3)
    assert not batch.compiled
    seed_rows(batch, 0)
    ends = run_episodes(batch, LQRController(plant), batch.task.max_steps)
    assert ends.steps.min() > 0
    with pytest.raises(ValueError, match="no compiled form"):
        run_episodes(batch, LQRController(plant), batch.task.max_steps, compiled=True)
