"""Disturbances act where they should, draw only from the given generators, and repeat."""

from __future__ import annotations

import numpy as np
import pytest

from hppo.disturbances import make_disturbance
from hppo.envs import BatchedVecEnv, HppoEnv
from hppo.plants import make_plant


def _rngs(seed: int, n: int) -> list[np.random.Generator]:
    return [np.random.default_rng(seed + i) for i in range(n)]


def test_sensor_noise_never_changes_true_state() -> None:
    d = make_disturbance(
        "sensor_noise", angle_std=0.03, rate_std=0.04, position_std=0.01, velocity_std=0.02
    )
    plant = make_plant("cartpole")
    d.bind(plant, 5)
    x = np.random.default_rng(0).normal(size=(5, 4))
    x_copy = x.copy()
    y = d.measure(x, _rngs(0, 5))
    np.testing.assert_array_equal(x, x_copy)
    assert np.all(y != x)
    # inside an env: the trajectory of the true state equals the noiseless one
    clean, noisy = HppoEnv("acrobot"), HppoEnv("acrobot", disturbance="sensor_noise")
    clean.reset(seed=3)
    noisy.reset(seed=3)
    for _ in range(50):
        a = np.array([0.3], dtype=np.float32)
        oc, *_, ic = clean.step(a)
        on, *_, inn = noisy.step(a)
        np.testing.assert_array_equal(ic["state"], inn["state"])
    assert not np.allclose(oc, on)


def test_sensor_noise_has_the_configured_spread() -> None:
    d = make_disturbance("sensor_noise", angle_std=0.01, rate_std=0.05, position_std=0.0,
                         velocity_std=0.2)  # fmt: skip
    d.bind(make_plant("cartpole"), 4000)
    y = d.measure(np.zeros((4000, 4)), _rngs(0, 4000))
    np.testing.assert_allclose(y.std(axis=0), [0, 0.2, 0.01, 0.05], rtol=0.05, atol=1e-12)
    d.bind(make_plant("acrobot"), 4000)  # (theta1, theta2, rate1, rate2)
    y = d.measure(np.zeros((4000, 4)), _rngs(0, 4000))
    np.testing.assert_allclose(y.std(axis=0), [0.01, 0.01, 0.05, 0.05], rtol=0.05)


@pytest.mark.parametrize("plant_name", ["cartpole", "acrobot"])
def test_pulse_changes_momentum_by_magnitude_times_duration(plant_name: str) -> None:
    # zero gravity and friction, zero input: only the pulse changes the momentum
    # of the pushed coordinate (cart: total horizontal momentum; acrobot: the
    # angular momentum about the shoulder)
    plant = make_plant(plant_name, "paper", gravity=1e-12)
    magnitude, start, duration = 5.0, 0.05, 0.1
    env = HppoEnv(plant, "swingup_balance", disturbance="impulse",
                  disturbance_options={"magnitude": magnitude, "start": start,
                                       "duration": duration})  # fmt: skip
    env.reset(seed=0, options={"state": np.array([0.0, 0.0, 0.0, 0.0]) + plant.hanging})
    p0 = plant.momentum(env.batch.x)[0, 0]
    for _ in range(30):
        env.step(np.zeros(1, dtype=np.float32))
    p1 = plant.momentum(env.batch.x)[0, 0]
    assert p1 - p0 == pytest.approx(magnitude * duration, rel=1e-6)


def test_pulse_is_off_outside_its_window() -> None:
    d = make_disturbance("impulse", magnitude=5.0, start=5.0, duration=0.1)
    t = np.array([4.99, 5.0, 5.05, 5.09, 5.1, 6.0])
    w = d.force(t)
    assert w is not None
    assert w[:, 0].tolist() == [0.0, 5.0, 5.0, 5.0, 0.0, 0.0]
    assert np.all(w[:, 1] == 0)


@pytest.mark.parametrize(
    "name", ["sensor_noise", "random_init", "param_mismatch", "actuator", "combined"]
)
def test_same_seed_same_disturbance(name: str) -> None:
    opts = {"actuator": {"noise_std": 1.0, "delay_steps": 2},
            "combined": {"parts": {"impulse": {"start": 0.1}, "sensor_noise": {},
                                   "param_mismatch": {"error": 0.2}}}}.get(name, {})  # fmt: skip

    def run(seed: int) -> np.ndarray:
        vec = BatchedVecEnv(4, "acrobot", "swingup_balance", disturbance=name,
                            disturbance_options=opts)  # fmt: skip
        vec.seed(seed)
        out = [vec.reset()]
        for _ in range(40):
            out.append(vec.step(np.full((4, 1), 0.5, dtype=np.float32))[0])
        return np.array(out)

    np.testing.assert_array_equal(run(7), run(7))
    assert not np.array_equal(run(7), run(8))


