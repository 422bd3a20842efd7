"""The RealAIGym acrobot: the preset, Coulomb friction and rotor inertia against their equations.

The reference below is written from the ``double_pendulum`` package's
published equations ("UnderactuatedLecture" formulas of
``src/python/double_pendulum/model/plant.py``, dfki-ric-underactuated-lab,
commit b9ef0647): inertias about the joints, ``M qdd + C qd = G + B tau - F``
with ``F = b qd + cf atan(100 qd)``, and the rotor inertia ``Ir`` (gear ratio
``gr``) adding ``(1 + gr^2) Ir``, ``-gr Ir``, ``gr^2 Ir`` to ``M``.  It shares
no code with :mod:`hppo.plants`.
"""

from __future__ import annotations

import hashlib

import control as ct
import numpy as np
import pytest

from hppo.controllers.lqr import LQRController
from hppo.plants import Acrobot, AcrobotParams, make_plant
from hppo.plants.acrobot import inertia_about_com
from hppo.plants.base import STEP_BOUND
from hppo.plants.integrators import integrate

#: their design C.1 / model 1.0 (model_parameters.yml), inertias about the joints
THEIRS = {"m1": 0.5234602302310271, "m2": 0.6255677234174437, "l1": 0.2, "l2": 0.3, "r1": 0.2,
          "r2": 0.25569305436052964, "I1": 0.031887199591513114, "I2": 0.05086984812807257,
          "g": 9.81}  # fmt: skip


def _their_rhs(x, u, w, m1, m2, l1, r1, r2, I1, I2, g, b1, b2, cf1, cf2, Ir, gr):  # type: ignore[no-untyped-def]
    """dx/dt of one state from their equations; ``I1``, ``I2`` about the joints."""
    q1, q2, v1, v2 = x
    h = m2 * l1 * r2
    M = np.array(
        [
            [I1 + I2 + m2 * l1**2 + 2 * h * np.cos(q2) + gr**2 * Ir + Ir,
             I2 + h * np.cos(q2) - gr * Ir],
            [I2 + h * np.cos(q2) - gr * Ir, I2 + gr**2 * Ir],
        ]
    )  # fmt: skip
    C = np.array([[-2 * h * np.sin(q2) * v2, -h * np.sin(q2) * v2], [h * np.sin(q2) * v1, 0.0]])
    G = np.array(
        [
            -m1 * g * r1 * np.sin(q1) - m2 * g * (l1 * np.sin(q1) + r2 * np.sin(q1 + q2)),
            -m2 * g * r2 * np.sin(q1 + q2),
        ]
    )
    F = np.array([b1 * v1 + cf1 * np.arctan(100 * v1), b2 * v2 + cf2 * np.arctan(100 * v2)])
    tau = np.array([0.0, u]) + w  # the acrobot: B = diag(0, 1); w our external forces
    qdd = np.linalg.solve(M, G + tau - C @ np.array([v1, v2]) - F)
    return np.array([v1, v2, qdd[0], qdd[1]])


def _random_params(rng: np.random.Generator, n: int) -> AcrobotParams:
    """``n`` random acrobots around theirs, with friction and rotor inertia."""

    def around(v: float) -> np.ndarray:
        return v * rng.uniform(0.7, 1.3, n)

    m1, m2, r1, r2 = around(THEIRS["m1"]), around(THEIRS["m2"]), around(0.2), around(THEIRS["r2"])
    return AcrobotParams(
        link_mass_1=m1,
        link_mass_2=m2,
        link_length_1=around(0.2),
        link_length_2=around(0.3),
        link_com_1=r1,
        link_com_2=r2,
        link_inertia_1=rng.uniform(0.005, 0.02, n),
        link_inertia_2=rng.uniform(0.005, 0.02, n),
        gravity=around(9.81),
        joint_friction_1=rng.uniform(0, 0.1, n),
        joint_friction_2=rng.uniform(0, 0.1, n),
        coulomb_friction_1=rng.uniform(0, 0.2, n),
        coulomb_friction_2=rng.uniform(0, 0.2, n),
        motor_inertia=rng.uniform(0, 1e-4, n),
        gear_ratio=rng.uniform(1, 10, n),
    )


