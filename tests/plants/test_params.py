"""Bad physical input fails at construction with a message naming the field."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from hppo.plants import Plant, make_plant
from hppo.plants.acrobot import inertia_about_com
from hppo.plants.base import STEP_BOUND


@pytest.mark.parametrize(
    ("plant", "field", "value"),
    [
        ("cartpole", "pole_mass", -0.5),
        ("cartpole", "pole_length", 0.0),
        ("cartpole", "cart_friction", -1.0),
        ("acrobot", "link_length_2", -1.0),
        ("acrobot", "link_mass_1", float("nan")),
        ("acrobot", "coulomb_friction_2", float("inf")),
        ("acrobot", "joint_friction_1", float("nan")),
        ("acrobot", "motor_inertia", -1e-5),
        ("acrobot", "gear_ratio", 0.0),
    ],
)
def test_bad_parameter_names_field(plant: str, field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        make_plant(plant, "paper", **{field: value})


def test_negative_friction_and_com_inertia_allowed_while_the_mass_matrix_is_definite() -> None:
    """RealAIGym's robustness protocol runs plants with friction that feeds energy in and with
    m1 r1 raised at a fixed pivot inertia (the inertia about the centre of mass below 0)."""
    nominal = make_plant("acrobot", "realaigym").params
    m1r1 = 1.25 * nominal.link_mass_1 * nominal.link_com_1  # their largest level, I1 kept
    r1 = m1r1 / nominal.link_mass_1
    i1 = inertia_about_com(nominal.link_inertia_pivot_1, nominal.link_mass_1, r1)
    p = make_plant("acrobot", "realaigym", joint_friction_1=-0.1, coulomb_friction_2=-0.2,
                   link_com_1=r1, link_inertia_1=i1)  # fmt: skip
    assert p.params.link_inertia_1 < 0 < p.params.link_inertia_pivot_1
    M = p.mass_matrix(np.array([[0.0, a, 0.0, 0.0] for a in np.linspace(-np.pi, np.pi, 73)]))
    assert np.all(np.linalg.eigvalsh(M) > 0)
    with pytest.raises(ValueError, match="mass matrix not positive definite"):
        make_plant("acrobot", "realaigym", link_inertia_2=-0.05)
    with pytest.raises(ValueError, match="mass matrix not positive definite"):
        make_plant("acrobot", "realaigym", link_inertia_1=-0.03)


@pytest.mark.parametrize(
    ("setting", "value", "pattern"),
    [("dt", 0.0, "dt must be > 0"), ("dt", -0.01, "dt"), ("input_limit", 0.0, "input_limit"),
     ("integrator", "rk45", "integrator must be one of"), ("substeps", 0, "substeps"),
     ("substeps", 2**70, "plant substeps must be a whole number from 1 to")],
)  # fmt: skip
def test_bad_settings(setting: str, value: object, pattern: str) -> None:
    with pytest.raises(ValueError, match=pattern):
        make_plant("acrobot", "paper", **{setting: value})


def test_unknown_plant_and_preset_list_choices() -> None:
    with pytest.raises(ValueError, match=r"unknown plant 'pendulum'.*acrobot.*cartpole"):
        make_plant("pendulum")
    with pytest.raises(ValueError, match=r"unknown cartpole preset 'spong1994'.*gymnasium"):
        make_plant("cartpole", "spong1994")


def test_spong1994_preset_values() -> None:
    p = make_plant("acrobot", "spong1994")
    assert (p.params.link_length_1, p.params.link_length_2) == (1.0, 2.0)
    assert (p.params.link_com_1, p.params.link_com_2) == (0.5, 1.0)
    assert (p.params.link_inertia_1, p.params.link_inertia_2) == (0.083, 0.33)
    assert p.params.joint_friction_1 == p.params.joint_friction_2 == 0.1
    assert p.params.gravity == 9.81


def test_derived_parameters_are_properties() -> None:
    p = make_plant("cartpole", "paper", pole_mass=0.2)
    assert p.params.total_mass == pytest.approx(1.2)
    assert p.params.polemass_length == pytest.approx(0.2 * 0.5)


def test_presets_resolve_their_fastest_mode_with_room_to_spare(plant: Plant[Any]) -> None:
    lam, where = plant.fastest_mode()
    assert where in plant.equilibria()
    assert plant.dt / plant.substeps * lam <= 0.6 * STEP_BOUND  # gymnasium's acrobot, 0.2 s: 0.56


def test_fastest_mode_is_the_linearisation_with_friction() -> None:
    # cart-pole upright, no friction: +-sqrt(g (M + m) / (M l)) = +-sqrt(9.8 * 1.5 / 0.5)
    assert make_plant("cartpole").fastest_mode() == (pytest.approx(np.sqrt(29.4)), "hanging")
    # a stiff shoulder joint: the friction mode -b / I dominates gravity's
    lam, _ = make_plant("acrobot", joint_friction_1=100.0, dt=1e-3).fastest_mode()
    assert lam > 100.0


def test_dt_beyond_the_fastest_time_constant_is_refused(plant: Plant[Any]) -> None:
    name, preset = plant.name, str(plant.preset)
    lam, where = plant.fastest_mode()
    largest = STEP_BOUND / lam
    make_plant(name, preset, dt=0.999 * largest)  # just inside
    with pytest.raises(ValueError) as e:
        make_plant(name, preset, dt=1.001 * largest)
    msg = str(e.value)
    assert "\n" not in msg and f"dt={1.001 * largest:g} s" in msg and f"{lam:.3g} rad/s" in msg
    assert where in msg and f"time constant {1 / lam:.3g} s" in msg
    allowed = float(msg.split("plant.dt <= ")[1].split(" s")[0])
    assert 0.99 * largest <= allowed <= largest  # rounded down: the value it names passes
    make_plant(name, preset, dt=allowed)
    make_plant(name, preset, dt=1.001 * largest, substeps=2)  # or more substeps


def test_absurd_dt_is_refused() -> None:
    with pytest.raises(ValueError, match=r"plant dt must be at most 1 s \(a control period\)"):
        make_plant("cartpole", dt=1e9)
    for dt in (float("nan"), float("inf"), -1.0):
        with pytest.raises(ValueError, match="dt must be > 0"):
            make_plant("cartpole", dt=dt)
