"""Switch rules and the SwitchedController."""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
import pytest

from hppo.controllers.base import Controller
from hppo.controllers.errors import state_error
from hppo.controllers.linear import lqr_design
from hppo.controllers.switched import ModeTracker, SwitchedController
from hppo.controllers.switching import (
    DEFAULT_LEVELSET_C,
    DEFAULT_LEVELSET_RELEASE_C,
    LevelSetSwitch,
    VerticalitySwitch,
    default_lqr_weights,
    make_switch,
)
from hppo.plants import make_plant
from hppo.types import FloatArray


@pytest.fixture(scope="module")
def cartpole() -> Any:
    return make_plant("cartpole", "paper")


@pytest.fixture(scope="module")
def acrobot() -> Any:
    return make_plant("acrobot", "paper")


def cp_states(theta: list[float]) -> FloatArray:
    th = np.asarray(theta)
    return np.column_stack([np.zeros_like(th), np.zeros_like(th), th, np.zeros_like(th)])


def test_verticality_latches(cartpole: Any) -> None:
    rule = VerticalitySwitch(cartpole, threshold=0.9)
    x = cp_states([np.pi, 0.0, np.pi - 0.2])  # v = 1, -1, cos(0.2) = 0.98
    b = rule.update(x, np.zeros(3, bool))
    assert b.tolist() == [True, False, True]
    # once balancing, falling to hanging does not switch back
    assert rule.update(cp_states([0.0, 0.0, 0.0]), b).tolist() == [True, False, True]


def test_hysteresis_release(cartpole: Any) -> None:
    rule = make_switch("hysteresis", cartpole)
    assert (rule.threshold, rule.release, rule.latch) == (0.95, 0.8, False)
    v = np.array([0.97, 0.9, 0.9, 0.7])
    x = cp_states(np.arccos(-v).tolist())
    b = rule.update(x, np.array([False, False, True, True]))
    # on above 0.95; between release and threshold keep the mode; below 0.8 fall back
    assert b.tolist() == [True, False, True, False]


def test_levelset_matches_hand_computation(acrobot: Any) -> None:
    Q, R = default_lqr_weights(acrobot)
    A, B = acrobot.linearize("upright")
    _, P, _ = lqr_design(A, B, Q, R)
    rule = make_switch("levelset", acrobot, c=2.0, release_c=5.0)
    assert isinstance(rule, LevelSetSwitch)
    np.testing.assert_allclose(rule.P, P)
    x = np.array([[np.pi + 0.05, -0.03, 0.1, -0.2], [-np.pi + 0.01, 2 * np.pi - 0.02, 0.0, 0.1]])
    e = np.array([[0.05, -0.03, 0.1, -0.2], [0.01, -0.02, 0.0, 0.1]])
    np.testing.assert_allclose(state_error(acrobot, x), e, atol=1e-12)
    V = np.array([ei @ P @ ei for ei in e])
    np.testing.assert_allclose(rule.value(x), V)
    assert rule.update(x, np.zeros(2, bool)).tolist() == (V < 2.0).tolist()


def test_levelset_fallback_and_latch(cartpole: Any) -> None:
    P = np.eye(4)
    x = np.array([[0.0, 0.0, np.pi, 0.5], [0.0, 0.0, np.pi, 2.0], [0.0, 0.0, np.pi, 3.0]])
    latched = LevelSetSwitch(cartpole, P, c=1.0)  # V = 0.25, 4, 9
    assert latched.update(x, np.array([False, True, True])).tolist() == [True, True, True]
    fb = LevelSetSwitch(cartpole, P, c=1.0, release_c=5.0)
    assert fb.update(x, np.array([False, True, True])).tolist() == [True, True, False]
    assert fb.update(x, np.array([False, False, False])).tolist() == [True, False, False]