def _their_args(p: AcrobotParams) -> dict[str, float]:
    return {"m1": p.link_mass_1, "m2": p.link_mass_2, "l1": p.link_length_1, "r1": p.link_com_1,
            "r2": p.link_com_2, "I1": p.link_inertia_pivot_1, "I2": p.link_inertia_pivot_2,
            "g": p.gravity, "b1": p.joint_friction_1, "b2": p.joint_friction_2,
            "cf1": p.coulomb_friction_1, "cf2": p.coulomb_friction_2, "Ir": p.motor_inertia,
            "gr": p.gear_ratio}  # fmt: skip


def test_preset_is_their_design_c1_model_1_0() -> None:
    plant = make_plant("acrobot", "realaigym")
    p = plant.params
    assert (p.link_mass_1, p.link_mass_2) == (THEIRS["m1"], THEIRS["m2"])
    assert (p.link_length_1, p.link_length_2) == (0.2, 0.3)
    assert (p.link_com_1, p.link_com_2, p.gravity) == (0.2, THEIRS["r2"], 9.81)
    # their inertias are about the joints: ours about the centres of mass, converted once
    assert p.link_inertia_pivot_1 == pytest.approx(THEIRS["I1"], rel=1e-15)
    assert p.link_inertia_pivot_2 == pytest.approx(THEIRS["I2"], rel=1e-15)
    assert p.link_inertia_1 == pytest.approx(THEIRS["I1"] - THEIRS["m1"] * 0.2**2, rel=1e-15)
    assert 0.0 < p.link_inertia_2 < THEIRS["I2"]
    assert p.joint_friction_1 == p.joint_friction_2 == 0.0
    assert p.coulomb_friction_1 == p.coulomb_friction_2 == p.motor_inertia == 0.0
    assert p.gear_ratio == 6.0
    assert (plant.dt, plant.integrator, plant.substeps, plant.input_limit) == (0.002, "rk4", 1, 6.0)
    assert plant.velocity_limit is None


def test_inertia_conversion_round_trips() -> None:
    rng = np.random.default_rng(1)
    m, r, i_com = rng.uniform(0.1, 2, 20), rng.uniform(0.05, 1, 20), rng.uniform(0, 0.5, 20)
    pivot = i_com + m * r**2  # parallel axes
    np.testing.assert_allclose(inertia_about_com(pivot, m, r), i_com, rtol=0, atol=1e-15)
    p = AcrobotParams(link_mass_1=m, link_com_1=r, link_inertia_1=i_com, link_mass_2=m,
                      link_com_2=r, link_inertia_2=i_com)  # fmt: skip
    np.testing.assert_array_equal(p.link_inertia_pivot_1, pivot)
    np.testing.assert_array_equal(p.link_inertia_pivot_2, pivot)


def test_dynamics_match_their_equations() -> None:
    """Random states, inputs, forces and plants (friction, rotor inertia): to 1e-12."""
    rng = np.random.default_rng(2026)
    n = 400
    params = _random_params(rng, n)
    x = np.column_stack([rng.uniform(-np.pi, np.pi, (n, 2)), rng.uniform(-10, 10, (n, 2))])
    x[:50, 2:] = rng.uniform(-0.02, 0.02, (50, 2))  # where atan(100 qd) is steep
    u = rng.uniform(-6, 6, n)
    w = rng.normal(size=(n, 2))
    got = Acrobot.dynamics(0.0, x, u[:, None], params, w)
    ref = np.array([_their_rhs(x[i], u[i], w[i], **_their_args(params.row(i))) for i in range(n)])
    err = np.abs(got - ref) / np.maximum(1.0, np.abs(ref))
    assert err.max() < 1e-12, err.max()
    # the mass matrix the energy controller uses is theirs too
    plant = make_plant("acrobot", "realaigym")
    for i in range(0, n, 40):
        p = params.row(i)
        a = _their_args(p)
        h = a["m2"] * a["l1"] * a["r2"] * np.cos(x[i, 1])
        ir, gr, i1, i2 = a["Ir"], a["gr"], a["I1"], a["I2"]
        m11 = i1 + i2 + a["m2"] * a["l1"] ** 2 + 2 * h + (1 + gr**2) * ir
        m = np.array([[m11, i2 + h - gr * ir], [i2 + h - gr * ir, i2 + gr**2 * ir]])
        np.testing.assert_allclose(plant.mass_matrix(x[i], p)[0], m, rtol=1e-14, atol=1e-15)


