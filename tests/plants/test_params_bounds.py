"""Plant parameters and settings that cannot run are refused by name (no overflow later)."""

from __future__ import annotations

import pytest

from hppo.plants import make_plant
from hppo.plants.acrobot import AcrobotParams
from hppo.plants.cartpole import CartPoleParams


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [(CartPoleParams, "pole_length", 1e308), (CartPoleParams, "cart_friction", 2e6),
     (AcrobotParams, "link_mass_1", 1e9)],
)  # fmt: skip
def test_a_huge_parameter_is_refused(cls: type, field: str, value: float) -> None:
    with pytest.raises(ValueError, match=rf"{cls.__name__}\.{field} must be at most 1e\+06"):
        cls(**{field: value})
    cls(**{field: 1e3})  # large but not absurd: fine


@pytest.mark.parametrize(
    ("setting", "value", "message"),
    [("input_limit", 1e308, "input_limit must be at most 10000 N"),
     ("dt", 2.0, "dt must be at most 1 s"), ("substeps", 10_000, "substeps must be at most 1000"),
     ("track_limit", 1e308, r"track_limit must be at most 1e\+06 m")],
)  # fmt: skip
def test_a_setting_that_cannot_run_is_refused(setting: str, value: float, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        make_plant("cartpole", **{setting: value})
