"""Sliding-mode control: the paper's law as printed and the designed surface."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hppo.controllers.errors import state_error
from hppo.controllers.lqr import complex_pairs
from hppo.controllers.sliding_mode import SlidingModeController, regular_form, sat
from hppo.plants import make_plant


def simulate(plant, ctrl, x0, seconds):  # type: ignore[no-untyped-def]
    """Closed loop with the input clipped to the plant's limit; returns final x, max |x|."""
    x = x0.copy()
    max_abs_x = np.zeros(len(x))
    for _ in range(round(seconds / plant.dt)):
        u = np.clip(ctrl.control(x), -plant.input_limit, plant.input_limit)
        x = plant.step(x, u[:, None])
        max_abs_x = np.maximum(max_abs_x, np.abs(x[:, 0]))
    return x, max_abs_x


def cartpole_starts(plant, n=200, deg=20.0, seed=0):  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(seed)
    x0 = np.tile(plant.upright, (n, 1))
    x0[:, 2] += np.deg2rad(rng.uniform(-deg, deg, n))
    return x0


# -- design ---------------------------------------------------------------------------------
def test_regular_form_is_orthogonal_and_zeroes_B(plant) -> None:  # type: ignore[no-untyped-def]
    _, B = plant.linearize("upright")
    T = regular_form(B)
    np.testing.assert_allclose(T @ T.T, np.eye(4), atol=1e-12)
    TB = T @ B
    np.testing.assert_allclose(TB[:3, 0], 0.0, atol=1e-12)
    assert abs(TB[3, 0]) > 0


def test_designed_surface_poles_stable(plant) -> None:  # type: ignore[no-untyped-def]
    smc = SlidingModeController(plant, variant="designed")
    A, B = plant.linearize("upright")
    assert np.all(smc.sliding_poles.real < 0)
    assert smc.c @ B[:, 0] == pytest.approx(1.0)
    # the poles on the surface are those of A11 - A12 K1 in regular form
    Az = smc.T @ A @ smc.T.T
    eig = np.linalg.eigvals(Az[:3, :3] - Az[:3, 3:] @ smc.K1)
    np.testing.assert_allclose(complex_pairs(eig), complex_pairs(smc.sliding_poles), atol=1e-9)
    # c is [K1, 1] T up to scale
    row = np.concatenate([smc.K1[0], [1.0]]) @ smc.T
    np.testing.assert_allclose(np.cross(row[:3], smc.c[:3]), 0.0, atol=1e-9)
    # inside the boundary layer, the closed loop is the sliding poles plus -(k + eta/phi)
    G = smc.boundary_layer_gain()
    expected = np.concatenate([smc.sliding_poles, [-(smc.k + smc.eta / smc.phi)]])
    np.testing.assert_allclose(
        complex_pairs(np.linalg.eigvals(A - B @ G)), complex_pairs(expected), atol=1e-7
    )
    if plant.name == "cartpole":
        assert abs(smc.c[0]) > 1e-3  # the surface includes the cart position


def test_designed_equivalent_control_gives_reaching_law() -> None:
    """On the nonlinear model ds/dt = -k s - eta sat(s/phi) wherever c g(x) is large enough."""
    for name in ("cartpole", "acrobot"):
        plant = make_plant(name)
        smc = SlidingModeController(plant, variant="designed", eta=2.0, phi=0.05)
        rng = np.random.default_rng(3)
        x = plant.upright + rng.uniform(-0.3, 0.3, (50, 4))
        u = smc.control(x)
        _, s = smc.surfaces(x)
        s_dot = plant.derivatives(x, u[:, None]) @ smc.c
        np.testing.assert_allclose(s_dot, -smc.k * s - 2.0 * sat(s / 0.05), atol=1e-8)


def test_designed_guard_keeps_input_finite() -> None:
    plant = make_plant("cartpole")
    smc = SlidingModeController(plant, variant="designed")
    # c g(x) changes sign as the pole passes horizontal: sweep every angle
    th = np.linspace(-np.pi, np.pi, 721)
    x = np.stack([np.zeros_like(th), np.zeros_like(th), th, np.zeros_like(th)], axis=-1)
    g = plant.derivatives(x, np.ones((len(th), 1))) - plant.derivatives(x, np.zeros((len(th), 1)))
    assert (g @ smc.c).min() < smc.min_gain_ratio  # the guard is actually needed
    assert np.all(np.isfinite(smc.control(x)))


# -- the paper's law as printed -------------------------------------------------------------
def test_paper_law_as_printed_acrobot() -> None:
    plant = make_plant("acrobot")
    smc = SlidingModeController(plant, variant="paper")
    x = np.array([[np.pi + 0.05, -0.03, 0.2, -0.4], [np.pi - 0.5, 0.4, -1.0, 2.0]])
    e1, e2 = x[:, 0] - np.pi, x[:, 1]
    s1, s2 = x[:, 2] + 1.2 * e1, x[:, 3] + 1.0 * e2
    s = 0.7 * s1 + 0.3 * s2
    expected = -(30.0 * s1 + 2.0 * s2) - 1.5 * np.clip(s / 0.1, -1, 1)
    np.testing.assert_allclose(smc.control(x), expected, atol=1e-12)
    assert smc.describe()["error_sign"] == 1.0