def test_friction_and_rotor_inertia_act() -> None:
    """Each new parameter changes the derivatives (the reference test cannot miss a zero)."""
    x = np.array([[0.4, -0.3, 1.5, -2.0]])
    base = make_plant("acrobot", "realaigym").derivatives(x, np.array([1.0]))
    for field, value in [("coulomb_friction_1", 0.1), ("coulomb_friction_2", 0.1),
                         ("motor_inertia", 1e-4)]:  # fmt: skip
        p = make_plant("acrobot", "realaigym", **{field: value}, substeps=8)
        assert np.all(p.derivatives(x, np.array([1.0]))[0, 2:] != base[0, 2:]), field
    # Coulomb friction opposes the motion: the rates' derivative falls on that side
    f = make_plant("acrobot", "realaigym", coulomb_friction_2=0.1, substeps=8)
    assert f.derivatives(x, np.array([1.0]))[0, 3] > base[0, 3]  # theta2_dot < 0


def test_energy_counts_the_rotor_and_coulomb_friction_dissipates() -> None:
    """``energy`` uses the same ``M`` as the kernel: conserved with a rotor, lost to friction."""
    x0 = np.array([[0.8, -0.5, 0.0, 0.0]])
    rotor = make_plant("acrobot", "realaigym", motor_inertia=1e-4)
    x, e0 = x0, rotor.energy(x0)[0]
    for _ in range(5000):  # 10 s
        x = rotor.step(x, np.zeros((1, 1)))
    assert abs(rotor.energy(x)[0] - e0) < 1e-8 * abs(e0)
    fric = make_plant("acrobot", "realaigym", coulomb_friction_1=0.01, coulomb_friction_2=0.01)
    x, energies = x0, [fric.energy(x0)[0]]
    for _ in range(1000):
        x = fric.step(x, np.zeros((1, 1)))
        energies.append(fric.energy(x)[0])
    assert np.all(np.diff(energies) < 0)


