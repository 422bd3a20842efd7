"""Plant and task settings that cannot run are refused by name (no overflow, no silent run)."""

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


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [("success_angle", 1e308, r"success_angle must be in \(0, 180\] deg"),
     ("success_angle", float("inf"), "success_angle must be in"),
     ("start_spread", 1e308, r"start_spread must be in \[0, 10\]"),
     ("start_spread", float("nan"), "start_spread must be in"),
     ("upright_bonus", float("nan"), "upright_bonus must be finite"),
     ("duration", 1e308, "duration must be at most 100000 s"),
     ("hold_window", float("inf"), r"hold_window must be in \(0, 100000\] s"),
     ("acrobot_weights", (1.0, float("inf"), 0.0, 0.0), "acrobot_weights must be finite")],
)  # fmt: skip
def test_a_task_that_cannot_run_is_refused(field: str, value: object, message: str) -> None:
    from hppo.task_spec import TaskSpec

    with pytest.raises(ValueError, match=message):
        TaskSpec(**{field: value})  # type: ignore[arg-type]
    TaskSpec(success_angle=180.0, start_spread=10.0)  # the bounds themselves: fine
