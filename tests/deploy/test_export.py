"""``hppo export`` + :mod:`hppo.deploy`: the exported controller gives the in-process inputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf

import hppo.deploy
from hppo.cli.main import main
from hppo.commands.export import _model_config
from hppo.commands.train import run_train
from hppo.config import builders
from hppo.config.commands import register_configs
from hppo.config.compose import compose
from hppo.disturbances.sensor import default_sensor_std
from hppo.envs.core import OBS_BOUND
from hppo.envs.tasks import TaskSpec
from hppo.plants import kernels

register_configs()


@pytest.fixture(scope="module")
def hybrids(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A briefly trained hybrid per plant (the inputs must agree, not the policy be good)."""
    out = {}
    for plant, preset in (("cartpole", "paper"), ("acrobot", "realaigym")):
        run = tmp_path_factory.mktemp(plant)
        ov = [f"plant={plant}", f"plant.preset={preset}", "controller=hybrid",
              "total_steps=1024", "experiment.n_envs=4", "eval_every=0", "eval_episodes=0",
              "checkpoint_every=0", "progress=false"]  # fmt: skip
        run_train(compose("train", ov), run)
        out[plant] = run
    return out


def _in_process(model: Path, handover: float | None = None,  # type: ignore[no-untyped-def]
                estimator: dict | None = None):  # type: ignore[type-arg]  # fmt: skip
    src, action = _model_config(model)
    if handover is not None:
        src.controller.switch.handover = handover
    if estimator is not None:
        src.estimator = OmegaConf.create(estimator)
    ecfg = OmegaConf.create({"plant": src.plant, "controller": src.controller,
                             "estimator": src.estimator, "model": str(model)})  # fmt: skip
    plant = builders.build_plant(ecfg.plant)
    ctrl = builders.config_controller(ecfg, plant, TaskSpec(action=action))  # type: ignore[arg-type]
    est = builders.build_estimator(ecfg.estimator)
    est.bind(plant, 1, default_sensor_std(plant))
    return plant, ctrl, est


def _lockstep(
    chain: tuple, folder: Path, x0: np.ndarray, seconds: float
) -> tuple[float, list[int]]:  # type: ignore[type-arg]
    """The exported controller drives our plant in closed loop under encoder noise; the
    in-process ``chain`` (plant, controller, bound estimator: Kalman filter -> observation ->
    controller.predict) is fed the same measurements.  Returns the largest input difference
    and the modes seen."""
    plant, ctrl, est = chain
    dep = hppo.deploy.load(folder)
    rng = np.random.default_rng(1)
    std = default_sensor_std(plant)
    x, u_prev, worst, modes = x0[None, :].copy(), 0.0, 0.0, []
    for k in range(round(seconds / plant.dt)):
        y = x[0] + rng.standard_normal(4) * std
        if k == 0:
            est.reset_rows(np.array([0]), y[None])
        else:
            est.update(np.array([0]), y[None], np.array([u_prev]))
        obs = kernels.observe(plant.kernel, np.ascontiguousarray(est.estimate()), OBS_BOUND)
        a, _ = ctrl.predict(obs, None, np.array([k == 0]), True)
        expected = float(np.clip(a[0, 0], -1, 1)) * plant.input_limit
        u_prev = dep.step(y)
        worst = max(worst, abs(expected - u_prev))
        modes.append(dep.mode)
        assert dep.mode == int(ctrl.mode[0])
        x = plant.step(x, np.array([[u_prev]]))
    return worst, sorted(set(modes))