@pytest.mark.parametrize(
    ("kind", "params", "match"),
    [
        ("bogus", {}, "kind must be one of"),
        ("verticality", {"threshold": 1.5}, "threshold must be in"),
        ("hysteresis", {"release": 0.99}, "release must be in"),
        ("verticality", {"latch": True, "release": 0.5}, "latch"),
        ("levelset", {"c": -1.0}, "c must be"),
        ("levelset", {"c": 2.0, "release_c": 1.0}, "release_c must be >="),
        ("levelset", {"P": np.ones((3, 3))}, "P must have shape"),
        ("levelset", {"handover": -0.1}, "handover must be a time constant >= 0 s"),
        ("verticality", {"handover": np.nan}, "handover must be a time constant >= 0 s"),
        ("hysteresis", {"handover": np.inf}, "handover must be a time constant >= 0 s"),
    ],
)
def test_bad_switch_arguments(cartpole: Any, kind: str, params: dict[str, Any], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        make_switch(kind, cartpole, **params)


class Const(Controller):
    """u = value; counts reset_rows calls per row."""

    name: ClassVar[str] = "const"

    def __init__(self, plant: Any, value: float) -> None:
        super().__init__(plant)
        self.value = value
        self.resets = np.zeros(0, int)

    def reset(self, n: int) -> None:
        self.resets = np.zeros(n, int)
        super().reset(n)

    def reset_rows(self, rows: np.ndarray) -> None:
        self.resets[rows] += 1

    def control(self, x: FloatArray) -> FloatArray:
        return np.full(x.shape[0], self.value)


def test_switched_controller_bookkeeping(cartpole: Any) -> None:
    sw, bal = Const(cartpole, -5.0), Const(cartpole, 7.0)
    rule = VerticalitySwitch(cartpole, threshold=0.9, release=0.5)
    ctrl = SwitchedController(cartpole, sw, bal, rule)
    seq = [[0.0, np.pi], [np.pi, np.pi], [0.0, np.pi], [np.pi, 0.0]]
    us = [ctrl.control(cp_states(th)) for th in seq]
    np.testing.assert_allclose(us, [[-5, 7], [7, 7], [-5, 7], [7, -5]])
    assert ctrl.n_switches.tolist() == [3, 2]
    assert ctrl.first_switch_step.tolist() == [1, 0]
    assert ctrl.mode.tolist() == [1, 0]
    ctrl.reset_rows(np.array([1]))
    assert ctrl.n_switches.tolist() == [3, 0]
    assert ctrl.first_switch_step.tolist() == [1, -1]
    assert sw.resets.tolist() == [1, 2] and bal.resets.tolist() == [1, 2]


def test_the_hand_over_goes_on_from_the_input_applied_and_decays(cartpole: Any) -> None:
    """At a switch the input stays; the difference shrinks by exp(-dt / handover) a period.

    Row 0 switches at its second call, falls back and switches again; row 1 starts
    upright, so its first input is the balancer's (nothing was applied before).
    """
    lim, h = cartpole.input_limit, 0.05
    f = np.exp(-cartpole.dt / h)
    rule = VerticalitySwitch(cartpole, threshold=0.9, release=0.5, handover=h)
    assert rule.describe()["handover"] == h and rule.rule().carry == f
    ctrl = SwitchedController(cartpole, Const(cartpole, -0.5 * lim), Const(cartpole, 0.7 * lim),
                              rule)  # fmt: skip
    seq = [[th, np.pi] for th in (0.0, np.pi, np.pi, np.pi, 0.0, np.pi, np.pi)]  # upright: pi
    us = np.array([ctrl.control(cp_states(th)) for th in seq]) / lim
    # the swing-up's -0.5, then the balancer's 0.7 with -1.2 carried, shrinking
    want0 = [-0.5, -0.5, 0.7 - 1.2 * f, 0.7 - 1.2 * f**2, -0.5, -0.5, 0.7 - 1.2 * f]
    np.testing.assert_allclose(us[:, 0], want0, atol=1e-6)
    np.testing.assert_allclose(us[:, 1], 0.7, atol=1e-6)
    ctrl.reset_rows(np.array([0]))
    assert ctrl.modes.carry[0] == 0.0
    # without the hand-over the input jumps at once
    ctrl0 = SwitchedController(cartpole, Const(cartpole, -0.5 * lim), Const(cartpole, 0.7 * lim),
                               VerticalitySwitch(cartpole, threshold=0.9, release=0.5))  # fmt: skip
    us0 = [ctrl0.control(cp_states(th))[0] / lim for th in seq[:3]]
    np.testing.assert_allclose(us0, [-0.5, 0.7, 0.7], atol=1e-6)
    # a swing-up beyond the limit: what was applied is the limit, and that is carried
    ctrl2 = SwitchedController(cartpole, Const(cartpole, -2.0 * lim), Const(cartpole, 0.7 * lim),
                               VerticalitySwitch(cartpole, threshold=0.9, handover=h))  # fmt: skip
    us2 = [ctrl2.control(cp_states(th))[0] / lim for th in seq[:3]]
    np.testing.assert_allclose(us2, [-2.0, -1.0, 0.7 - 1.7 * f], atol=1e-6)


def test_the_hand_over_in_an_episode_is_continuous_and_reaches_the_balancer() -> None:
    """The acrobot's energy swing-up and LQR, compiled: no jump at the switch, then LQR."""
    from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
    from hppo.controllers.lqr import LQRController
    from hppo.disturbances import Disturbance
    from hppo.envs.rollout import Trajectory, evaluation_batch, run_episodes, seed_rows
    from hppo.envs.tasks import TaskSpec

    plant = make_plant("acrobot", "paper")
    jumps = {}
    for h in (0.0, 0.1):
        lqr = LQRController(plant)
        rule = make_switch("levelset", plant, swingup="energy", handover=h)
        ctrl = SwitchedController(plant, AcrobotEnergySwingUp(plant), lqr, rule)
        spec = TaskSpec("swingup_balance", duration=10.0)
        batch = evaluation_batch(plant, spec, Disturbance(), 1)
        seed_rows(batch, 0, np.zeros(4))
        traj = Trajectory.empty(1, batch.task.max_steps)
        ends = run_episodes(batch, ctrl, batch.task.max_steps, trajectory=traj, compiled=True)
        k = int(ctrl.first_switch_step[0])  # the first balancing period (update k acts in it)
        assert k > 0 and ends.steps[0] > k + 200 and (traj.mode[0, k : k + 200] == 1).all(), h
        u, x = traj.u[0], traj.x[0]
        jumps[h] = abs(u[k] - u[k - 1])
        lim = plant.input_limit
        own = np.clip(lqr.control(x[k : k + 200]), -lim, lim)  # LQR's input at those states
        # (LQR acts on float32 observations, so its own input here is off by ~1e-6)
        carried = (u[k : k + 200] - own) / lim
        if h:  # what is carried shrinks by exp(-dt / h) each period
            m = np.abs(carried) > 1e-2  # not where LQR's input saturates the sum
            ratio = carried[1:][m[1:] & m[:-1]] / carried[:-1][m[1:] & m[:-1]]
            np.testing.assert_allclose(ratio, np.exp(-plant.dt / h), rtol=1e-3)
        else:
            np.testing.assert_allclose(carried, 0.0, atol=1e-5)
    assert jumps[0.1] < 1e-5 * plant.input_limit < 0.1 < jumps[0.0]


def test_mode_tracker_changes_only_allowed_rows_and_resets_by_mask(cartpole: Any) -> None:
    modes = ModeTracker(VerticalitySwitch(cartpole, threshold=0.9, release=0.5), 3)
    up, down = np.pi, 0.0
    change = modes.update(cp_states([up, up, down]), allowed=np.array([True, False, True]))
    assert change.tolist() == [1, 0, 0] and modes.mode.tolist() == [True, False, False]
    change = modes.update(cp_states([down, up, up]))
    assert change.tolist() == [-1, 1, 1]
    assert modes.n_switches.tolist() == [2, 1, 1]
    assert modes.first_switch_step.tolist() == [0, 1, 1]  # the first switch is kept
    modes.reset_rows(np.array([False, True, False]))
    assert modes.mode.tolist() == [False, False, True]
    assert modes.n_switches.tolist() == [2, 0, 1] and modes.first_switch_step.tolist() == [0, -1, 1]
    modes.update(cp_states([down, up, up]))
    assert modes.first_switch_step.tolist() == [0, 0, 1]  # row 1 counts from its new start


class ObsOnlyPolicy:
    """An SB3-like policy that only offers predict (as PPO will)."""

    def __init__(self, action: float) -> None:
        self.action = action
        self.calls: list[np.ndarray | None] = []

    def predict(
        self, obs: Any, state: Any = None, episode_start: Any = None, deterministic: bool = True
    ) -> tuple[np.ndarray, None]:
        self.calls.append(None if episode_start is None else np.asarray(episode_start))
        return np.full((len(obs), 1), self.action, dtype=np.float32), None


def test_switched_predict_with_policy_child(cartpole: Any) -> None:
    policy = ObsOnlyPolicy(-0.25)
    bal = Const(cartpole, 10.0)  # 10 N of 20 N -> action 0.5
    ctrl = SwitchedController(cartpole, policy, bal, VerticalitySwitch(cartpole, threshold=0.9))
    obs = cartpole.observe(cp_states([0.0, np.pi - 0.1, np.pi]))
    a, state = ctrl.predict(obs, None, np.array([True, True, True]))
    assert state is None and a.dtype == np.float32 and a.shape == (3, 1)
    np.testing.assert_allclose(a[:, 0], [-0.25, 0.5, 0.5])
    assert ctrl.first_switch_step.tolist() == [-1, 0, 0]
    # a new episode in row 1 resets its mode before the action is computed
    obs2 = cartpole.observe(cp_states([0.0, 0.0, 0.0]))
    a, _ = ctrl.predict(obs2, None, np.array([False, True, False]))
    np.testing.assert_allclose(a[:, 0], [-0.25, -0.25, 0.5])
    assert ctrl.mode.tolist() == [0, 0, 1]
    assert policy.calls[-1] is not None and policy.calls[-1].tolist() == [False, True, False]


def test_switched_rejects_bad_children(cartpole: Any) -> None:
    with pytest.raises(TypeError, match="swingup"):
        SwitchedController(
            cartpole, object(), Const(cartpole, 0.0), make_switch("verticality", cartpole)
        )
    with pytest.raises(TypeError, match="rule"):
        SwitchedController(cartpole, Const(cartpole, 0.0), Const(cartpole, 0.0), object())  # type: ignore[arg-type]


def test_levelset_default_level_per_preset(acrobot: Any, cartpole: Any) -> None:
    assert make_switch("levelset", acrobot).c == 24.0  # the hybrid's
    assert make_switch("levelset", acrobot, "energy").c == 8.0  # the energy swing-up's
    assert make_switch("levelset", make_plant("acrobot", "spong1994")).c == 20.0
    assert make_switch("levelset", cartpole).c == 10.0
    assert make_switch("levelset", make_plant("cartpole", "gymnasium")).c == 1.0
    assert make_switch("levelset", acrobot, c=3.0).c == 3.0


def test_levelset_release_per_preset_falls_back_on_the_acrobots_hybrid(acrobot: Any) -> None:
    real = make_plant("acrobot", "realaigym")
    rule = make_switch("levelset", real)
    key = ("acrobot", "realaigym")
    assert (rule.c, rule.release_c) == (DEFAULT_LEVELSET_C[key], DEFAULT_LEVELSET_RELEASE_C[key])
    assert rule.release_c is not None and rule.release_c > rule.c
    # a row handed over at V < c falls back to swing-up once V exceeds release_c, not before
    up = real.upright
    e = np.array([1.0, 0.0, 0.0, 0.0])
    levels = np.array([0.5 * rule.c, 0.5 * (rule.c + rule.release_c), 1.5 * rule.release_c])
    scale = np.sqrt(levels / (e @ rule.P @ e))
    x = up + scale[:, None] * e
    np.testing.assert_allclose(rule.value(x), levels)
    np.testing.assert_array_equal(rule.update(x, np.zeros(3, dtype=bool)), [True, False, False])
    np.testing.assert_array_equal(rule.update(x, np.ones(3, dtype=bool)), [True, True, False])
    # the paper acrobot's hybrid falls back too, its energy swing-up and the other presets
    # stay latched; .inf latches on realaigym too
    assert (make_switch("levelset", acrobot).release_c, make_switch("levelset", acrobot).c) == (
        100.0, 24.0)  # fmt: skip
    assert make_switch("levelset", acrobot, "energy").release_c is None
    for plant in (make_plant("acrobot", "spong1994"), make_plant("cartpole", "paper")):
        assert make_switch("levelset", plant).release_c is None
    latched = make_switch("levelset", real, release_c=float("inf"))
    assert latched.release_c is None and latched.describe()["release_c"] is None
    assert latched.update(x[2:], np.ones(1, dtype=bool))[0]
    # a level given above the default fall-back latches rather than refusing the default
    # (it raised "release_c must be >= c"); one given below keeps the fall-back
    assert make_switch("levelset", real, c=2 * rule.release_c).release_c is None
    assert make_switch("levelset", real, c=10.0).release_c == rule.release_c