def test_disturbances_draw_only_from_the_given_generators() -> None:
    np.random.seed(0)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # type: ignore[index]  # noqa: NPY002
    parts = {"sensor_noise": {}, "random_init": {}, "actuator": {"noise_std": 0.5}}
    vec = BatchedVecEnv(3, "cartpole", disturbance="combined", disturbance_options={"parts": parts})
    vec.seed(1)
    vec.reset()
    for _ in range(10):
        vec.step(np.zeros((3, 1), dtype=np.float32))
    after = np.random.get_state()[1]  # type: ignore[index]  # noqa: NPY002
    np.testing.assert_array_equal(before, after)  # the global generator was never touched


def test_param_mismatch_changes_plant_not_model() -> None:
    plant = make_plant("cartpole", "paper")
    d = make_disturbance("param_mismatch", error=0.2, random=False, friction=0.05)
    d.bind(plant, 2)
    true = d.params()
    assert np.allclose(true.pole_mass, 0.5 * 1.2)
    assert np.allclose(true.pole_length, 0.5 * 1.2)
    assert np.allclose(true.pole_friction, 0.05)
    assert plant.params.pole_mass == 0.5  # the controller's model is untouched
    rd = make_disturbance("param_mismatch", error=0.1)
    rd.bind(plant, 500)
    rd.reset_rows(np.arange(500), np.zeros((500, 4)), _rngs(0, 500))
    m = np.asarray(rd.params().cart_mass)
    assert m.shape == (500,) and m.min() >= 0.9 and m.max() <= 1.1 and m.std() > 0.03


def test_param_mismatch_model_draws_are_realaigym_model_test_runs() -> None:
    """With ``model_draws`` an episode may be one run of RealAIGym's model test instead: the
    nominal plant with one parameter changed, drawn uniformly in that test's range; without
    it the scales draw as before (the rows' generators give the same numbers)."""
    from hppo.plants.acrobot import REALAIGYM_MODEL_PARAMETERS, realaigym_ranges

    plant = make_plant("pendubot", "realaigym")
    nominal, n = plant.params, 2000
    d = make_disturbance("param_mismatch", model_draws=0.6)
    d.bind(plant, n)
    d.reset_rows(np.arange(n), np.zeros((n, 4)), _rngs(0, n))
    p = d.params()
    fields = ("link_mass_1", "link_mass_2", "link_com_1", "link_com_2", "link_inertia_1",
              "link_inertia_2", "joint_friction_1", "joint_friction_2", "coulomb_friction_1",
              "coulomb_friction_2", "motor_inertia", "link_length_1")  # fmt: skip
    true = {f: np.broadcast_to(getattr(p, f), n) for f in fields}
    # a model-test row keeps its lengths and first-link mass, and has no added friction
    test_rows = true["link_length_1"] == nominal.link_length_1
    assert 0.5 < test_rows.mean() < 0.7
    scaled = ~test_rows  # the others: masses and lengths scaled, friction added
    assert np.all(true["joint_friction_2"][scaled] == 0.02)
    kinds = []
    for i in np.flatnonzero(test_rows):
        q = nominal.replace(**{f: float(true[f][i]) for f in fields})
        # RealAIGym's primitives: m1 r1 moves r1, m2 r2 moves r2, m2 keeps r2 (inertias
        # about the joints); exactly one of them may differ from the nominal plant
        moved = {"Ir": q.motor_inertia, "m1r1": q.link_com_1, "I1": q.link_inertia_pivot_1,
                 "b1": q.joint_friction_1, "cf1": q.coulomb_friction_1, "m2r2": q.link_com_2,
                 "m2": q.link_mass_2, "I2": q.link_inertia_pivot_2, "b2": q.joint_friction_2,
                 "cf2": q.coulomb_friction_2}  # fmt: skip
        base = {"Ir": 0.0, "m1r1": nominal.link_com_1, "I1": nominal.link_inertia_pivot_1,
                "b1": 0.0, "cf1": 0.0, "m2r2": nominal.link_com_2, "m2": nominal.link_mass_2,
                "I2": nominal.link_inertia_pivot_2, "b2": 0.0, "cf2": 0.0}  # fmt: skip
        assert q.link_mass_1 == nominal.link_mass_1
        off = [k for k in moved if not np.isclose(moved[k], base[k], rtol=1e-12, atol=1e-15)]
        assert len(off) <= 1, (i, off)
        if off:
            (k,) = off
            lo, hi = realaigym_ranges()[k]
            level = moved[k] / base[k] if base[k] else moved[k]
            assert lo - 1e-12 <= level <= hi + 1e-12, (k, level)
            kinds.append(k)
    assert set(kinds) == set(REALAIGYM_MODEL_PARAMETERS)  # every parameter is drawn
    # model_draws=0 draws exactly what param_mismatch drew before it existed
    a, b = make_disturbance("param_mismatch"), make_disturbance("param_mismatch", model_draws=0.0)
    for x in (a, b):
        x.bind(plant, 50)
        x.reset_rows(np.arange(50), np.zeros((50, 4)), _rngs(3, 50))
    np.testing.assert_array_equal(a.params().link_mass_2, b.params().link_mass_2)
    # the run's metadata says what was drawn
    assert "model_parameters" not in a.describe() and a.describe()["model_draws"] == 0
    assert d.describe()["model_parameters"] == list(REALAIGYM_MODEL_PARAMETERS)
    for bad, msg in ((1.5, "probability in \\[0, 1\\]"), (-0.1, "probability")):
        with pytest.raises(ValueError, match=msg):
            make_disturbance("param_mismatch", model_draws=bad)
    with pytest.raises(ValueError, match="acrobot and the pendubot, not cartpole"):
        make_disturbance("param_mismatch", model_draws=0.5).bind(make_plant("cartpole"), 2)


