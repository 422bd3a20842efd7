"""Env contract: checkers, truncation, info, vector env == N single envs, NaN handling."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import hppo.envs  # noqa: F401  (registers the ids)
from hppo.envs import ENV_IDS, BatchedVecEnv, HppoEnv
from hppo.envs.core import OBS_BOUND
from hppo.envs.tasks import DIVERGENCE_BOUND, TaskSpec
from hppo.estimation import make_estimator
from hppo.plants import make_plant
from hppo.task_spec import PLANT_EFFORT_WEIGHT


@pytest.mark.parametrize("env_id", ENV_IDS)
def test_registered_env_passes_checkers(env_id: str) -> None:
    check_env(gym.make(env_id).unwrapped)
    sb3_check_env(gym.make(env_id).unwrapped, warn=True)


def test_eighteen_ids_registered() -> None:
    assert len(ENV_IDS) == 18  # 3 plants x 3 tasks x 2 action spaces
    assert "hppo/AcrobotSwingUpBalance-v0" in ENV_IDS
    assert "hppo/PendubotSwingUpBalance-v0" in ENV_IDS
    assert "hppo/CartPoleBalanceDiscrete-v0" in ENV_IDS


def test_time_limit_arrives_as_truncated_not_terminated() -> None:
    env = gym.make("hppo/AcrobotSwingUp-v0", task_options={"duration": 0.5})
    env.reset(seed=0)
    for k in range(50):  # noqa: B007
        _, _, terminated, truncated, info = env.step(np.zeros(1, dtype=np.float32))
        assert not terminated
        if truncated:
            break
    assert truncated and k == 49
    assert info["end_reason"] == "time_limit"


def test_info_carries_true_state_verticality_and_input() -> None:
    env = gym.make("hppo/CartPoleSwingUpBalance-v0")
    _, info = env.reset(seed=1)
    assert info["state"].shape == (4,)
    _, _, _, _, info = env.step(np.array([0.5], dtype=np.float32))
    assert info["input"] == pytest.approx(10.0)  # 0.5 of the 20 N limit
    assert info["verticality"] == pytest.approx(-np.cos(info["state"][2]))


def test_discrete_actions_map_to_limits() -> None:
    env = gym.make("hppo/AcrobotSwingUpDiscrete-v0")
    env.reset(seed=0)
    inputs = [env.step(a)[4]["input"] for a in (0, 1, 2)]
    assert inputs == [-10.0, 0.0, 10.0]


def test_balance_terminates_on_angle_limit() -> None:
    env = HppoEnv("cartpole", "balance", preset="gymnasium", action="discrete")
    env.reset(seed=0)
    for _ in range(500):
        _, r, terminated, truncated, info = env.step(1)  # always push right: the pole falls
        assert r == 1.0
        if terminated:
            break
    assert terminated and not truncated
    assert info["end_reason"] in ("angle_limit", "track_limit")
    assert info["is_success"] is False


def test_swingup_terminates_with_success_when_upright() -> None:
    env = HppoEnv("cartpole", "swingup")
    env.reset(seed=0, options={"state": np.array([0.0, 0.0, np.pi - 0.01, 0.0])})
    _, _, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert terminated and info["is_success"] and info["end_reason"] == "swung_up"


def test_reward_prefers_upright_for_both_plants() -> None:
    for plant in ("cartpole", "acrobot"):
        env = HppoEnv(plant, "swingup_balance")
        rewards = {}
        for name in ("upright", "hanging"):
            env.reset(seed=0, options={"state": getattr(env.plant, name)})
            rewards[name] = env.step(np.zeros(1, dtype=np.float32))[1]
        assert rewards["upright"] > rewards["hanging"], plant
    env = HppoEnv("acrobot", "swingup_balance")
    env.reset(options={"state": env.plant.upright})
    assert env.step(np.zeros(1, dtype=np.float32))[1] == pytest.approx(0.1, abs=1e-3)


def test_the_pendubots_reward_wants_both_links_up() -> None:
    """Link 1 up with link 2 hanging earns the acrobot's height term and bonus in full; the
    pendubot's reward ranks it between hanging and upright, and gives no bonus."""
    env = HppoEnv("pendubot", "swingup_balance")
    rewards = {}
    states = {"upright": env.plant.upright, "hanging": env.plant.hanging,
              "link 1 up": np.array([np.pi, np.pi, 0.0, 0.0])}  # fmt: skip
    for name, x in states.items():
        env.reset(seed=0, options={"state": x})
        rewards[name] = float(env.step(np.zeros(1, dtype=np.float32))[1])
    assert rewards["upright"] > rewards["link 1 up"] > rewards["hanging"], rewards
    assert rewards["upright"] == pytest.approx(0.1, abs=1e-3)
    w = TaskSpec().acrobot_weights  # the default task's weights, which the env was built with
    # half the tip's height, the elbow's 180 deg: no bonus
    assert rewards["link 1 up"] == pytest.approx(-(w[0] * 1.0 + w[1] * np.pi**2), abs=0.02)


