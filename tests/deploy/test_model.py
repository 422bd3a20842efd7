"""The model :mod:`hppo.deploy` predicts with equals hppo's plant: the compiled step, the
numpy integrator, the derivatives, the energy, the observation and the errors."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from hppo.commands.export import plant_spec
from hppo.controllers.errors import state_error
from hppo.deploy.plants import Model
from hppo.plants import make_plant
from hppo.plants.base import Plant, wrap_angle
from hppo.plants.integrators import integrate

#: every preset, and the acrobot with the terms no preset sets (Coulomb friction, rotor
#: inertia, joint friction); each with both integrators
PLANTS = [
    ("cartpole", "paper", {}),
    ("cartpole", "gymnasium", {}),
    ("acrobot", "paper", {}),
    ("acrobot", "gymnasium", {}),
    ("acrobot", "spong1994", {}),
    ("acrobot", "realaigym", {}),
    ("acrobot", "realaigym", {"coulomb_friction_1": 0.2, "coulomb_friction_2": -0.1,
                              "joint_friction_1": 0.05, "motor_inertia": 1e-4}),
    ("pendubot", "realaigym", {}),
    ("pendubot", "paper", {"coulomb_friction_1": 0.2, "joint_friction_2": 0.05}),
]  # fmt: skip
IDS = [f"{n}-{p}" + ("-friction" if o else "") for n, p, o in PLANTS]
TOL = {"rtol": 1e-12, "atol": 1e-12}


def _pair(name: str, preset: str, overrides: dict[str, Any]) -> tuple[Plant[Any], Model]:
    """A plant, and the deploy model of its exported ``controller.json`` section."""
    plant = make_plant(name, preset, **overrides)
    return plant, Model(json.loads(json.dumps(plant_spec(plant))))


def _draws(plant: Plant[Any], n: int = 40) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(3)
    x = rng.uniform(-np.pi, np.pi, size=(n, 4)) * np.array([1.0, 1.0, 2.0, 2.0])
    u = rng.uniform(-1.0, 1.0, size=(n, 1)) * plant.input_limit
    return x, u


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
@pytest.mark.parametrize("substeps", [1, 3])
@pytest.mark.parametrize(("name", "preset", "overrides"), PLANTS, ids=IDS)
def test_the_deploy_step_equals_the_compiled_kernel_and_the_numpy_integrator(
    name: str, preset: str, overrides: dict[str, Any], integrator: str, substeps: int
) -> None:
    plant, model = _pair(name, preset, {**overrides, "integrator": integrator,
                                        "substeps": substeps})  # fmt: skip
    x, u = _draws(plant)
    ours = np.stack([model.step(x[i], float(u[i, 0])) for i in range(len(x))])
    np.testing.assert_allclose(ours, plant.step(x, u), **TOL)  # the compiled kernel
    ref = integrate(plant.dynamics, 0.0, x, u, plant.params, plant.dt, method=integrator,
                    substeps=substeps)  # fmt: skip
    ai, ri = list(plant.angle_index), list(plant.rate_index)
    ref[:, ai] = wrap_angle(ref[:, ai])
    if plant.velocity_limit is not None:
        ref[:, ri] = np.clip(ref[:, ri], -np.array(plant.velocity_limit), plant.velocity_limit)
    np.testing.assert_allclose(ours, ref, **TOL)
    # the derivatives the designed sliding mode and the swing-up split into f and g
    d = np.stack([model.derivatives(x[i], float(u[i, 0])) for i in range(len(x))])
    np.testing.assert_allclose(d, plant.derivatives(x, u), **TOL)


@pytest.mark.parametrize(("name", "preset", "overrides"), PLANTS, ids=IDS)
def test_the_deploy_models_energy_observation_and_errors_equal_hppos(
    name: str, preset: str, overrides: dict[str, Any]
) -> None:
    plant, model = _pair(name, preset, overrides)
    x, _ = _draws(plant)
    obs = plant.observe(x)
    for i in range(len(x)):
        np.testing.assert_array_equal(model.observe(x[i], np.inf), obs[i])
        np.testing.assert_array_equal(model.state_from_obs(obs[i]), plant.state_from_obs(obs[i])[0])
        np.testing.assert_allclose(model.error(x[i]), state_error(plant, x[i : i + 1])[0], **TOL)
        assert model.verticality(x[i]) == pytest.approx(plant.verticality(x[i])[0], abs=1e-15)
        if name in ("acrobot", "pendubot"):
            mass = plant.mass_matrix(x[i : i + 1])[0]  # type: ignore[attr-defined]
            np.testing.assert_allclose(model.mass_matrix(x[i]), mass, **TOL)
            assert model.energy(x[i]) == pytest.approx(plant.energy(x[i])[0], rel=1e-12, abs=1e-12)


def test_a_controller_json_whose_parameters_are_not_the_plants_is_refused() -> None:
    spec = json.loads(json.dumps(plant_spec(make_plant("acrobot", "realaigym"))))
    del spec["params"]["motor_inertia"]
    with pytest.raises(ValueError, match="acrobot's params must be"):
        Model(spec)
    spec["params"] |= {"motor_inertia": 0.0, "link_mass_2": -1.0}
    with pytest.raises(ValueError, match="link_mass_2 must be"):
        Model(spec)
