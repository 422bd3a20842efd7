"""LQR about upright: gains, poles, angle wrapping and closed-loop balance."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hppo.controllers.errors import state_error
from hppo.controllers.lqr import LQRController, complex_pairs, weight_matrix
from hppo.plants import make_plant


def simulate_predict(plant, ctrl, x0, seconds):  # type: ignore[no-untyped-def]
    """Closed loop through the SB3 path: observations -> normalised actions -> force."""
    x = x0.copy()
    max_abs_x = np.zeros(len(x))
    for _ in range(round(seconds / plant.dt)):
        a, _ = ctrl.predict(plant.observe(x))
        assert a.shape == (len(x), 1) and a.dtype == np.float32
        assert np.all(np.abs(a) <= 1.0)
        x = plant.step(x, a.astype(np.float64) * plant.input_limit)
        max_abs_x = np.maximum(max_abs_x, np.abs(x[:, 0]))
    return x, max_abs_x


def test_state_error_wraps_angles() -> None:
    cp = make_plant("cartpole")
    e = state_error(
        cp, np.array([[1.0, 2.0, -np.pi + 0.1, 3.0], [0.0, 0.0, np.pi + 2 * np.pi, 0.0]])
    )
    np.testing.assert_allclose(e, [[1.0, 2.0, 0.1, 3.0], [0.0, 0.0, 0.0, 0.0]], atol=1e-12)
    ac = make_plant("acrobot")
    e = state_error(ac, np.array([-np.pi + 0.2, 2 * np.pi - 0.1, 0.5, -0.5]))
    np.testing.assert_allclose(e, [[0.2, -0.1, 0.5, -0.5]], atol=1e-12)
    with pytest.raises(ValueError, match=r"x must have shape \(n, 4\)"):
        state_error(cp, np.zeros((2, 3)))


def test_lqr_poles_stable_and_match_eig(plant) -> None:  # type: ignore[no-untyped-def]
    ctrl = LQRController(plant)
    A, B = plant.linearize("upright")
    assert ctrl.K.shape == (1, 4)
    assert np.all(ctrl.poles.real < 0)
    eig = np.linalg.eigvals(A - B @ ctrl.K)
    np.testing.assert_allclose(complex_pairs(eig), complex_pairs(ctrl.poles), atol=1e-8)
    # the Riccati solution is symmetric positive definite
    np.testing.assert_allclose(ctrl.P, ctrl.P.T, atol=1e-8 * np.abs(ctrl.P).max())
    assert np.min(np.linalg.eigvalsh(ctrl.P)) > 0


def test_lqr_control_is_minus_K_e_and_wraps() -> None:
    plant = make_plant("cartpole")
    ctrl = LQRController(plant)
    assert ctrl.control(plant.upright)[0] == 0.0
    x = np.array([[0.3, -0.2, np.pi + 0.05, 0.1]])
    x_wrapped = x.copy()
    x_wrapped[0, 2] -= 2 * np.pi  # the same physical state, angle -pi + 0.05
    u = ctrl.control(x)
    np.testing.assert_allclose(u, ctrl.control(x_wrapped), atol=1e-12)
    np.testing.assert_allclose(u, -(ctrl.K @ np.array([0.3, -0.2, 0.05, 0.1])), atol=1e-12)
    # a pole leaning CCW (theta > pi, tip towards -x) is caught by pushing the cart to -x
    assert ctrl.control(np.array([0.0, 0.0, np.pi + 0.05, 0.0]))[0] < 0


def test_lqr_weights_diag_equals_matrix_and_errors() -> None:
    plant = make_plant("acrobot")
    a = LQRController(plant, Q=[2.0, 3.0, 1.0, 1.0], R=0.5)
    b = LQRController(plant, Q=np.diag([2.0, 3.0, 1.0, 1.0]), R=[[0.5]])
    np.testing.assert_allclose(a.K, b.K)
    with pytest.raises(ValueError, match=r"Q must be 4 finite diagonal values or a \(4, 4\)"):
        LQRController(plant, Q=[1.0, 2.0])
    with pytest.raises(ValueError, match="R must be > 0"):
        LQRController(plant, R=0.0)
    with pytest.raises(ValueError, match="symmetric positive semi-definite"):
        weight_matrix([1.0, -1.0], 2, "Q")


def test_lqr_describe_is_plain_data() -> None:
    d = LQRController(make_plant("cartpole")).describe()
    assert d["controller"] == "lqr" and len(d["K"]) == 4 and len(d["poles"]) == 4
    json.dumps(d)


def test_lqr_balances_cartpole_from_20_degrees() -> None:
    plant = make_plant("cartpole", "paper")
    rng = np.random.default_rng(0)
    n = 200
    x0 = np.tile(plant.upright, (n, 1))
    x0[:, 2] += np.deg2rad(rng.uniform(-20, 20, n))
    x, max_abs_x = simulate_predict(plant, LQRController(plant), x0, 5.0)
    err = np.rad2deg(np.abs(state_error(plant, x)[:, 2]))
    assert err.max() < 0.5  # measured ~0.02 deg
    assert max_abs_x.max() < 3.0  # measured ~0.44 m


def test_lqr_balances_acrobot_from_small_starts() -> None:
    plant = make_plant("acrobot", "paper")
    rng = np.random.default_rng(1)
    n = 200
    x0 = np.tile(plant.upright, (n, 1))
    x0[: n // 2, 0] += np.deg2rad(rng.uniform(-5, 5, n // 2))  # shoulder only, +-5 deg
    x0[n // 2 :, :2] += np.deg2rad(rng.uniform(-3, 3, (n // 2, 2)))  # both joints, +-3 deg
    x, _ = simulate_predict(plant, LQRController(plant), x0, 5.0)
    err = np.rad2deg(np.abs(state_error(plant, x)[:, :2]))
    assert err.max() < 0.5
