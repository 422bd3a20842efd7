"""Bad physical input fails at construction with a message naming the field."""

from __future__ import annotations

import pytest

from hppo.plants import make_plant


@pytest.mark.parametrize(
    ("plant", "field", "value"),
    [
        ("cartpole", "pole_mass", -0.5),
        ("cartpole", "pole_length", 0.0),
        ("cartpole", "cart_friction", -1.0),
        ("acrobot", "link_length_2", -1.0),
        ("acrobot", "link_mass_1", float("nan")),
    ],
)
def test_bad_parameter_names_field(plant: str, field: str, value: float) -> None:
    with pytest.raises(ValueError, match=field):
        make_plant(plant, "paper", **{field: value})


@pytest.mark.parametrize(
    ("setting", "value", "pattern"),
    [("dt", 0.0, "dt must be > 0"), ("dt", -0.01, "dt"), ("input_limit", 0.0, "input_limit"),
     ("integrator", "rk45", "integrator must be one of"), ("substeps", 0, "substeps")],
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