@pytest.mark.parametrize("plant", ["acrobot", "pendubot"])
def test_the_effort_weight_charges_the_torque_squared(plant: str) -> None:
    """The same step with and without ``acrobot_effort_weight``: the rewards differ by exactly
    ``w (u / u_max)^2``, and a negative weight is refused."""
    a = np.array([0.5], dtype=np.float32)
    rewards = []
    for w in (0.0, 0.4):
        env = HppoEnv(plant, "swingup_balance", task_options={"acrobot_effort_weight": w})
        env.reset(seed=0, options={"state": env.plant.hanging})
        rewards.append(float(env.step(a)[1]))
    assert rewards[0] - rewards[1] == pytest.approx(0.4 * 0.5**2, rel=1e-6)
    # unset, the plant's own weight: the pendubot's 1, the acrobot's 0 (eq. 15)
    env = HppoEnv(plant, "swingup_balance")
    env.reset(seed=0, options={"state": env.plant.hanging})
    own = PLANT_EFFORT_WEIGHT.get(plant, 0.0)
    assert rewards[0] - float(env.step(a)[1]) == pytest.approx(own * 0.5**2, abs=1e-9)
    assert plant != "pendubot" or own > 0  # the pendubot has one: the check is not vacuous
    with pytest.raises(ValueError, match="acrobot_effort_weight must be >= 0"):
        TaskSpec(acrobot_effort_weight=-0.1)


@pytest.mark.parametrize("plant", ["cartpole", "acrobot", "pendubot"])
def test_the_rate_cap_bounds_the_rate_penalty(plant: str) -> None:
    """Below the cap a step's reward is the uncapped one to the bit; above it, the rate
    terms count the cap: the reward no longer falls with the rate.  A cap <= 0 is refused."""
    from hppo.envs.tasks import Task

    p = make_plant(plant)
    plain, capped = Task(p, TaskSpec()), Task(p, TaskSpec(rate_cap=10.0))
    x = np.tile(p.hanging, (5, 1)).astype(float)
    rates = [1, 3] if plant == "cartpole" else [2, 3]  # (x, x_dot, theta, theta_dot)
    x[:, rates] = [[3.0, -4.0], [-9.9, 2.0], [30.0, -50.0], [300.0, 500.0], [10.0, -10.0]]
    u = np.zeros(5)
    r0, r1 = plain.evaluate(x, u)[0], capped.evaluate(x, u)[0]
    np.testing.assert_array_equal(r0[:2], r1[:2])  # under the cap: unchanged
    assert np.all(r1[2:4] > r0[2:4])  # over it: a smaller penalty ...
    assert r1[2] == r1[3] == r0[4]  # ... that of a rate at the cap, however fast
    with pytest.raises(ValueError, match="rate_cap must be > 0"):
        TaskSpec(rate_cap=0.0)
    # the default task writes no bare Infinity into a model's metadata (``task_spec``)
    import dataclasses
    import json

    json.dumps(dataclasses.asdict(TaskSpec()), allow_nan=False)


