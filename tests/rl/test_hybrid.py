"""The hybrid training env: switching, the balancer acting, shaping, and the loaded hybrid."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest

from hppo.commands.train import run_train
from hppo.config.builders import load_controller
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.controllers.switched import SwitchedController
from hppo.controllers.switching import VerticalitySwitch
from hppo.envs.tasks import TaskSpec
from hppo.plants import make_plant
from hppo.rl.hybrid_env import HybridVecEnv
from hppo.rl.policy import PPOController

#: rows 0, 1 start hanging; row 2 inside the rule (v = cos 0.3 = 0.955);
#: row 3 just outside it (v = cos 0.47 = 0.892) and moving up (1 rad/s)
STARTS = np.array([
    [0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.02, 0.0],
    [0.0, 0.0, np.pi - 0.3, 0.0],
    [0.0, 0.0, np.pi - 0.47, 1.0],
])  # fmt: skip


def make_env(shaping: bool, action: str = "continuous") -> HybridVecEnv:
    plant = make_plant("cartpole", "paper")
    env = HybridVecEnv(
        4,
        plant=plant,
        task=TaskSpec(name="swingup_balance", action=action),
        balancer=SlidingModeController(plant, variant="designed"),
        rule=VerticalitySwitch(plant, threshold=0.9),
        shaping=shaping,
        step_info="full",  # the tests read the applied input of every row
    )
    env.seed(0)
    env.set_options([{"state": s} for s in STARTS])
    return env


@pytest.mark.parametrize("action", ["continuous", "discrete"])
def test_switches_when_the_rule_says_and_the_balancer_acts(action: str) -> None:
    env = make_env(shaping=False, action=action)
    plant, bal = env.plant, env.balancer
    rule = VerticalitySwitch(plant, threshold=0.9)
    obs = env.reset()
    mode = rule.update(plant.state_from_obs(obs.astype(float)), np.zeros(4, bool))
    assert mode.tolist() == [False, False, True, False] == env.mode.tolist()
    ppo_action = np.ones((4, 1), np.float32) if action == "continuous" else np.ones(4, np.int64)
    switched_at, t_switch = None, np.nan
    for k in range(60):
        a_bal = bal.predict(obs)[0][:, 0]
        obs, _, done, infos = env.step(ppo_action)
        applied = np.array([i["input"] for i in infos]) / plant.input_limit
        # the balancer's input in balancing rows, PPO's (+1 = full push) elsewhere
        assert np.allclose(applied, np.where(mode, a_bal, 1.0), atol=1e-6)
        assert not done.any()
        mode = rule.update(plant.state_from_obs(obs.astype(float)), mode)
        assert env.mode.tolist() == mode.tolist()
        if switched_at is None and mode[3]:
            switched_at, t_switch = k, env.batch.t[3]
    assert switched_at is not None and 0 < switched_at < 20
    assert env.switch_time[3] == pytest.approx((switched_at + 1) * plant.dt)
    assert env.switch_time[3] == t_switch  # the batch's clock at the switching observation
    assert env.switch_time[2] == 0.0 and np.isnan(env.switch_time[0])
    # the designed SMC holds both handed-over rows
    assert np.all(np.abs(plant.angle_errors(env.batch.x[2:])) < np.deg2rad(10))  # caught, 0.6 s in


def test_hybrid_env_matches_switched_controller() -> None:
    """Inside the env, the same inputs as the evaluation-time SwitchedController."""

    class Push(SlidingModeController):
        def control(self, x: Any) -> Any:
            return np.full(np.atleast_2d(x).shape[0], 7.0)

    env = make_env(shaping=False)
    plant = env.plant
    hybrid = SwitchedController(plant, Push(plant), env.balancer, env.rule)
    obs = env.reset()
    start = np.ones(4, bool)
    for _ in range(40):
        a, _ = hybrid.predict(obs, episode_start=start)
        start = np.zeros(4, bool)
        assert np.array_equal(hybrid.mode, env.mode.astype(int))  # both decided on obs
        obs, _, _, infos = env.step(np.full((4, 1), 7.0 / plant.input_limit, np.float32))
        applied = np.array([i["input"] for i in infos]) / plant.input_limit
        assert np.allclose(applied, a[:, 0], atol=1e-6)
    assert env.mode.tolist() == [False, False, True, True]


def test_shaping_bonus_on_a_held_hand_over() -> None:
    rewards = {}
    for shaping in (True, False):
        env = make_env(shaping=shaping)
        env.reset()
        out = []
        for _ in range(30):
            _, r, _, _ = env.step(np.zeros((4, 1), np.float32))
            out.append(r)
        rewards[shaping] = np.array(out)
    jump = rewards[True] - rewards[False]
    k = int(np.flatnonzero(jump[:, 3])[0])  # the step whose state fired the switch in row 3
    assert 5.0 < jump[k, 3] <= 10.0  # the SMC catches it: most of the second half within 2 deg
    assert np.count_nonzero(jump) == 1  # no bonus at episode starts (row 2) or elsewhere
    env = make_env(shaping=True)
    assert env.lookahead_hold(np.array([[0.0, 0.0, 0.0, 0.0]]))[0] == 0.0  # hanging: dropped


def test_hybrid_training_run_and_reload(make_cfg: Any, tmp_path: Path) -> None:
    cfg = make_cfg(
        plant={"name": "cartpole", "preset": "paper"},
        task={"name": "swingup_balance", "action": "continuous", "duration": 2.0,
              "hold_window": 1.0},
        controller={"name": "hybrid", "balancer": {"name": "smc", "variant": "designed"},
                    "switch": {"kind": "verticality", "threshold": 0.9}},
        total_steps=1024, checkpoint_every=0, eval_episodes=2,
    )  # fmt: skip
    run = tmp_path / "hybrid"
    result = run_train(cfg, run)
    df = pd.read_csv(run / "learning_curve.csv")
    assert len(df) == result["episodes"] >= 2
    assert (df["switched"].astype(bool) == df["switch_time"].notna()).all()
    plant = make_plant("cartpole", "paper")
    ctrl = load_controller(plant, TaskSpec(name="swingup_balance"),
                           {"name": "hybrid", "balancer": {"name": "lqr"},
                            "switch": {"kind": "levelset", "c": None}}, run)  # fmt: skip
    assert isinstance(ctrl, SwitchedController) and isinstance(ctrl.swingup, PPOController)
    up = np.tile(plant.upright, (2, 1))
    a, _ = ctrl.predict(plant.observe(up).astype(np.float32))
    assert ctrl.mode.tolist() == [1, 1] and np.allclose(a, 0.0, atol=1e-6)


def test_action_repeat_balancer_acts_every_period_ppo_holds() -> None:
    plant = make_plant("cartpole", "paper")
    kw: dict[str, Any] = {"plant": plant, "task": TaskSpec(name="swingup_balance")}
    bal = SlidingModeController(plant, variant="designed")
    env = HybridVecEnv(4, balancer=bal, rule=VerticalitySwitch(plant, threshold=0.9),
                       shaping=False, action_repeat=5, **kw)  # fmt: skip
    env.seed(0)
    env.set_options([{"state": s} for s in STARTS])
    env.reset()
    x0 = env.batch.x.copy()
    env.step(np.full((4, 1), 0.25, np.float32))
    # replay the 5 periods by hand: rows in balance get the balancer's input of each period
    x = x0.copy()
    mode = np.array([False, False, True, False])
    rule = VerticalitySwitch(plant, threshold=0.9)
    for _ in range(5):
        u = np.where(mode, bal.control(x) / plant.input_limit, 0.25)
        u = np.clip(u, -1, 1) * plant.input_limit
        x = plant.step(x, u[:, None])
        mode = rule.update(x, mode)
    np.testing.assert_allclose(env.batch.x, x, atol=1e-5)  # observations are float32
    assert env.batch.steps.tolist() == [5, 5, 5, 5]


def test_ppo_controller_holds_its_action_for_the_trained_repeat(
    trained_run: tuple[Path, dict[str, Any]],
) -> None:
    run, _ = trained_run
    plant = make_plant("cartpole", "gymnasium")
    ctrl = PPOController.from_folder(plant, run)
    ctrl.action_repeat = 3
    rng = np.random.default_rng(0)
    outs = []
    for k in range(7):
        obs = rng.normal(size=(5, 5)).astype(np.float32)
        start = np.full(5, k == 0)
        outs.append(ctrl.predict(obs, None, start)[0][:, 0])
    outs_a = np.array(outs)
    assert np.all(outs_a[1] == outs_a[0]) and np.all(outs_a[2] == outs_a[0])
    assert np.all(outs_a[4] == outs_a[3]) and np.all(outs_a[5] == outs_a[3])
    fresh = ctrl.predict(rng.normal(size=(5, 5)).astype(np.float32), None, np.ones(5, bool))[0]
    assert fresh.shape == (5, 1)