@pytest.mark.parametrize("plant", ["cartpole", "acrobot"])
def test_the_exported_hybrid_gives_the_in_process_inputs(plant: str, hybrids: dict[str, Path],
                                                         tmp_path: Path) -> None:  # fmt: skip
    out = tmp_path / "export"
    assert main(["export", f"model={hybrids[plant]}", f"hydra.run.dir={out}"]) == 0
    spec = json.loads((out / "controller.json").read_text())
    assert spec["controller"] == "hybrid" and spec["estimator"]["kind"] == "kalman"
    assert {"policy", "balancer", "switch"} <= set(spec) and (out / "policy.onnx").is_file()
    assert "hppo.deploy.load" in (out / "README.md").read_text()
    model = hybrids[plant]
    p = builders.build_plant(_model_config(model)[0].plant)
    # from hanging (the policy drives) and from near upright (the balancer takes over)
    worst, _ = _lockstep(_in_process(model), out, p.hanging + 0.02,
                         5.0 if plant == "cartpole" else 2.0)  # fmt: skip
    assert worst < 1e-5
    near = p.upright + np.array([0.0, 0.0, 0.03, 0.0] if plant == "cartpole" else [0.004, 0, 0, 0])
    worst, modes = _lockstep(_in_process(model), out, near, 3.0)
    assert worst < 1e-5 and 1 in modes
    # the balancer and the switch may change, as in hppo evaluate: a hand-over here
    out2 = tmp_path / "handover"
    assert main(["export", f"model={model}", "controller=hybrid", "controller.switch.handover=0.1",
                 f"hydra.run.dir={out2}"]) == 0  # fmt: skip
    assert json.loads((out2 / "controller.json").read_text())["switch"]["handover"] == 0.1
    assert spec["switch"]["handover"] == 0.0
    worst, _ = _lockstep(_in_process(model, 0.1), out2, p.hanging + 0.02, 2.0)
    assert worst < 1e-5
    # and the estimator, as hppo robustness scores a model with another: a bank of delays
    out3 = tmp_path / "bank"
    assert main(["export", f"model={model}", "estimator=kalman", "estimator.process_std=30",
                 "estimator.delays=[0,0.01]", f"hydra.run.dir={out3}"]) == 0  # fmt: skip
    est = json.loads((out3 / "controller.json").read_text())["estimator"]
    assert est["delay_steps"] == [0, round(0.01 / p.dt)] and est["process_std"] == 30
    bank = {"name": "kalman", "process_std": 30.0, "delays": [0.0, 0.01]}
    worst, _ = _lockstep(_in_process(model, estimator=bank), out3, p.hanging + 0.02, 2.0)
    assert worst < 1e-5


@pytest.mark.parametrize(("plant", "preset", "delay", "handover"),
                         [("cartpole", "paper", 0.0, 0.0), ("acrobot", "realaigym", 0.0, 0.0),
                          ("acrobot", "realaigym", 0.01, 0.0),
                          ("acrobot", "realaigym", 0.0, 0.1),
                          ("pendubot", "realaigym", 0.0, 0.0)])  # fmt: skip
def test_the_exported_energy_swingup_gives_the_in_process_inputs(
    plant: str, preset: str, delay: float, handover: float, tmp_path: Path
) -> None:
    """The classical bench: energy swing-up, designed SMC, level-set switch, Kalman filter
    (also one that predicts through a delay, and a switch that carries the input over);
    from hanging through the swing-up and the hand-over."""
    out = tmp_path / "energy"
    ov = ["controller=energy", f"plant={plant}", f"plant.preset={preset}",
          f"estimator.delay={delay}", f"controller.switch.handover={handover}"]  # fmt: skip
    assert main(["export", *ov, f"hydra.run.dir={out}"]) == 0
    spec = json.loads((out / "controller.json").read_text())
    assert spec["controller"] == "energy"
    assert spec["estimator"]["delay_steps"] == round(delay / 0.002 if delay else 0)
    cfg = compose("evaluate", ov)
    p = builders.build_plant(cfg.plant)
    ctrl = builders.config_controller(cfg, p, TaskSpec())
    est = builders.build_estimator(cfg.estimator)
    est.bind(p, 1, default_sensor_std(p))
    worst, modes = _lockstep((p, ctrl, est), out, p.hanging.copy(), 8.0)
    assert worst < 1e-5 and modes == [0, 1]
    assert spec["switch"]["handover"] == handover


@pytest.mark.parametrize("balancer", ["lqr", "smc", "lqr_observer"])
def test_an_exported_pendubot_balancer_gives_the_in_process_inputs(
    balancer: str, tmp_path: Path
) -> None:
    """``hppo export plant=pendubot controller=lqr|smc``: the torque on the shoulder, its
    model's equations in plain Python; in lockstep from near upright under encoder noise.
    ``lqr_observer``: with the disturbance observer told a delay (its forces' rows)."""
    out = tmp_path / balancer
    ov = [f"controller={balancer.split('_')[0]}", "plant=pendubot"]
    if balancer == "lqr_observer":
        ov += ["estimator.disturbance_std=3", "estimator.delay=0.01"]
    assert main(["export", *ov, f"hydra.run.dir={out}"]) == 0
    spec = json.loads((out / "controller.json").read_text())
    assert spec["plant"]["name"] == "pendubot" and spec["plant"]["preset"] == "realaigym"
    assert len(spec["estimator"]["M"]) == (6 if balancer == "lqr_observer" else 4)
    if balancer == "lqr_observer":  # the folder's README says what runs
        assert ("kalman, told a measurement delay of 5 periods, a disturbance observer (3 N m/s, "
                "all joints)") in (out / "README.md").read_text()  # fmt: skip
    cfg = compose("evaluate", ov)
    p = builders.build_plant(cfg.plant)
    ctrl = builders.config_controller(cfg, p, TaskSpec(name="balance"))
    est = builders.build_estimator(cfg.estimator)
    est.bind(p, 1, default_sensor_std(p))
    worst, _ = _lockstep((p, ctrl, est), out, p.upright + np.array([0.02, -0.01, 0.0, 0.0]), 1.0)
    assert worst < 1e-5
    if balancer == "lqr_observer":  # its forces moved (the noise), and the inputs agreed
        assert np.abs(est.forces).max() > 1e-3, est.forces  # type: ignore[attr-defined]