def test_paper_law_cartpole_pushes_in_catching_direction() -> None:
    plant = make_plant("cartpole")
    smc = SlidingModeController(plant, variant="paper")
    A, B = plant.linearize("upright")
    assert B[3, 0] > 0 and smc.error_sign == 1.0
    for tilt in (0.05, -0.05):
        x = plant.upright + np.array([0.0, 0.0, tilt, 0.0])
        u = smc.control(x)
        e = state_error(plant, x)[0]
        theta_ddot = A[3] @ e + B[3, 0] * u[0]
        assert np.sign(theta_ddot) == -np.sign(tilt)  # the input overcomes gravity
        assert u[0] == pytest.approx(-(20.0 * 5.0 * tilt) - 1.5 * np.clip(5 * tilt / 0.1, -1, 1))
    # the cart position does not enter the law
    x = np.array([[2.0, 1.0, np.pi, 0.0]])
    assert smc.control(x)[0] == 0.0


# -- closed loop ----------------------------------------------------------------------------
def test_cartpole_designed_balances_and_paper_drifts() -> None:
    plant = make_plant("cartpole", "paper")
    assert plant.input_limit == 20.0 and plant.dt == 0.01
    x0 = cartpole_starts(plant)
    x_d, max_x_d = simulate(plant, SlidingModeController(plant, variant="designed"), x0, 5.0)
    err_d = np.rad2deg(np.abs(state_error(plant, x_d)[:, 2]))
    assert err_d.max() < 0.5  # measured ~0.08 deg
    assert max_x_d.max() < 3.0  # measured ~0.55 m
    assert np.abs(x_d[:, 1]).max() < 0.05  # the cart has stopped

    x_p, max_x_p = simulate(plant, SlidingModeController(plant, variant="paper"), x0, 5.0)
    err_p = np.rad2deg(np.abs(state_error(plant, x_p)[:, 2]))
    assert err_p.max() < 0.5  # the paper's law keeps the pole up ...
    assert max_x_p.max() > 3.0  # ... but the cart leaves the 3 m track (measured ~4.2 m)
    assert max_x_p.max() > 4 * max_x_d.max()
    # and keeps rolling: the cart velocity does not decay to zero
    assert np.abs(x_p[:, 1]).max() > 0.5


def test_cartpole_designed_via_predict() -> None:
    plant = make_plant("cartpole", "paper")
    smc = SlidingModeController(plant, variant="designed")
    x = cartpole_starts(plant, n=50, seed=7)
    for _ in range(500):
        a, _ = smc.predict(plant.observe(x))
        assert a.shape == (50, 1) and np.all(np.abs(a) <= 1)
        x = plant.step(x, a.astype(np.float64) * plant.input_limit)
    assert np.rad2deg(np.abs(state_error(plant, x)[:, 2])).max() < 0.5