def test_same_seed_same_rollout() -> None:
    def run(seed: int) -> np.ndarray:
        env = gym.make("hppo/AcrobotSwingUpBalance-v0", disturbance="sensor_noise")
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        out = [obs]
        for _ in range(30):
            out.append(env.step(env.action_space.sample())[0])
        return np.array(out)

    np.testing.assert_array_equal(run(3), run(3))
    assert not np.array_equal(run(3), run(4))


@pytest.mark.parametrize("step_info", ["none", "verticality"])
def test_vector_env_step_info_is_lean_unless_asked(step_info: str) -> None:
    # running copies report nothing (or only verticality); a copy whose episode ended, everything
    vec = BatchedVecEnv(8, task="balance", action="discrete", preset="gymnasium",
                        step_info=step_info)  # fmt: skip
    vec.seed(0)
    vec.reset()
    ended = 0
    for _ in range(60):
        _, _, done, infos = vec.step(np.ones(8, dtype=np.int64))
        for d, info in zip(done, infos):
            if d:
                ended += 1
                assert {
                    "state",
                    "input",
                    "time",
                    "verticality",
                    "max_verticality",
                    "terminal_observation",
                    "TimeLimit.truncated",
                    "end_reason",
                    "is_success",
                } <= set(info)
                assert -1.0 <= info["verticality"] <= info["max_verticality"] <= 1.0
            else:
                assert set(info) == ({"verticality"} if step_info == "verticality" else set())
    assert ended >= 8  # pushing one way ends every episode within 60 steps
    with pytest.raises(ValueError, match="step_info"):
        BatchedVecEnv(num_envs=2, step_info="all")


def test_copied_vector_env_draws_from_its_own_generators() -> None:
    # the compiled restart draws through the generators' addresses: a deep copy
    # (or an unpickled env) must use its own generators, not the original's
    import copy
    import pickle

    env = BatchedVecEnv(4, task="balance", action="discrete", preset="gymnasium")
    env.seed(1)
    env.reset()
    twins = [copy.deepcopy(env), pickle.loads(pickle.dumps(env))]
    a = np.ones(4, dtype=np.int64)  # pushing one way: every copy resets within 60 steps
    for _ in range(60):
        ref = env.step(a)[0]
        for t in twins:
            np.testing.assert_array_equal(t.step(a)[0], ref)
    for t in twins:
        for g, h in zip(t.batch.rngs, env.batch.rngs):
            assert g is not h and g.bit_generator.state == h.bit_generator.state


class _PeriodByPeriod(BatchedVecEnv):
    """The vector env with its one-period hook overridden: steps period by period."""

    def _inner_step(self, actions, active, last):  # type: ignore[no-untyped-def]
        return super()._inner_step(actions, active, last)