def test_a_balancer_exports_and_a_model_is_exported_as_it_trained(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "lqr"
    assert main(["export", "controller=lqr", "plant=cartpole", f"hydra.run.dir={out}"]) == 0
    dep = hppo.deploy.load(out)
    plant = builders.build_plant(OmegaConf.create({"name": "cartpole", "preset": "paper"}))
    from hppo.controllers.lqr import LQRController

    lqr = LQRController(plant)
    x = plant.upright + np.array([0.1, 0.0, 0.05, 0.0])
    dep.reset()
    u = dep.step(x)  # the first measurement starts the filter at the measured channels
    # (observations are float32, as the env emits them: ~1e-7 from the float64 law)
    assert abs(u - float(np.clip(lqr.control(np.r_[x[0], 0, x[2], 0])[0], -20, 20))) < 1e-5
    capsys.readouterr()
    assert main(["export", f"model={tmp_path}", "plant=cartpole",
                 f"hydra.run.dir={tmp_path / 'm'}"]) == 2  # fmt: skip
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "exported as it trained" in err[0] and "plant=cartpole" in err[0]


def test_importing_hppo_deploy_loads_no_torch_and_no_sb3() -> None:
    """Nor numba, scipy, gymnasium or hydra; of hppo, only the numpy modules of hppo.plants
    (the equations of motion the simulation compiles, the parameters and their checks)."""
    code = "import json, sys, hppo.deploy; print(json.dumps(sorted(sys.modules)))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    loaded = json.loads(out.stdout)
    heavy = {"torch", "stable_baselines3", "numba", "llvmlite", "scipy", "gymnasium", "hydra",
             "omegaconf", "onnxruntime", "pandas"}  # fmt: skip
    assert [m for m in loaded if m.split(".")[0] in heavy] == []
    ours = [m for m in loaded if m.startswith("hppo.")]
    assert "hppo.plants.equations" in ours and "hppo.plants.kernels" not in ours
    allowed = ("hppo.deploy", "hppo.plants", "hppo.types", "hppo.validation")
    assert [m for m in ours if not m.startswith(allowed)] == [], ours


def test_an_exported_bank_of_delays_estimates_as_in_process(tmp_path: Path) -> None:
    """``estimator.delays``: the exported bank of filters, fed the noisy angles of a swing
    under a bang-bang torque 8 periods late, tells the same member and the same estimate as
    hppo's, period by period; the folder's README says it is a bank."""
    ov = ["controller=lqr", "plant=pendubot", "estimator.disturbance_std=3",
          "estimator.delays=[0,0.01,0.016,0.03]"]  # fmt: skip
    out = tmp_path / "bank"
    assert main(["export", *ov, f"hydra.run.dir={out}"]) == 0
    spec = json.loads((out / "controller.json").read_text())
    assert spec["estimator"]["delay_steps"] == [0, 5, 8, 15]
    assert "a bank of filters for measurement delays of [0, 5, 8, 15] periods" in (
        out / "README.md").read_text()  # fmt: skip
    cfg = compose("evaluate", ov)
    plant = builders.build_plant(cfg.plant)
    est = builders.build_estimator(cfg.estimator)
    est.bind(plant, 1, default_sensor_std(plant))
    dep = hppo.deploy.load(out).estimator
    rng = np.random.default_rng(3)
    x = plant.hanging[None, :] + np.array([[0.1, -0.1, 0.0, 0.0]])
    past = [x.copy()] * 9
    told, u_prev = set(), 0.0
    for k in range(600):
        u = 2.0 * np.sign(np.sin(2 * np.pi * 5 * k * plant.dt + 0.1))  # 5 Hz
        y = past[0][0] + rng.standard_normal(4) * default_sensor_std(plant)
        if k == 0:
            est.reset_rows(np.array([0]), y[None])
            dep.reset(y)
        else:
            est.update(np.array([0]), y[None], np.array([u_prev]))
            dep.update(y, u_prev)
        np.testing.assert_allclose(dep.x, est.estimate()[0], rtol=0, atol=1e-8)
        assert dep.current == int(est.current[0])  # type: ignore[attr-defined]
        told.add(dep.current)
        u_prev = u
        x = plant.step(x, np.array([[u]]))
        past = [*past[1:], x.copy()]
    assert dep.current == 2 and told >= {0, 2}  # it moved to the true delay's member
