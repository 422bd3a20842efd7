"""Physics checks: Gymnasium agreement, energy, batching, linearisation."""

from __future__ import annotations

import control as ct
import gymnasium as gym
import numpy as np
import pytest

from hppo.plants import make_plant, wrap_angle
from hppo.plants.cartpole import from_gymnasium_state


def test_cartpole_matches_gymnasium_cartpole_v1(rng: np.random.Generator) -> None:
    plant = make_plant("cartpole", "gymnasium")
    env = gym.make("CartPole-v1").unwrapped
    steps = 0
    for seed in range(30):
        env.reset(seed=seed)
        x = from_gymnasium_state(env.state)
        for _ in range(500):
            a = int(rng.integers(2))
            env.step(a)
            x = plant.step(x, np.array([[10.0 if a == 1 else -10.0]]))
            ref = from_gymnasium_state(env.state)[0]
            np.testing.assert_allclose(x[0, [0, 1, 3]], ref[[0, 1, 3]], rtol=0, atol=1e-9)
            assert abs(wrap_angle(x[0, 2] - ref[2])) < 1e-9
            steps += 1
            if abs(env.state[0]) > 2.4 or abs(env.state[2]) > 12 * 2 * np.pi / 360:
                break
    assert steps > 300  # the comparison covered real trajectories


def test_acrobot_matches_gymnasium_acrobot_v1(rng: np.random.Generator) -> None:
    plant = make_plant("acrobot", "gymnasium")
    env = gym.make("Acrobot-v1").unwrapped
    for seed in range(10):
        env.reset(seed=seed)
        x = np.array(env.state, dtype=np.float64)[None]
        for _ in range(200):
            a = int(rng.integers(3))
            env.step(a)
            x = plant.step(x, np.array([[a - 1.0]]))
            ref = env.state
            assert np.all(np.abs(wrap_angle(x[0, :2] - ref[:2])) < 1e-9)
            np.testing.assert_allclose(x[0, 2:], ref[2:], rtol=0, atol=1e-9)
    assert plant.velocity_limit == (4 * np.pi, 9 * np.pi)


def _frictionless(plant):  # type: ignore[no-untyped-def]
    fr = {k: 0.0 for k in plant.params.as_dict() if "friction" in k}
    return type(plant)(
        plant.params.replace(**fr), dt=0.01, integrator="rk4", input_limit=plant.input_limit,
        **({"track_limit": plant.track_limit} if plant.name == "cartpole" else {}),
    )  # fmt: skip


def _unwrapped_run(plant, x, steps):  # type: ignore[no-untyped-def]
    from hppo.plants.integrators import integrate

    u = np.zeros((x.shape[0], 1))
    for _ in range(steps):
        x = integrate(plant.dynamics, 0.0, x, u, plant.params, plant.dt)
    return x


def test_energy_conserved_without_input_or_friction(plant) -> None:  # type: ignore[no-untyped-def]
    """RK4, dt = 0.01 s, 10 s, swings of +-0.5 rad (with a rate) about hanging: drift < 1e-6."""
    p = _frictionless(plant)
    ai = list(p.angle_index)
    x0 = np.stack([p.hanging, p.hanging])
    x0[0, ai] += 0.5
    x0[1, ai] -= 0.4
    x0[1, list(p.rate_index)] += 0.3
    e0 = p.energy(x0)
    x = _unwrapped_run(p, x0, 1000)
    drift = np.abs(p.energy(x) - e0) / np.abs(e0)
    assert np.all(drift < 1e-6), drift


def test_energy_drift_of_large_swings_shrinks_at_fourth_order(plant) -> None:  # type: ignore[no-untyped-def]
    """Large swings drift more at one substep; halving the step cuts it ~16x (RK4)."""
    p = _frictionless(plant)
    x0 = p.hanging.copy()
    x0[list(p.angle_index)] += 2.0
    x0 = x0[None]
    e0 = p.energy(x0)[0]
    from hppo.plants.integrators import integrate

    drifts = []
    for substeps in (1, 2):
        x = x0.copy()
        for _ in range(1000):
            x = integrate(p.dynamics, 0.0, x, np.zeros((1, 1)), p.params, 0.01, substeps=substeps)
        drifts.append(abs(p.energy(x)[0] - e0) / abs(e0))
    assert drifts[1] < drifts[0] / 8, drifts


def test_energy_strictly_decreases_with_friction() -> None:
    plant = make_plant("acrobot", "spong1994")  # b1 = b2 = 0.1
    x = np.array([[1.0, 0.5, 0.0, 0.0]])
    energies = [plant.energy(x)[0]]
    for _ in range(300):
        x = plant.step(x, np.zeros((1, 1)))
        energies.append(plant.energy(x)[0])
    assert np.all(np.diff(energies) < 0)
    cp = make_plant("cartpole", "paper", cart_friction=0.2, pole_friction=0.05)
    y = np.array([[0.0, 0.5, 1.0, 0.0]])
    e = [cp.energy(y)[0]]
    for _ in range(300):
        y = cp.step(y, np.zeros((1, 1)))
        e.append(cp.energy(y)[0])
    assert np.all(np.diff(e) < 0)