@pytest.mark.parametrize("repeat", [1, 3])
@pytest.mark.parametrize(
    ("plant", "task", "action"),
    [("cartpole", "balance", "discrete"), ("cartpole", "swingup_balance", "continuous"),
     ("acrobot", "swingup", "discrete"), ("acrobot", "swingup_balance", "continuous")],
)  # fmt: skip
def test_compiled_step_equals_period_by_period(
    plant: str, task: str, action: str, repeat: int
) -> None:
    # the one-call step (with auto-reset and start states drawn in compiled code)
    # against the same env stepped period by period with numpy resets
    n = 7
    kw = {"plant": plant, "task": task, "action": action, "step_info": "full",
          "action_repeat": repeat,
          "task_options": {"duration": 0.6, "hold_window": 0.3, "start_spread": 0.3}}  # fmt: skip
    fast, slow = BatchedVecEnv(n, **kw), _PeriodByPeriod(n, **kw)  # type: ignore[arg-type]
    assert fast._compiled_step and fast.batch.can_restart and not slow._compiled_step
    for e in (fast, slow):
        e.seed(11)
    np.testing.assert_array_equal(fast.reset(), slow.reset())
    rng = np.random.default_rng(5)
    ends = 0
    for _ in range(80):
        if action == "discrete":
            a = rng.integers(0, fast.action_space.n, size=n)  # type: ignore[attr-defined]
        else:
            a = rng.uniform(-1.5, 1.5, size=(n, 1)).astype(np.float32)  # beyond the limits too
        of, rf, df, inf_f = fast.step(a)
        os_, rs, ds, inf_s = slow.step(a)
        np.testing.assert_array_equal(of, os_)
        np.testing.assert_array_equal(rf, rs)
        np.testing.assert_array_equal(df, ds)
        for i in range(n):
            assert inf_f[i].keys() == inf_s[i].keys()
            for key, value in inf_s[i].items():
                np.testing.assert_array_equal(inf_f[i][key], value, err_msg=key)
        ends += int(df.sum())
    assert ends >= n  # every copy was reset at least once on average
    # the generators were advanced identically (same draws, same count)
    for gf, gs in zip(fast.batch.rngs, slow.batch.rngs):
        assert gf.random() == gs.random()


@pytest.mark.parametrize("task", ["swingup_balance", "balance"])
@pytest.mark.parametrize("disturbance", ["none", "sensor_noise", "random_init", "param_mismatch"])
def test_vector_env_equals_single_envs(disturbance: str, task: str) -> None:
    # balance episodes end at different steps per copy: auto-reset of some rows
    # must not disturb the others (e.g. draw their sensor noise twice)
    n, seed, steps = 6, 100, 300
    kw = {"plant": "cartpole", "task": task, "disturbance": disturbance,
          "task_options": {"duration": 1.0, "hold_window": 0.5}}  # fmt: skip
    vec = BatchedVecEnv(num_envs=n, step_info="full", **kw)  # type: ignore[arg-type]
    vec.seed(seed)
    obs_v = vec.reset()
    singles = [HppoEnv(**kw) for _ in range(n)]  # type: ignore[arg-type]
    obs_s = np.stack([e.reset(seed=seed + i)[0] for i, e in enumerate(singles)])
    np.testing.assert_array_equal(obs_v, obs_s)
    rng = np.random.default_rng(0)
    dones = 0
    for _ in range(steps):
        a = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        obs_v, rew_v, done_v, infos = vec.step(a)
        for i, e in enumerate(singles):
            o, r, te, tr, info = e.step(a[i])
            np.testing.assert_array_equal(infos[i]["state"], info["state"])
            assert rew_v[i] == np.float32(r)
            assert done_v[i] == (te or tr)
            if te or tr:
                dones += 1
                np.testing.assert_array_equal(infos[i]["terminal_observation"], o)
                assert infos[i]["TimeLimit.truncated"] == (tr and not te)
                assert infos[i]["is_success"] == info["is_success"]
                o, _ = e.reset()
            np.testing.assert_array_equal(obs_v[i], o)
    assert dones >= n  # auto-reset was exercised


def test_vector_env_trains_with_sb3_ppo() -> None:
    from stable_baselines3 import PPO

    vec = BatchedVecEnv(num_envs=4, plant="acrobot", task="swingup")
    model = PPO("MlpPolicy", vec, n_steps=32, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=256)
    assert model.num_timesteps == 256


def test_non_finite_state_ends_episode_with_reason_not_corrupting_batch() -> None:
    vec = BatchedVecEnv(num_envs=3, plant="acrobot", task="swingup_balance")
    vec.seed(0)
    vec.reset()
    before = vec.batch.x.copy()
    vec.batch.x[1] = [np.nan, 0.0, 0.0, 0.0]  # a row that has gone bad
    obs, rew, done, infos = vec.step(np.zeros((3, 1), dtype=np.float32))
    assert done.tolist() == [False, True, False]
    assert infos[1]["end_reason"] == "diverged"
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    assert np.all(np.isfinite(vec.batch.x))
    assert not np.array_equal(vec.batch.x[0], before[0])  # other rows kept moving


