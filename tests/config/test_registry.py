"""The controller registry: one line makes a controller a choice of every command.

A toy controller is registered here (its schema derived from its constructor, no yaml)
and run through ``hppo evaluate``'s task and ``hppo compare``'s, as a user's would be.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
import pandas as pd
import pytest
from hydra.core.config_store import ConfigStore
from omegaconf import OmegaConf

from hppo.config import registry
from hppo.config.base import ConfigError
from hppo.config.commands import register_configs
from hppo.config.compose import compose
from hppo.controllers.base import Controller
from hppo.plants import Plant, make_plant
from hppo.types import FloatArray


class DampedPD(Controller):
    """A toy balancer: u = -(kp * angle error + kd * rate) of the pole or first joint."""

    name: ClassVar[str] = "damped_pd"

    def __init__(self, plant: Plant[Any], *, kp: float = 40.0, kd: float = 8.0) -> None:
        super().__init__(plant)
        if kp < 0 or kd < 0:
            raise ValueError(f"kp and kd must be >= 0, got {kp}, {kd}")
        self.kp, self.kd = kp, kd

    def control(self, x: FloatArray) -> FloatArray:
        i = 2 if self.plant.name == "cartpole" else 0  # the pole angle / the first joint
        err = np.angle(np.exp(1j * (x[:, i] - np.pi)))
        return np.asarray(-(self.kp * err + self.kd * x[:, i + 1]), dtype=float)

    def describe(self) -> dict[str, Any]:
        return {"name": self.name, "kp": self.kp, "kd": self.kd}


@pytest.fixture
def toy() -> Iterator[registry.ControllerEntry]:
    entry = registry.register_controller("damped_pd", DampedPD, label="Damped PD")
    register_configs()
    try:
        yield entry
    finally:
        registry.unregister_controller("damped_pd")
        repo = ConfigStore.instance().repo["controller"]
        for key in ("damped_pd.yaml", "schema_damped_pd.yaml"):
            repo.pop(key, None)


def test_the_schema_is_derived_from_the_constructor(toy: registry.ControllerEntry) -> None:
    cfg = compose("evaluate", ["plant=cartpole", "task=balance", "controller=damped_pd"])
    assert OmegaConf.to_container(cfg.controller) == {"name": "damped_pd", "kp": None, "kd": None}
    assert OmegaConf.get_type(cfg.controller) is toy.schema
    # Hydra checks names and types when composing, with its own message
    with pytest.raises(ConfigError, match="kq"):
        compose("evaluate", ["controller=damped_pd", "controller.kq=1"])
    with pytest.raises(ConfigError, match="kp"):
        compose("evaluate", ["controller=damped_pd", "controller.kp=fast"])


def test_a_registered_controller_runs_through_evaluate(toy: registry.ControllerEntry,
                                                        tmp_path: Path) -> None:  # fmt: skip
    from hppo.commands.evaluate import run_evaluate

    cfg = compose("evaluate", ["plant=cartpole", "task=balance", "controller=damped_pd",
                               "controller.kp=60", "episodes=4", "plots=false",
                               "experiment.trajectories=0"])  # fmt: skip
    result = run_evaluate(cfg, tmp_path, command="test")
    episodes = pd.read_csv(tmp_path / "episodes.csv")
    assert set(episodes.controller) == {"damped_pd"} and len(episodes) == 4
    assert 0.0 <= result["success_rate"] <= 1.0
    assert "controller: damped_pd: kp 60, kd 8" in (tmp_path / "summary.md").read_text()


def test_a_registered_controller_runs_through_compare(toy: registry.ControllerEntry,
                                                       tmp_path: Path) -> None:  # fmt: skip
    from hppo.commands.compare.run import run_compare

    cfg = compose("compare", [
        "plant=cartpole", "controllers=[lqr,damped_pd]", "seeds=1", "episodes=2",
        "workers=1", "scenarios=[none,impulse]", "noise_episodes=0", "gif=false",
        f"model_cache={tmp_path / 'models'}",
    ])  # fmt: skip
    result = run_compare(cfg, tmp_path / "run")
    assert not (tmp_path / "models").exists()  # no learner among the controllers: none trained
    episodes = pd.read_csv(tmp_path / "run" / "episodes.csv")
    assert list(dict.fromkeys(episodes.controller)) == ["lqr", "damped_pd"]
    assert set(episodes.task) == {"balance"}  # a balancer: evaluated from near upright
    table = pd.read_csv(tmp_path / "run" / "table1.csv", dtype=str)
    assert {"LQR", "Damped PD"} <= set(table.columns)
    assert set(result["success_rate"]) == {
        f"cartpole/{c}/{s}" for c in ("lqr", "damped_pd") for s in ("none", "impulse")
    }


def test_an_unknown_controller_is_one_line() -> None:
    with pytest.raises(ConfigError, match=r"^controller: unknown controller 'pid'; choose one of"):
        registry.controller_entry("pid")
    with pytest.raises(ValueError, match="registered already"):
        registry.register_controller("lqr", DampedPD)


def test_a_plant_without_an_energy_swing_up_is_one_line() -> None:
    from hppo.config.controllers import build_energy

    plant = make_plant("cartpole")
    plant.name = "pendubot"  # a plant no energy law is written for
    with pytest.raises(ConfigError, match=r"no energy swing-up for the pendubot; there is one"):
        build_energy(plant, {"name": "energy", "gains": {}, "balancer": {"name": "lqr"},
                             "switch": {"kind": "verticality"}})  # fmt: skip