def test_acrobot_designed_balances_and_paper_falls() -> None:
    plant = make_plant("acrobot", "paper")
    assert plant.input_limit == 10.0
    rng = np.random.default_rng(1)
    n = 200
    x0 = np.tile(plant.upright, (n, 1))
    x0[: n // 2, 0] += np.deg2rad(rng.uniform(-5, 5, n // 2))  # shoulder only, +-5 deg
    x0[n // 2 :, :2] += np.deg2rad(rng.uniform(-3, 3, (n // 2, 2)))  # both joints, +-3 deg
    x, _ = simulate(plant, SlidingModeController(plant, variant="designed"), x0, 5.0)
    assert np.rad2deg(np.abs(state_error(plant, x)[:, :2])).max() < 0.5

    x0 = np.tile(plant.upright, (n, 1))
    x0[:, :2] += np.deg2rad(rng.uniform(-2, 2, (n, 2)))
    smc = SlidingModeController(plant, variant="paper")
    x = x0.copy()
    fall_time = np.full(n, np.inf)  # first time |theta1 - pi| > 30 deg
    for i in range(500):
        u = np.clip(smc.control(x), -plant.input_limit, plant.input_limit)
        x = plant.step(x, u[:, None])
        fallen = np.abs(state_error(plant, x)[:, 0]) > np.deg2rad(30.0)
        fall_time = np.where(fallen & np.isinf(fall_time), (i + 1) * plant.dt, fall_time)
    assert np.all(np.isfinite(fall_time))  # every +-2 deg start falls past 30 deg ...
    assert fall_time.max() < 1.0  # ... fast (measured 0.19-0.36 s; linear growth ~88 1/s)


# -- settings -------------------------------------------------------------------------------
def test_bad_settings_name_the_argument() -> None:
    plant = make_plant("acrobot")
    with pytest.raises(ValueError, match="phi must be finite and > 0"):
        SlidingModeController(plant, variant="paper", phi=0.0)
    with pytest.raises(ValueError, match=r"phi must be at most 1000 .* got 1e\+308"):
        SlidingModeController(plant, phi=1e308)  # the switching term would vanish
    with pytest.raises(ValueError, match="eta must be finite and >= 0"):
        SlidingModeController(plant, variant="paper", eta=-1.0)
    with pytest.raises(ValueError, match="variant must be one of"):
        SlidingModeController(plant, variant="fancy")
    with pytest.raises(ValueError, match=r"lambdas must be 2 finite value\(s\)"):
        SlidingModeController(plant, variant="paper", lambdas=[1.0])
    with pytest.raises(ValueError, match="apply to variant='designed' only"):
        SlidingModeController(plant, variant="paper", k=3.0)
    with pytest.raises(ValueError, match="apply to variant='paper' only"):
        SlidingModeController(plant, variant="designed", gains=[1.0, 2.0])
    with pytest.raises(ValueError, match="min_gain_ratio must be in"):
        SlidingModeController(plant, variant="designed", min_gain_ratio=0.0)


def test_settings_are_used_and_described() -> None:
    plant = make_plant("cartpole")
    smc = SlidingModeController(plant, variant="paper", lambdas=[3.0], gains=[10.0], eta=0.0)
    x = np.array([[0.0, 0.0, np.pi + 0.1, 0.2]])
    assert smc.control(x)[0] == pytest.approx(-10.0 * (0.2 + 3.0 * 0.1))
    for variant in ("paper", "designed"):
        d = SlidingModeController(plant, variant=variant).describe()
        json.dumps(d)
        assert d["variant"] == variant and len(d["boundary_layer_gain"]) == 4
    assert "c" in SlidingModeController(plant, variant="designed").describe()


def test_unequal_weights_design_a_stable_surface() -> None:
    # the reduced weight Q11 - Q12 Q22^-1 Q12^T is symmetric only up to rounding; the LQR
    # design refused such weights ("Q must be a symmetric matrix") before it was symmetrised
    plant = make_plant("acrobot", "realaigym")
    for q in ((300.0, 300.0, 1.0, 1.0), (100.0, 30.0, 1.0, 1.0), (1000.0, 1000.0, 10.0, 10.0)):
        smc = SlidingModeController(plant, Q=q)
        assert np.all(smc.sliding_poles.real < 0), q


def test_realaigym_defaults_follow_the_swingup() -> None:
    from hppo.config.controllers import build_balancer

    rg, paper = make_plant("acrobot", "realaigym"), make_plant("acrobot", "paper")
    smc = {"name": "smc", "variant": "designed"}
    np.testing.assert_array_equal(np.diag(build_balancer(rg, smc).Q), [10, 10, 1, 1])
    np.testing.assert_array_equal(np.diag(build_balancer(rg, smc, swingup="energy").Q),
                                  [1, 1, 1, 1])  # fmt: skip
    np.testing.assert_array_equal(np.diag(build_balancer(paper, smc).Q), [1, 1, 1, 1])
    pendubot = make_plant("pendubot", "realaigym")
    np.testing.assert_array_equal(np.diag(build_balancer(pendubot, smc).Q), [1, 1, 1, 1])
    # a weight given on the command line wins over every default
    given = build_balancer(rg, {**smc, "Q": [2.0, 2.0, 1.0, 1.0]}, swingup="energy")
    np.testing.assert_array_equal(np.diag(given.Q), [2, 2, 1, 1])


def test_faster_surface_holds_a_heavier_second_link() -> None:
    # designed on the nominal RealAIGym acrobot, balancing one whose second link is 12 %
    # heavier: the slow surface (diag(1, 1, 1, 1), pole -1) lets it settle at a wrong
    # equilibrium, far from upright; the realaigym default (pole -3.2) holds it
    nominal = make_plant("acrobot", "realaigym")
    p = nominal.params
    m2 = 0.7
    # the inertia about the joint kept, as the robustness protocol's m2 levels do
    inertia = float(p.link_inertia_2 + (p.link_mass_2 - m2) * p.link_com_2**2)
    heavy = make_plant("acrobot", "realaigym", link_mass_2=m2, link_inertia_2=inertia)
    rng = np.random.default_rng(0)
    x0 = np.tile(nominal.upright, (100, 1))
    x0[:, :2] += rng.uniform(-0.05, 0.05, (100, 2))
    held = {}
    for name, smc in (("slow", SlidingModeController(nominal, Q=(1.0, 1.0, 1.0, 1.0))),
                      ("default", SlidingModeController(nominal))):  # fmt: skip
        x = x0.copy()
        for _ in range(round(5.0 / nominal.dt)):
            x = heavy.step(x, np.clip(smc.control(x), -6.0, 6.0)[:, None])
        err = np.abs(state_error(heavy, x))
        held[name] = float(np.mean(np.all(err < [0.35, 0.35, 1.0, 1.0], axis=1)))
        if name == "slow":  # at rest, but off upright: a wrong equilibrium
            assert np.median(err[:, 2:]) < 0.05 and np.median(err[:, 0]) > 0.35
    assert held["slow"] < 0.1 and held["default"] > 0.75, held