def test_diverging_dynamics_are_caught() -> None:
    env = HppoEnv("acrobot", "swingup_balance")
    env.reset(seed=0, options={"state": np.array([0.0, 0.0, 1e200, 1e200])})
    _, r, terminated, _, info = env.step(np.zeros(1, dtype=np.float32))
    assert terminated and info["end_reason"] == "diverged" and np.isfinite(r)


CHAINS = [("none", "none"), ("sensor_noise", "none"), ("none", "kalman")]


@pytest.mark.parametrize(("disturbance", "estimator"), CHAINS)
def test_a_state_beyond_the_bound_ends_diverged(disturbance: str, estimator: str) -> None:
    """One compiled call (no hooks), period by period (a sensor), with an estimator: the
    row ends ``diverged`` keeping its last state within the bound; PPO sees finite values."""
    vec = BatchedVecEnv(num_envs=3, plant="cartpole", task="swingup_balance",
                        disturbance=disturbance, estimator=make_estimator(estimator))  # fmt: skip
    assert vec.batch.can_restart == (disturbance == estimator == "none")
    vec.seed(0)
    vec.reset()
    vec.batch.x[1, 3] = 0.9 * DIVERGENCE_BOUND  # spinning: the next period leaves the bound
    last = vec.batch.x[1].copy()
    before = vec.batch.x[[0, 2]].copy()
    obs, rew, done, infos = vec.step(np.zeros((3, 1), dtype=np.float32))
    assert done.tolist() == [False, True, False]
    assert infos[1]["end_reason"] == "diverged" and not infos[1]["TimeLimit.truncated"]
    assert rew[1] == 0.0 and np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))
    np.testing.assert_array_equal(infos[1]["state"], last)  # nothing after the divergence
    assert np.all(np.abs(infos[1]["terminal_observation"]) <= OBS_BOUND)
    assert np.all(np.abs(vec.batch.x) < 1.0)  # row 1 started again, the others moved on
    assert not np.array_equal(vec.batch.x[[0, 2]], before)


def test_the_hybrid_training_env_ends_a_diverged_row() -> None:
    from hppo.controllers.sliding_mode import SlidingModeController
    from hppo.controllers.switching import VerticalitySwitch
    from hppo.rl.hybrid_env import HybridVecEnv

    plant = make_plant("acrobot")
    vec = HybridVecEnv(2, plant=plant, task=TaskSpec(name="swingup_balance"),
                       balancer=SlidingModeController(plant, variant="designed"),
                       rule=VerticalitySwitch(plant, threshold=0.9), action_repeat=3)  # fmt: skip
    vec.seed(0)
    vec.reset()
    vec.batch.x[0, 2:] = [np.nan, 0.0]
    obs, rew, done, infos = vec.step(np.zeros((2, 1), dtype=np.float32))
    assert done.tolist() == [True, False] and infos[0]["end_reason"] == "diverged"
    assert np.all(np.isfinite(obs)) and np.all(np.isfinite(rew))


def test_bad_task_options_are_named() -> None:
    with pytest.raises(ValueError, match=r"unknown task 'swing'.*balance"):
        HppoEnv("cartpole", "swing")
    with pytest.raises(ValueError, match="duration must be > 0"):
        HppoEnv("cartpole", "balance", task_options={"duration": -1.0})
    with pytest.raises(ValueError, match="duration must be > 0 s and finite, got inf"):
        HppoEnv("cartpole", "balance", task_options={"duration": np.inf})
    with pytest.raises(ValueError, match=r"duration must be at most 100000 s \(an episode\)"):
        HppoEnv("cartpole", "balance", task_options={"duration": 1e20})
    with pytest.raises(ValueError, match="start state must be finite"):
        HppoEnv("cartpole").reset(options={"state": [np.nan, 0, 0, 0]})