def test_compiled_step_equals_the_numpy_integrator_with_friction_and_rotor() -> None:
    plant = make_plant("acrobot", "realaigym", coulomb_friction_1=0.02, coulomb_friction_2=0.03,
                       joint_friction_1=0.01, motor_inertia=6.3e-5, substeps=2)  # fmt: skip
    rng = np.random.default_rng(5)
    x = rng.uniform(-3, 3, size=(50, 4))
    u = rng.uniform(-6, 6, size=(50, 1))
    w = rng.normal(size=(50, 2))
    got = plant.step(x, u, w=w)
    ref = integrate(plant.dynamics, 0.0, x, u, plant.params, plant.dt, substeps=2, w=w)
    ref[:, :2] = np.pi - np.mod(np.pi - ref[:, :2], 2 * np.pi)
    np.testing.assert_allclose(got, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("where", ["upright", "hanging"])
def test_linearisation_with_friction_and_rotor_equals_python_control(where: str) -> None:
    # Coulomb friction linearises to its slope at rest, 100 cf: a viscous term
    plant = make_plant("acrobot", "realaigym", coulomb_friction_1=0.002, coulomb_friction_2=0.003,
                       joint_friction_2=0.01, motor_inertia=6.3e-5)  # fmt: skip
    A, B = plant.linearize(where)
    lin = ct.nlsys(plant.nlsys_update, None, inputs=1, states=4).linearize(
        plant.equilibria()[where], 0
    )
    np.testing.assert_allclose(A, lin.A, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(B, lin.B, rtol=1e-6, atol=1e-6)


def test_preset_dt_resolves_the_fastest_mode() -> None:
    plant = make_plant("acrobot", "realaigym")
    lam, where = plant.fastest_mode()
    assert plant.dt * lam <= 0.05 * STEP_BOUND, (lam, where)  # 9.35 rad/s at hanging: 0.019


@pytest.mark.parametrize("cf", [0.2, -0.2])
def test_their_coulomb_friction_runs_at_their_dt(cf: float) -> None:
    """Their protocol's cf = +-0.2 N m linearises to 20 N m s/rad at rest, stiffer than RK4 at
    2 ms can follow, but the force is bounded: accepted (the step check leaves it out), and
    3 s from rest at 45 deg stay within 0.03 of the same plant at a ten times shorter step."""
    kw = {"coulomb_friction_1": cf, "coulomb_friction_2": cf}
    coarse = make_plant("acrobot", "realaigym", **kw)
    fine = make_plant("acrobot", "realaigym", dt=0.0002, **kw)
    x = y = np.array([[0.5, -0.3, 0.0, 0.0]])
    u = np.zeros((1, 1))
    for _ in range(1500):
        x = coarse.step(x, u)
        for _ in range(10):
            y = fine.step(y, u)
    assert np.abs(x - y).max() < 0.03, (x, y)
    assert coarse.fastest_mode()[0] == make_plant("acrobot", "realaigym").fastest_mode()[0]


def test_lqr_balances_the_preset_from_near_upright() -> None:
    """The default LQR (Q = I, R = 0.1; slowest pole -1.04 rad/s) under the 6 N m limit."""
    plant = make_plant("acrobot", "realaigym")
    ctrl = LQRController(plant)
    assert np.all(ctrl.poles.real < 0)
    rng = np.random.default_rng(3)
    x = plant.upright + np.column_stack([rng.uniform(-0.05, 0.05, (16, 2)), np.zeros((16, 2))])
    lowest = 1.0
    for _ in range(int(5.0 / plant.dt)):
        u = np.clip(ctrl.control(x), -plant.input_limit, plant.input_limit)
        x = plant.step(x, u[:, None])
        lowest = min(lowest, float(plant.verticality(x).min()))
    assert lowest > 0.5  # never near falling
    np.testing.assert_allclose(plant.angle_errors(x), 0.0, atol=0.01)
    np.testing.assert_allclose(x[:, 2:], 0.0, atol=0.02)


#: sha256 of a 300-step trajectory (with forces every other step), the derivatives,
#: ``linearize("upright")``, the energies and mass matrices of each preset, recorded
#: on main at 459a9b5, before Coulomb friction and rotor inertia existed
BEFORE = {
    ("acrobot", "paper"): "1c3a859d02695168a4f9198e327053d249e5bbdcef57bb99413da7a93f0a9799",
    ("acrobot", "gymnasium"): "51f50c9fa422b09750b5f27a84e8e87470a2fdeb00cbaf4c9ad50a6df54565fb",
    ("acrobot", "spong1994"): "082a22371b61a832d87c0fa9585961128d565c70699a883cc2dbb1216cd7a344",
    ("cartpole", "paper"): "3c7048ee8bc86c08f5addfdf712073280d87f13c3fd2ba8a623851fb859bd7e5",
    ("cartpole", "gymnasium"): "31ece74fa4062e3513eb50595cf027326c46b112bebc2e32f61d97ee06c525ce",
}


@pytest.mark.parametrize(("name", "preset"), sorted(BEFORE))
def test_existing_presets_are_unchanged_bit_for_bit(name: str, preset: str) -> None:
    p = make_plant(name, preset)
    rng = np.random.default_rng(3)
    x = rng.uniform(-3, 3, size=(16, 4))
    traj = [x]
    for k in range(300):
        u = rng.uniform(-1, 1, size=(16, 1)) * p.input_limit
        x = p.step(x, u, w=rng.normal(size=(16, 2)) if k % 2 else None)
        traj.append(x)
    parts = [*traj, p.derivatives(x, u), *p.linearize("upright"), p.energy(x)]
    parts.append(p.mass_matrix(x) if name == "acrobot" else np.zeros(1))  # type: ignore[attr-defined]
    blob = np.concatenate([np.ravel(a) for a in parts])
    assert hashlib.sha256(blob.tobytes()).hexdigest() == BEFORE[(name, preset)]