def test_batch_equals_row_by_row(plant, rng: np.random.Generator) -> None:  # type: ignore[no-untyped-def]
    x = rng.uniform(-3, 3, size=(64, 4))
    u = rng.uniform(-1, 1, size=(64, 1)) * plant.input_limit
    batch = plant.step(x, u)
    rows = np.concatenate([plant.step(x[i : i + 1], u[i : i + 1]) for i in range(64)])
    np.testing.assert_array_equal(batch, rows)
    f = plant.derivatives(x, u)
    np.testing.assert_array_equal(
        f, np.concatenate([plant.derivatives(x[i], u[i]) for i in range(64)])
    )


def test_batched_parameters_equal_per_row_plants(rng: np.random.Generator) -> None:
    plant = make_plant("acrobot", "paper")
    masses = rng.uniform(0.5, 1.5, size=8)
    params = plant.params.replace(link_mass_2=masses)
    x = rng.uniform(-1, 1, size=(8, 4))
    u = rng.uniform(-5, 5, size=(8, 1))
    batch = plant.step(x, u, params=params)
    for i in range(8):
        row = plant.step(x[i : i + 1], u[i : i + 1], params=params.row(i))
        np.testing.assert_allclose(batch[i], row[0], rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("where", ["upright", "hanging"])
def test_analytic_linearisation_equals_python_control(plant, where: str) -> None:  # type: ignore[no-untyped-def]
    A, B = plant.linearize(where)
    sys = ct.nlsys(plant.nlsys_update, None, inputs=1, states=4)
    lin = sys.linearize(plant.equilibria()[where], 0)
    np.testing.assert_allclose(A, lin.A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, lin.B, rtol=1e-6, atol=1e-6)


def test_equilibria_are_equilibria(plant) -> None:  # type: ignore[no-untyped-def]
    for name, x in plant.equilibria().items():
        f = plant.derivatives(x, np.zeros(1))
        np.testing.assert_allclose(f, 0.0, atol=1e-12, err_msg=name)
    assert plant.verticality(plant.upright)[0] == pytest.approx(1.0)
    assert plant.verticality(plant.hanging)[0] == pytest.approx(-1.0)
    np.testing.assert_allclose(plant.angle_errors(plant.upright), 0.0, atol=1e-15)


def test_upright_is_unstable_and_hanging_is_not(plant) -> None:  # type: ignore[no-untyped-def]
    up = np.linalg.eigvals(plant.linearize("upright")[0]).real.max()
    down = np.linalg.eigvals(plant.linearize("hanging")[0]).real.max()
    assert up > 1.0
    assert down <= 1e-9


def test_linearize_rejects_non_equilibrium(plant) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ValueError, match="equilibrium"):
        plant.linearize(np.array([0.3, 0.3, 0.3, 0.3]))


def test_observation_round_trip(plant, rng: np.random.Generator) -> None:  # type: ignore[no-untyped-def]
    x = rng.uniform(-3, 3, size=(32, 4))
    ai = list(plant.angle_index)
    x[:, ai] = wrap_angle(x[:, ai])
    np.testing.assert_allclose(plant.state_from_obs(plant.observe(x)), x, atol=1e-12)


def test_wrap_angle_range() -> None:
    a = np.array([-3 * np.pi, -np.pi, 0.0, np.pi, 3 * np.pi, 7.0])
    w = wrap_angle(a)
    assert np.all(w > -np.pi) and np.all(w <= np.pi)
    np.testing.assert_allclose(np.cos(w), np.cos(a), atol=1e-12)


PRESET_PAIRS = [("cartpole", "paper"), ("cartpole", "gymnasium"), ("acrobot", "paper"),
                ("acrobot", "gymnasium")]  # fmt: skip


@pytest.mark.parametrize("name,preset", PRESET_PAIRS)
@pytest.mark.parametrize("substeps", [1, 3])
def test_compiled_step_equals_the_numpy_integrator(name: str, preset: str, substeps: int) -> None:
    """``Plant.step`` (one compiled loop) == the generic numpy integrator on ``dynamics``."""
    from hppo.plants.integrators import integrate

    plant = make_plant(name, preset, substeps=substeps)
    rng = np.random.default_rng(7)
    x = rng.uniform(-3, 3, size=(50, 4))
    u = rng.uniform(-1, 1, size=(50, 1)) * plant.input_limit
    w = rng.normal(size=(50, 2))
    got = plant.step(x, u, w=w)
    ref = integrate(plant.dynamics, 0.0, x, u, plant.params, plant.dt, method=plant.integrator,
                    substeps=substeps, w=w)  # fmt: skip
    ai, ri = list(plant.angle_index), list(plant.rate_index)
    ref[:, ai] = wrap_angle(ref[:, ai])
    if plant.velocity_limit is not None:
        ref[:, ri] = np.clip(ref[:, ri], -np.array(plant.velocity_limit), plant.velocity_limit)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_per_row_parameters_must_match_the_batch() -> None:
    # the compiled loop does not bounds-check: a short parameter table must be refused
    plant = make_plant("cartpole", "paper")
    params = plant.params.replace(pole_mass=np.array([0.5, 0.6, 0.7]))
    with pytest.raises(ValueError, match="3 rows for a batch of 5"):
        plant.step(np.zeros((5, 4)), np.zeros((5, 1)), params=params)
    with pytest.raises(ValueError, match="3 rows for a batch of 2"):
        plant.dynamics(0.0, np.zeros((2, 4)), np.zeros((2, 1)), params)