def test_render_rgb_array() -> None:
    for plant in ("cartpole", "acrobot"):
        env = HppoEnv(plant, render_mode="rgb_array")
        env.reset(seed=0)
        frame = env.render()
        assert frame is not None and frame.shape == (400, 600, 3) and frame.dtype == np.uint8
        assert frame.min() < 255  # something was drawn


def test_action_repeat_equals_repeated_steps_with_summed_reward() -> None:
    kw = {"plant": "acrobot", "task": "swingup_balance",
          "task_options": {"duration": 0.53, "hold_window": 0.2}}  # fmt: skip
    k, n = 5, 3
    rep = BatchedVecEnv(n, action_repeat=k, **kw)  # type: ignore[arg-type]
    one = BatchedVecEnv(n, **kw)  # type: ignore[arg-type]
    rep.seed(4)
    one.seed(4)
    np.testing.assert_array_equal(rep.reset(), one.reset())
    rng = np.random.default_rng(1)
    for block in range(11):  # 53 periods: 10 full blocks, then the episode ends inside one
        a = rng.uniform(-1, 1, size=(n, 1)).astype(np.float32)
        obs_r, rew_r, done_r, info_r = rep.step(a)
        total = np.zeros(n)
        for _ in range(k):
            obs_o, rew_o, done_o, info_o = one.step(a)
            total += rew_o
            if done_o.any():
                break
        np.testing.assert_allclose(rew_r, total, rtol=1e-6)
        np.testing.assert_array_equal(done_r, done_o)
        np.testing.assert_array_equal(obs_r, obs_o)
        if done_r.any():
            assert block == 10 and info_r[0]["end_reason"] == "time_limit"
            np.testing.assert_array_equal(info_r[0]["terminal_observation"],
                                          info_o[0]["terminal_observation"])  # fmt: skip
            break
    else:
        raise AssertionError("the episode did not end")


def test_action_repeat_must_be_a_positive_integer() -> None:
    with pytest.raises(ValueError, match="action_repeat"):
        BatchedVecEnv(2, action_repeat=0)


def _observation_tables(doc: str) -> list[list[tuple[int, str, float, float]]]:
    """The ``| Num | Observation | Min | Max |`` tables of a docstring, in order."""
    tables: list[list[tuple[int, str, float, float]]] = []
    rows: list[tuple[int, str, float, float]] | None = None
    for line in doc.splitlines():
        if not line.strip().startswith("|"):
            if rows:
                tables.append(rows)
            rows = None
            continue
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if cells[0] == "Num":
            rows = []
        elif rows is not None and cells[0].isdigit():
            rows.append((int(cells[0]), cells[1].split()[0], float(cells[2]), float(cells[3])))
    if rows:
        tables.append(rows)
    return tables


@pytest.mark.parametrize(("table", "plant"), [(0, "cartpole"), (1, "acrobot")])
def test_documented_observation_table_matches_the_env(table: int, plant: str) -> None:
    # HppoEnv's docstring table against what the env observes and its space's bounds
    rows = _observation_tables(HppoEnv.__doc__ or "")[table]
    env = HppoEnv(plant)
    obs, _ = env.reset(seed=0)
    assert [r[0] for r in rows] == list(range(obs.shape[0]))
    np.testing.assert_array_equal(env.observation_space.low, [r[2] for r in rows])
    np.testing.assert_array_equal(env.observation_space.high, [r[3] for r in rows])
    # each documented name is what observe() returns: a state channel, or its cos / sin
    x = np.random.default_rng(0).uniform(-3, 3, size=4)
    names = env.plant.state_names
    want = []
    for _, name, _, _ in rows:
        fn, _, channel = name.partition("_") if name[:4] in ("cos_", "sin_") else ("", "", name)
        v = x[names.index(channel)]
        want.append({"cos": np.cos, "sin": np.sin}.get(fn, float)(v))
    np.testing.assert_allclose(env.plant.observe(x)[0], want, rtol=1e-6)
