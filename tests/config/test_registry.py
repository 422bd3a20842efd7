"""The registry: one line makes a controller, disturbance or estimator a choice of every command.

A toy controller, disturbance and estimator are registered here (their schemas derived from
their constructors, no yaml) and run through ``hppo evaluate`` (and the controller through
``hppo compare``), as a user's would be.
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
from hppo.disturbances import Disturbance, Rngs
from hppo.estimation import Estimator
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
    plant.name = "furuta"  # a plant no energy law is written for
    with pytest.raises(ConfigError, match=r"no energy swing-up for the furuta; there is one"):
        build_energy(plant, {"name": "energy", "gains": {}, "balancer": {"name": "lqr"},
                             "switch": {"kind": "verticality"}})  # fmt: skip


# ------------------------------------------------------ plants, disturbances, estimators


class AngleBias(Disturbance):
    """A toy sensor fault: the first angle channel reads ``bias`` rad too much."""

    name: ClassVar[str] = "angle_bias"

    def __init__(self, bias: float = 0.05) -> None:
        super().__init__()
        self.bias = float(bias)

    def measure(self, x: FloatArray, rngs: Rngs, rows: np.ndarray | None = None) -> FloatArray:
        y = np.array(x, dtype=float)
        y[:, 2 if self._nominal().name == "cartpole" else 0] += self.bias
        return y


class Smoother(Estimator):
    """A toy estimator: an exponential average of the measurements."""

    name: ClassVar[str] = "smoother"
    passthrough: ClassVar[bool] = False

    def __init__(self, alpha: float = 0.5) -> None:
        super().__init__()
        self.alpha = float(alpha)

    def update(self, rows: np.ndarray, y: FloatArray, u: FloatArray) -> None:
        self.x_hat[rows] = self.alpha * y + (1 - self.alpha) * self.x_hat[rows]

    def describe(self) -> dict[str, Any]:
        return {"estimator": self.name, "alpha": self.alpha}


@pytest.fixture
def toy_options() -> Iterator[None]:
    registry.register_disturbance("angle_bias", AngleBias)
    registry.register_estimator("smoother", Smoother)
    register_configs()
    try:
        yield
    finally:
        registry.unregister("disturbance", "angle_bias")
        registry.unregister("estimator", "smoother")
        repo = ConfigStore.instance().repo
        for group, name in (("disturbance", "angle_bias"), ("estimator", "smoother")):
            for key in (f"{name}.yaml", f"schema_{name}.yaml"):
                repo[group].pop(key, None)


def test_registered_disturbance_and_estimator_are_options(toy_options: None) -> None:
    cfg = compose("evaluate", ["plant=cartpole", "disturbance=angle_bias", "estimator=smoother",
                               "disturbance.bias=0.2"])  # fmt: skip
    assert OmegaConf.to_container(cfg.disturbance) == {"name": "angle_bias", "bias": 0.2}
    assert OmegaConf.to_container(cfg.estimator) == {"name": "smoother", "alpha": None}
    with pytest.raises(ConfigError, match="alpah"):
        compose("evaluate", ["estimator=smoother", "estimator.alpah=1"])


def test_registered_disturbance_and_estimator_run_through_evaluate(
    toy_options: None, tmp_path: Path
) -> None:
    from hppo.commands.evaluate import run_evaluate

    base = ["plant=cartpole", "task=balance", "controller=lqr", "episodes=3", "plots=false",
            "experiment.trajectories=0", "task.duration=2", "task.start_spread=0"]  # fmt: skip
    clean = run_evaluate(compose("evaluate", base), tmp_path / "clean", command="test")
    biased = run_evaluate(compose("evaluate", [*base, "disturbance=angle_bias",
                                               "disturbance.bias=0.1", "estimator=smoother"]),
                          tmp_path / "biased", command="test")  # fmt: skip
    episodes = pd.read_csv(tmp_path / "biased" / "episodes.csv")
    assert set(episodes.scenario) == {"angle_bias"} and len(episodes) == 3
    assert "smoother" in (tmp_path / "biased" / "summary.md").read_text()
    # LQR balances the biased reading: the true pole settles 0.1 rad off upright
    assert biased["rms_angle_error_deg"] > clean["rms_angle_error_deg"] + 1.0


def test_registering_an_option_twice_or_off_schema_is_refused() -> None:
    from hppo.config.schemas import KalmanConfig

    with pytest.raises(ValueError, match="registered already"):
        registry.register_disturbance("impulse", AngleBias)
    with pytest.raises(ValueError, match="must subclass DisturbanceConfig"):
        registry.register_disturbance("angle_bias", AngleBias, KalmanConfig)
    assert "angle_bias" not in registry.OPTIONS["disturbance"]


def test_every_built_in_option_is_registered_with_its_class() -> None:
    from hppo.config.commands import group_schemas
    from hppo.disturbances import DISTURBANCES
    from hppo.estimation import ESTIMATORS
    from hppo.plants import PLANTS

    schemas = group_schemas()
    for group, classes in (("plant", PLANTS), ("disturbance", DISTURBANCES),
                           ("estimator", ESTIMATORS)):  # fmt: skip
        assert set(registry.OPTIONS[group]) == set(classes) == set(schemas[group]), group
        for name, entry in registry.OPTIONS[group].items():
            assert entry.cls is classes[name]
            assert entry.cls.name == name


def test_the_paper_variant_of_smc_is_a_balancer() -> None:
    from hppo.commands.compare.cells import swings_up

    assert registry.option_entry("smc_paper").name == "smc"
    assert [swings_up(c) for c in ("ppo", "smc_paper", "smc", "hybrid", "lqr", "energy")] == [
        True, False, False, True, False, True]  # fmt: skip
    with pytest.raises(ConfigError, match=r"^compare\.controllers: unknown controller 'pid'"):
        swings_up("pid")


def test_a_schema_is_stored_again_only_when_its_entry_changed() -> None:
    """A second ``register_configs`` keeps Hydra's entries; one replaced is stored again."""
    register_configs()
    cs = ConfigStore.instance()
    plants = cs.repo["plant"]
    before = dict(plants)
    register_configs()
    assert all(plants[k] is before[k] for k in before)  # nothing made again
    cs.store(group="plant", name="schema_acrobot", node={"not": "a plant"})
    register_configs()
    restored = plants["schema_acrobot.yaml"]
    assert restored is not before["schema_acrobot.yaml"] and "link_mass_1" in restored.node
    composed = compose("evaluate", ["plant=acrobot"]).plant
    assert "link_mass_1" in composed and "not" not in composed