def test_actuator_saturation_and_delay() -> None:
    plant = make_plant("acrobot", "paper")
    d = make_disturbance("actuator", saturation=0.5, noise_std=0.0, delay_steps=2)
    d.bind(plant, 1)
    d.reset_rows(np.array([0]), np.zeros((1, 4)), _rngs(0, 1))
    out = [float(d.actuate(np.array([[u]]), _rngs(0, 1))[0, 0]) for u in (8.0, 1.0, -2.0, 3.0)]
    assert out == [0.0, 0.0, 5.0, 1.0]  # two steps late, clipped to 0.5 * 10 N m


def test_random_init_spreads_start() -> None:
    vec = BatchedVecEnv(200, "acrobot", "swingup_balance", disturbance="random_init",
                        disturbance_options={"angle": 1.0, "rate": 0.5})  # fmt: skip
    vec.seed(0)
    vec.reset()
    x = vec.batch.x
    assert np.abs(x[:, 0]).max() > 0.9 and np.abs(x[:, 2]).max() > 0.45
    assert np.abs(x[:, 2]).max() <= 0.55


@pytest.mark.parametrize(
    ("name", "opts", "pattern"),
    [("impulse", {"duration": 0.0}, "impulse.duration"),
     ("sensor_noise", {"rate_std": -0.1}, "sensor_noise.rate_std"),
     ("param_mismatch", {"error": 1.5}, "param_mismatch.error"),
     ("actuator", {"delay_steps": -1}, "actuator.delay_steps"),
     ("wind", {}, r"unknown disturbance 'wind'.*impulse")],
)  # fmt: skip
def test_bad_disturbance_settings_are_named(name: str, opts: dict, pattern: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(ValueError, match=pattern):
        make_disturbance(name, **opts)


def test_descriptions_name_only_the_channels_the_plant_has() -> None:
    # the report's scenario text comes from describe(): no cart channels on an acrobot
    for name, keys in (("random_init", {"position", "velocity"}),
                       ("sensor_noise", {"position_std", "velocity_std"})):  # fmt: skip
        d = make_disturbance(name)
        if name == "random_init":  # unbound: every kind it was given
            assert keys <= set(d.describe())
        d.bind(make_plant("acrobot"), 1)
        assert not keys & set(d.describe())
        assert len([k for k in d.describe() if k.startswith(("angle", "rate"))]) == 2
        d.bind(make_plant("cartpole"), 1)
        assert keys <= set(d.describe())


def test_the_push_has_one_default_per_plant() -> None:
    from hppo.disturbances.pushes import IMPULSE_MAGNITUDE

    d = make_disturbance("impulse")
    assert d.describe()["magnitude"] is None  # unbound: not known yet
    for name in ("cartpole", "acrobot"):
        d.bind(make_plant(name), 1)
        w = d.force(np.array([5.05]))
        assert w is not None and w[0, 0] == IMPULSE_MAGNITUDE[name] == d.describe()["magnitude"]
    given = make_disturbance("impulse", magnitude=1.5)
    given.bind(make_plant("acrobot"), 1)
    assert given.describe()["magnitude"] == 1.5
