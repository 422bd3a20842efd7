"""The pendubot: the acrobot's equations with the torque on the shoulder."""

from __future__ import annotations

import numpy as np
import pytest

from hppo.plants import PLANTS, Acrobot, Pendubot, equations, make_plant, wrap_angle
from hppo.plants.acrobot import PRESETS as ACROBOT_PRESETS


@pytest.fixture(params=["realaigym", "paper"])
def pendubot(request: pytest.FixtureRequest) -> Pendubot:
    p = make_plant("pendubot", request.param)
    assert isinstance(p, Pendubot)
    return p


def _states(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-6, 6, (n, 2))])


def test_default_preset_is_realaigym_with_the_acrobots_parameters() -> None:
    p = make_plant("pendubot")
    ref = ACROBOT_PRESETS["realaigym"]
    assert (p.preset, p.dt, p.integrator, p.input_limit) == ("realaigym", 0.002, "rk4", 6.0)
    assert p.params == ref["params"]
    assert p.params.motor_inertia == 0.0
    assert p.params.joint_friction_1 == p.params.joint_friction_2 == 0.0
    assert p.params.coulomb_friction_1 == p.params.coulomb_friction_2 == 0.0
    assert PLANTS["pendubot"] is Pendubot and Pendubot.kernel != Acrobot.kernel


def test_unknown_preset_is_a_one_line_error() -> None:
    with pytest.raises(ValueError, match=r"unknown pendubot preset 'spong1994'; choose one of "
                                         r"\['paper', 'realaigym'\]"):  # fmt: skip
        make_plant("pendubot", "spong1994")


def test_derivatives_are_the_acrobots_with_the_torque_on_the_shoulder(
    pendubot: Pendubot, rng: np.random.Generator
) -> None:
    """The pendubot with input u == the acrobot with u = 0 and a generalised force u on joint 1."""
    acrobot = Acrobot(pendubot.params, dt=pendubot.dt, input_limit=pendubot.input_limit)
    x = _states(rng, 64)
    u = rng.uniform(-6, 6, (64, 1))
    w = rng.normal(size=(64, 2))
    got = pendubot.derivatives(x, u, w=w)
    ref = acrobot.derivatives(x, np.zeros((64, 1)), w=w + np.column_stack([u[:, 0], 0 * u[:, 0]]))
    np.testing.assert_array_equal(got, ref)
    # the torque changes both accelerations, unlike a torque on the elbow
    assert not np.allclose(got, acrobot.derivatives(x, u, w=w))


def test_batched_kernel_equals_the_scalar_equations(
    pendubot: Pendubot, rng: np.random.Generator
) -> None:
    """The compiled batch derivative == :func:`equations.pendubot` (plain Python) per row."""
    x = _states(rng, 32)
    u = rng.uniform(-6, 6, 32)
    w = rng.normal(size=(32, 2))
    got = pendubot.derivatives(x, u[:, None], w=w)
    row = pendubot.params.matrix()[0]
    for i in range(32):
        ref = equations.pendubot(*x[i], u[i], w[i, 0], w[i, 1], *row)
        np.testing.assert_allclose(got[i], ref, rtol=1e-13, atol=1e-12)


def test_compiled_step_equals_the_numpy_integrator(pendubot: Pendubot) -> None:
    from hppo.plants.integrators import integrate

    rng = np.random.default_rng(3)
    x = _states(rng, 40)
    u = rng.uniform(-1, 1, (40, 1)) * pendubot.input_limit
    got = pendubot.step(x, u)
    ref = integrate(pendubot.dynamics, 0.0, x, u, pendubot.params, pendubot.dt)
    ref[:, :2] = wrap_angle(ref[:, :2])
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


def test_energy_balance_is_the_shoulder_torque_times_its_rate(
    pendubot: Pendubot, rng: np.random.Generator
) -> None:
    """Without friction dE/dt = u theta1_dot (the acrobot's would be u theta2_dot)."""
    x = _states(rng, 50)
    u = rng.uniform(-6, 6, 50)
    f = pendubot.derivatives(x, u[:, None])
    h = 1e-6
    dE = (pendubot.energy(x + h * f) - pendubot.energy(x - h * f)) / (2 * h)
    np.testing.assert_allclose(dE, u * x[:, 2], rtol=1e-6, atol=1e-6)
    # over one period with u held, the energy gained is the torque's work u * delta theta1
    x1 = pendubot.step(x, u[:, None])
    work = u * wrap_angle(x1[:, 0] - x[:, 0])
    np.testing.assert_allclose(pendubot.energy(x1) - pendubot.energy(x), work, atol=1e-6)


@pytest.mark.parametrize("where", ["upright", "hanging", "down_up", "up_down"])
def test_linearize_equals_finite_differences_of_the_kernel(pendubot: Pendubot, where: str) -> None:
    A, B = pendubot.linearize(where)
    x0 = pendubot.equilibria()[where]
    h = 1e-6
    num_a = np.empty((4, 4))
    for j in range(4):
        d = np.zeros(4)
        d[j] = h
        num_a[:, j] = (pendubot.derivatives(x0 + d, np.zeros(1))[0]
                       - pendubot.derivatives(x0 - d, np.zeros(1))[0]) / (2 * h)  # fmt: skip
    num_b = (pendubot.derivatives(x0, np.ones(1)) - pendubot.derivatives(x0, -np.ones(1)))[0] / 2
    np.testing.assert_allclose(A, num_a, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B[:, 0], num_b, rtol=1e-9, atol=1e-9)
    M = pendubot.mass_matrix(x0)[0]
    np.testing.assert_allclose(B[2:, 0], np.linalg.solve(M, [1.0, 0.0]), rtol=1e-12)


def test_upright_is_controllable_from_the_shoulder(pendubot: Pendubot) -> None:
    A, B = pendubot.linearize("upright")
    ctrb = np.hstack([np.linalg.matrix_power(A, k) @ B for k in range(4)])
    assert np.linalg.matrix_rank(ctrb) == 4
    assert np.linalg.eigvals(A).real.max() > 1.0
