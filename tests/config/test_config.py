"""Every option of every config group composes, and bad input fails at compose/build time."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from hydra import compose, initialize_config_module
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf

from hppo.config import builders
from hppo.config.base import ConfigError
from hppo.config.commands import group_schemas, register_configs
from hppo.config.disturbance_schemas import CombinedConfig
from hppo.disturbances.combined import preset_parts
from hppo.plants import make_plant

CONF = Path(__file__).resolve().parents[2] / "conf"


def _options(group: str) -> list[str]:
    return sorted(p.stem for p in (CONF / group).glob("*.yaml"))


@pytest.fixture(scope="module", autouse=True)
def _hydra() -> Iterator[None]:
    register_configs()
    GlobalHydra.instance().clear()
    with initialize_config_module("hppo.conf", version_base="1.3"):
        yield
    GlobalHydra.instance().clear()


def _compose(name: str, *overrides: str) -> DictConfig:
    return compose(name, overrides=list(overrides))


def test_every_group_has_options_and_a_schema() -> None:
    for group in ("plant", "task", "controller", "disturbance", "experiment"):
        assert _options(group), group
        assert group in group_schemas()


@pytest.mark.parametrize("group", ["plant", "task", "controller", "disturbance", "experiment"])
def test_every_option_composes(group: str) -> None:
    for option in _options(group):
        # an experiment may be meant for one command only (paper_full: compare)
        commands = ["evaluate", "train", "compare"] if group == "experiment" else ["evaluate"]
        composed = []
        for command in commands:
            try:
                composed.append(_compose(command, f"{group}={option}"))
            except Exception:
                if group != "experiment":
                    raise
        assert composed, f"{group}={option} composes with no command"
        for cfg in composed:
            node = cfg[group]
            # backed by a dataclass schema: the node is typed, so a misspelt key is caught
            assert OmegaConf.get_type(node) in group_schemas()[group].values(), (group, option)
            assert OmegaConf.is_missing(node, "name") is False


def test_compare_defaults_and_paper_full() -> None:
    quick = _compose("compare")
    assert quick.plant is None and quick.seeds == 5
    full = _compose("compare", "experiment=paper_full", "plant=acrobot", "seeds=3")
    assert full.plant.name == "acrobot" and full.seeds == 3 and full.episodes == 100
    assert full.compare.acrobot.main.total_steps > quick.compare.acrobot.main.total_steps


@pytest.mark.parametrize("plant", _options("plant"))
@pytest.mark.parametrize("disturbance", _options("disturbance"))
def test_composed_plants_and_disturbances_build(plant: str, disturbance: str) -> None:
    cfg = _compose("evaluate", f"plant={plant}", f"disturbance={disturbance}")
    p = builders.build_plant(cfg.plant)
    assert p.name == plant
    d = builders.build_disturbance(cfg.disturbance, p)
    assert d.name == cfg.disturbance.name  # the option's file name, or combined (robust)
    builders.build_task(cfg.task)


def test_robust_adds_the_presets_parts_and_leaves_the_other_presets_as_they_were() -> None:
    def parts(*overrides: str) -> list[dict[str, Any]]:
        cfg = _compose("train", "plant=acrobot", *overrides)
        d = builders.build_disturbance(cfg.disturbance, builders.build_plant(cfg.plant))
        return [p.describe() for p in d.parts]  # type: ignore[attr-defined]

    base = ["random_init", "param_mismatch", "sensor_noise"]
    for preset in ("paper", "spong1994", "gymnasium"):
        assert [p["disturbance"] for p in parts(f"plant.preset={preset}")] == base
    real = parts("plant.preset=realaigym")
    # the protocol's kinds, in the order they act (input, force, measurement), levels drawn
    assert [p["disturbance"] for p in real] == [
        "random_init", "param_mismatch", "torque_response", "torque_noise", "pulses",
        "measurement_delay", "sensor_noise"]  # fmt: skip
    assert real[3]["std_range"] == [0.0, 0.8] and real[4]["horizon"] == 20.0
    # a field the config sets wins over the preset's value, the others keep it
    plant = make_plant("acrobot", "realaigym")
    order = [f.name for f in dataclasses.fields(CombinedConfig)][2:]
    mine = preset_parts(plant, {"pulses": {"amplitude": [0.5, 2.0]}, "random_init": {}}, order)
    assert mine["pulses"] == {"horizon": 20.0, "amplitude": [0.5, 2.0]}
    assert list(mine)[:2] == ["random_init", "torque_response"]
    cfg = _compose("train", "plant=acrobot", "plant.preset=realaigym",
                   "disturbance.preset_parts=false")  # fmt: skip
    d = builders.build_disturbance(cfg.disturbance, builders.build_plant(cfg.plant))
    assert [p.name for p in d.parts] == base  # type: ignore[attr-defined]
    with pytest.raises(ConfigError, match="preset_parts needs the plant"):
        builders.build_disturbance(OmegaConf.merge(cfg.disturbance, {"preset_parts": True}))


@pytest.mark.parametrize("plant", _options("plant"))
@pytest.mark.parametrize("controller", ["lqr", "smc", "smc_paper", "energy"])
def test_classical_controllers_build(plant: str, controller: str) -> None:
    cfg = _compose("evaluate", f"plant={plant}", f"controller={controller}")
    p = builders.build_plant(cfg.plant)
    c = builders.build_controller(p, cfg.controller)
    assert c.plant is p


@pytest.mark.parametrize("preset", ["paper", "gymnasium", "spong1994", "realaigym"])
def test_presets_and_overrides(preset: str) -> None:
    cfg = _compose("linearize", "plant=acrobot", f"plant.preset={preset}", "plant.link_mass_2=1.5")
    p = builders.build_plant(cfg.plant)
    assert p.preset == preset and p.params.link_mass_2 == 1.5


def test_friction_and_rotor_inertia_from_the_command_line() -> None:
    cfg = _compose("linearize", "plant=acrobot", "plant.preset=realaigym",
                   "plant.coulomb_friction_2=0.05", "plant.motor_inertia=6e-5",
                   "plant.gear_ratio=5")  # fmt: skip
    p = builders.build_plant(cfg.plant).params
    assert (p.coulomb_friction_2, p.motor_inertia, p.gear_ratio) == (0.05, 6e-5, 5.0)


def test_misspelt_key_fails_at_compose_time() -> None:
    with pytest.raises(Exception, match="cart_mas"):
        _compose("evaluate", "plant.cart_mas=2")


def test_wrong_type_fails_at_compose_time() -> None:
    with pytest.raises(Exception, match=r"plant\.dt=fast") as info:
        _compose("evaluate", "plant.dt=fast")
    assert "could not be converted to Float" in str(info.value.__cause__)


def test_unknown_option_fails_at_compose_time() -> None:
    with pytest.raises(Exception, match="plant/pendulum"):
        _compose("evaluate", "plant=pendulum")


@pytest.mark.parametrize(
    ("override", "pattern"),
    [("plant.pole_mass=-1", "pole_mass must be"), ("plant.pole_length=0", "pole_length"),
     ("plant.dt=0", "dt must be > 0"), ("plant.input_limit=0", "input_limit must be > 0"),
     ("plant.track_limit=-1", "track_limit"),
     ("plant.preset=spong1994", "unknown cartpole preset")],
)  # fmt: skip
def test_bad_plant_values_name_the_field(override: str, pattern: str) -> None:
    cfg = _compose("evaluate", override)
    with pytest.raises(ConfigError, match=pattern):
        builders.build_plant(cfg.plant)


def test_bad_task_and_disturbance_values_name_the_field() -> None:
    cfg = _compose("evaluate", "task.duration=-2")
    with pytest.raises(ConfigError, match="duration must be > 0"):
        builders.build_task(cfg.task)
    cfg = _compose("evaluate", "disturbance=impulse", "disturbance.duration=0")
    with pytest.raises(ConfigError, match=r"impulse\.duration"):
        builders.build_disturbance(cfg.disturbance)


def test_classical_controller_on_discrete_actions_says_what_fits() -> None:
    cfg = _compose("evaluate", "controller=smc", "task.action=discrete")
    p = builders.build_plant(cfg.plant)
    with pytest.raises(ConfigError, match=r"continuous.*task.action=continuous"):
        builders.build_controller(p, cfg.controller, action=cfg.task.action)


def test_unknown_swingup_gain_is_named() -> None:
    cfg = _compose("evaluate", "controller=energy", "+controller.gains.energy_gian=3")
    p = builders.build_plant(cfg.plant)
    with pytest.raises(ConfigError, match="energy_gian"):
        builders.build_controller(p, cfg.controller)
