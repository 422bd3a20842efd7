"""``hppo export``: a trained (or classical) controller as a folder a robot can run.

``policy.onnx`` (PPO's policy with the observation normalisation and the
action's scaling folded in: raw observation in, applied input out),
``controller.json`` (everything else: the plant model the estimator and the
balancer use, limits, control period and action repeat, the balancer's law and
gains, the switch rule, the estimator's gain) and ``README.md``.
:mod:`hppo.deploy` runs it with numpy and onnxruntime only.

The objects are built as ``hppo evaluate`` builds them (:mod:`hppo.config.builders`,
from the trained run's own config) and serialised from what they computed, so the
export is the controller that was evaluated.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from hppo.config import builders
from hppo.config.base import ConfigError
from hppo.controllers.acrobot_energy import AcrobotEnergySwingUp
from hppo.controllers.energy import CartPoleEnergySwingUp
from hppo.controllers.lqr import LQRController
from hppo.controllers.pendubot_energy import PendubotEnergySwingUp
from hppo.controllers.sliding_mode import ANGLE_RATE, DESIGNED, SlidingModeController
from hppo.controllers.switched import SwitchedController
from hppo.controllers.switching import LevelSetSwitch, VerticalitySwitch
from hppo.deploy.schema import FORMAT, FORMAT_VERSION
from hppo.disturbances.sensor import default_sensor_std
from hppo.envs.core import DISCRETE_INPUTS
from hppo.envs.tasks import TaskSpec
from hppo.estimation import Estimator, KalmanFilter
from hppo.plants.base import Plant
from hppo.reports.tables import write_text

OUTPUT_FILES = ("controller.json", "policy.onnx", "README.md")
FORMATS = ("onnx",)


def plant_spec(plant: Plant[Any]) -> dict[str, Any]:
    """The plant section: the model the estimator's predictor and the balancer use.

    :meth:`~hppo.plants.base.Plant.describe`, and what the runtime needs besides.
    """
    d = plant.describe()
    return {
        "name": d.pop("plant"),
        **d,
        "preset": str(plant.preset),
        "input": f"{plant.input_name} [{plant.input_unit}]",
        "upright": [float(v) for v in plant.upright],
        "angle_index": list(plant.angle_index),
        "state": list(plant.state_names),
        "observation": list(getattr(plant, "obs_names", ())),
    }


def estimator_spec(est: Estimator) -> dict[str, Any]:
    """The estimator section: a Kalman filter's gain ``M``, design and poles, else ``none``."""
    if isinstance(est, KalmanFilter):
        out = {"kind": "kalman", "measured": est.measured, "process_std": est.process_std,
               "channels": [int(c) for c in est.channels], "M": est.M.tolist(),
               "design_sensor_std": est.sensor_std.tolist(),
               "poles": [[float(p.real), float(p.imag)] for p in est.poles],
               "delay_steps": int(est.delay_steps)}  # fmt: skip
        if len(est.bank_steps) > 1:  # a bank of delays, the told one chosen by its innovations
            out |= {"delay_steps": list(est.bank_steps), "delay_memory": est.delay_memory,
                    "delay_switch": est.delay_switch}  # fmt: skip
        if est.disturbance_std > 0:  # a disturbance observer: M has the forces' two rows
            out |= {"disturbance_std": est.disturbance_std,
                    "disturbance_joints": est.disturbance_joints}  # fmt: skip
        return out
    return {"kind": "none"}


def balancer_spec(b: Any) -> dict[str, Any]:
    """The balancer section: LQR's gain ``K``, or the sliding-mode law (designed or the paper's).

    Raises
    ------
    ConfigError
        For any other balancer (only LQR and SMC are exportable).
    """
    if isinstance(b, LQRController):
        return {"kind": "lqr", "K": b.K[0].tolist()}
    if isinstance(b, SlidingModeController) and b.variant == DESIGNED:
        return {"kind": "smc_designed", "c": b.c.tolist(), "k": b.k, "eta": b.eta, "phi": b.phi,
                "min_gain_ratio": b.min_gain_ratio}  # fmt: skip
    if isinstance(b, SlidingModeController):
        return {"kind": "smc_paper", "pairs": [list(p) for p in ANGLE_RATE[b.plant.name]],
                "lambdas": list(b.lambdas), "gains": list(b.gains), "weights": list(b.weights),
                "error_sign": b.error_sign, "eta": b.eta, "phi": b.phi}  # fmt: skip
    raise ConfigError(f"the {type(b).__name__} balancer is not exportable (lqr and smc are)")


def swingup_spec(c: Any) -> dict[str, Any]:
    """The energy swing-up's law and every constant it computed."""
    if isinstance(c, AcrobotEnergySwingUp):
        return {"kind": "energy_acrobot", "variant": c.variant, "kp": c.kp, "kd": c.kd,
                "alpha": c.alpha, "energy_gain": c.energy_gain, "kick": c.kick,
                "rate_scale": c.rate_scale, "xk_kd": c.xk_kd, "xk_kp": c.xk_kp,
                "xk_kv": c.xk_kv, "top_energy": c.top_energy, "bottom_energy": c.bottom_energy,
                "pump_energy": c.pump_energy, "excess_energy": c.excess_energy}  # fmt: skip
    if isinstance(c, PendubotEnergySwingUp):
        return {"kind": "energy_pendubot", "kp": c.kp, "kd": c.kd, "energy_gain": c.energy_gain,
                "top_energy": c.top_energy}  # fmt: skip
    if isinstance(c, CartPoleEnergySwingUp):
        p = c.plant.params
        return {"kind": "energy_cartpole", "energy_gain": c.energy_gain,
                "position_gain": c.position_gain, "velocity_gain": c.velocity_gain,
                "accel_limit": c.accel_limit, "smoothing": c.smoothing,
                "upright_energy": c.upright_energy,
                "pole_inertia_pivot": float(p.pole_inertia_pivot)}  # fmt: skip
    raise ConfigError(f"the swing-up {type(c).__name__} is not exportable (PPO and the energy "
                      "swing-up are)")  # fmt: skip


def switch_spec(rule: Any) -> dict[str, Any]:
    """The switch rule section: the verticality threshold or the level set ``e^T P e < c``.

    Each with its release (and the verticality rule's latch) and its hand-over.

    Raises
    ------
    ConfigError
        For any other rule.
    """
    if isinstance(rule, VerticalitySwitch):
        return {"kind": "verticality", "threshold": rule.threshold, "release": rule.release,
                "latch": rule.latch, "handover": rule.handover}  # fmt: skip
    if isinstance(rule, LevelSetSwitch):
        return {"kind": "levelset", "P": rule.P.tolist(), "c": rule.c,
                "release_c": rule.release_c, "handover": rule.handover}  # fmt: skip
    raise ConfigError(f"the switch rule {type(rule).__name__} is not exportable")


def export_onnx(ppo: Any, plant: Plant[Any], path: Path) -> dict[str, Any]:
    """``ppo``'s policy as ONNX: raw observation (float32, (n, d)) -> applied input (n, 1).

    The graph: VecNormalize's arithmetic in float64 (as hppo computes it), the
    policy network's deterministic action in float32, then the action clipped to
    [-1, 1] (continuous) or looked up (discrete) and times the input limit.
    """
    import torch
    from gymnasium import spaces

    policy = ppo.model
    norm = ppo.obs_norm if ppo.obs_norm is not None and ppo.obs_norm.norm_obs else None
    discrete = isinstance(policy.action_space, spaces.Discrete)
    table = np.asarray(DISCRETE_INPUTS[plant.name], dtype=np.float32) * plant.input_limit

    class Graph(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.policy = policy
            self.mean = self.scale = None
            if norm is not None:
                s, eps = norm.stats, float(norm.settings["epsilon"])
                self.mean = torch.tensor(s["obs_mean"], dtype=torch.float64)
                self.scale = torch.tensor(np.sqrt(s["obs_var"] + eps), dtype=torch.float64)
                self.clip = float(norm.settings["clip_obs"])
            self.table = torch.tensor(table)
            self.limit = float(plant.input_limit)

        def forward(self, obs: torch.Tensor) -> torch.Tensor:
            z = obs
            if self.mean is not None and self.scale is not None:
                z64 = (obs.to(torch.float64) - self.mean) / self.scale
                z = torch.clamp(z64, -self.clip, self.clip).to(torch.float32)
            features = self.policy.extract_features(z, self.policy.pi_features_extractor)
            latent = self.policy.mlp_extractor.forward_actor(features)
            out = self.policy.action_net(latent)
            if discrete:
                return self.table[torch.argmax(out, dim=1)].reshape(-1, 1)
            return torch.clamp(out, -1.0, 1.0) * self.limit

    graph = Graph().eval()
    obs_dim = int(policy.observation_space.shape[0])
    with warnings.catch_warnings(), torch.no_grad():
        warnings.simplefilter("ignore")
        torch.onnx.export(graph, (torch.zeros(1, obs_dim),), str(path), dynamo=False,
                          input_names=["observation"], output_names=["input"],
                          dynamic_axes={"observation": {0: "n"}, "input": {0: "n"}},
                          opset_version=17)  # fmt: skip
    return {"file": path.name, "observation": "observation", "output": "input",
            "obs_dim": obs_dim, "action": "discrete" if discrete else "continuous",
            "normalized_inside": norm is not None}  # fmt: skip


def _model_config(model: Path) -> tuple[DictConfig, str]:
    """The evaluate config of the run that trained ``model``.

    Its plant, controller and estimator sections, as its ``model_meta.json`` recorded them.
    """
    from hppo.rl.model_format import ModelFileError, model_folder, read_meta

    try:
        meta = read_meta(model_folder(model))
    except ModelFileError as e:
        raise ConfigError(f"model={model}: {e}") from None
    saved = meta.get("config")
    if not isinstance(saved, dict) or not {"plant", "controller"} <= set(saved):
        raise ConfigError(f"model={model}: its model_meta.json records no training config "
                          "(exported models need one written by hppo train)")  # fmt: skip
    sections = OmegaConf.create({k: saved.get(k) for k in ("plant", "controller", "estimator")})
    return sections, str(meta.get("action") or "continuous")


def export_folder(controller: Any, plant: Plant[Any], estimator: Estimator, out: Path,
                  source: dict[str, Any]) -> dict[str, Any]:  # fmt: skip
    """Write ``controller.json`` (and ``policy.onnx``) for ``controller`` into ``out``."""
    from hppo.rl.policy import PPOController

    spec: dict[str, Any] = {"format": FORMAT, "format_version": FORMAT_VERSION,
                            "source": source, "plant": plant_spec(plant),
                            "estimator": estimator_spec(estimator)}  # fmt: skip
    ppo = balancer = rule = None
    if isinstance(controller, SwitchedController):
        balancer, rule = controller.balancer, controller.rule
        if isinstance(controller.swingup, PPOController):
            ppo, spec["controller"] = controller.swingup, "hybrid"
        else:
            spec["swingup"] = swingup_spec(controller.swingup)
            spec["controller"] = "energy"
    elif isinstance(controller, PPOController):
        ppo, spec["controller"] = controller, "ppo"
    elif isinstance(controller, LQRController | SlidingModeController):
        balancer, spec["controller"] = controller, controller.name
    else:
        raise ConfigError(f"controller {getattr(controller, 'name', controller)!r} is not "
                          "exportable (ppo, hybrid, energy, lqr and smc are)")  # fmt: skip
    out.mkdir(parents=True, exist_ok=True)
    if ppo is not None:
        spec["policy"] = export_onnx(ppo, plant, out / "policy.onnx")
        spec["action_repeat"] = int(ppo.action_repeat)
    else:
        spec["action_repeat"] = 1
    if balancer is not None:
        spec["balancer"] = balancer_spec(balancer)
    if rule is not None:
        spec["switch"] = switch_spec(rule)
    write_text(out / "controller.json", json.dumps(spec, indent=2) + "\n")
    return spec


def _readme(spec: dict[str, Any], command: str) -> str:
    p = spec["plant"]
    parts = [f"the policy `policy.onnx` acting every {spec['action_repeat']} periods"
             if "policy" in spec else "",
             f"the {spec['swingup']['kind']} swing-up" if "swingup" in spec else "",
             f"the {spec['balancer']['kind']} balancer" if "balancer" in spec else "",
             f"a {spec['switch']['kind']} switch" if "switch" in spec else ""]  # fmt: skip
    what = ", ".join(x for x in parts if x)
    e = spec["estimator"]
    est = e["kind"]
    if isinstance(e.get("delay_steps"), list):
        est += (f", a bank of filters for measurement delays of {e['delay_steps']} periods "
                "telling the one of least innovations")  # fmt: skip
    elif e.get("delay_steps"):
        est += f", told a measurement delay of {e['delay_steps']} periods"
    if e.get("disturbance_std"):
        est += (f", a disturbance observer ({e['disturbance_std']:g} N m/s, "
                f"{e['disturbance_joints']} joints)")  # fmt: skip
    return "\n".join([
        f"# Exported controller: {spec['controller']} for the {p['name']} ({p['preset']})", "",
        "Written by", "", "```", command, "```", "",
        f"- {what}; estimator: {est}",
        f"- control period {p['dt']:g} s; input: {p['input']}, |u| <= {p['input_limit']:g}",
        f"- measurement: the state {p['state']} as the sensors report it (angles in rad, "
        "0 = hanging; rates in rad/s)", "",
        "## Run it (numpy and onnxruntime only: `pip install 'hppo[deploy]'`)", "",
        "```python", "import hppo.deploy", "",
        "ctrl = hppo.deploy.load(\"path/to/this/folder\")",
        "ctrl.reset()  # at the start of each run",
        "while running:  # every ctrl.dt seconds",
        "    y = read_sensors()  # the four state channels",
        "    u = ctrl.step(y)  # the input to apply until the next period",
        "    send_to_motor(u)", "```", "",
        "`controller.json` holds every number the runtime uses (plant model, gains, switch, "
        "estimator gain); `policy.onnx` maps a raw observation "
        f"{p['observation']} to the applied input.", ""])  # fmt: skip


#: the parts of a trained model's controller ``hppo export model=<run>`` may change, as
#: ``hppo evaluate`` and ``hppo robustness`` score it: the balancer, the switch and the
#: estimator (``estimator=<name>`` replaces the trained one, keys change it)
MODEL_CHANGES = ("controller.switch.", "controller.balancer.", "estimator.")


def _task_overrides() -> list[str]:
    """The command line's overrides, inside a Hydra run (else none)."""
    from hydra.core.hydra_config import HydraConfig

    try:
        return [str(o) for o in HydraConfig.get().overrides.task]
    except ValueError:  # not inside a Hydra app
        return []


def run_export(cfg: DictConfig, run_dir: Path, command: str | None = None) -> dict[str, Any]:
    """The ``hppo export`` task: a controller exported into ``run_dir``.

    The controller of ``model=<run>``, or a classical ``controller=``.
    """
    from hppo.runs.folders import command_line, refuse_overwrite

    fmt = str(cfg.get("format", "onnx"))
    if fmt not in FORMATS:
        raise ConfigError(f"format={fmt!r}: choose one of {list(FORMATS)}")
    try:
        import onnx  # noqa: F401  (torch's exporter writes the graph with it)
    except ImportError:
        raise ConfigError(
            "hppo export needs the onnx package: pip install 'hppo[deploy]'"
        ) from None
    run_dir = Path(run_dir)
    refuse_overwrite(run_dir, OUTPUT_FILES, "export")
    model = cfg.get("model")
    action = "continuous"
    overrides = [o.lstrip("+~") for o in _task_overrides()]
    given = [o for o in overrides if o.split("=")[0].split(".")[0]
             in ("plant", "controller", "estimator")]  # fmt: skip
    if model is not None:
        # what may change, as in hppo evaluate: the balancer and the switch (with the
        # model's own controller= to reach them), and the estimator
        refused = [o for o in given
                   if not o.startswith(("controller=", "estimator=", *MODEL_CHANGES))]  # fmt: skip
        if not refused:
            src, action = _model_config(Path(str(model)))
            own = f"controller={src.controller.get('name')}"
            refused = [o for o in given if o.startswith("controller=") and o != own]
        if refused:
            raise ConfigError(f"model={model} is exported as it trained (its plant and "
                              f"controller; only {', '.join(p + '*' for p in MODEL_CHANGES)} "
                              f"and estimator= may change, with the model's own controller=); "
                              f"drop {', '.join(refused)}")  # fmt: skip
        changed = [o.split("=")[0] for o in given if o.startswith(MODEL_CHANGES)]
        ecfg = OmegaConf.create({"plant": src.plant, "controller": src.controller,
                                 "estimator": src.get("estimator"), "model": str(model),
                                 "trust_model": bool(cfg.get("trust_model"))})  # fmt: skip
        if any(o.startswith("estimator=") for o in given):  # another estimator, as named
            ecfg.estimator = cfg.estimator
        for k in changed:
            OmegaConf.update(ecfg, k, OmegaConf.select(cfg, k), force_add=True)
    else:
        ecfg = cfg
    plant = builders.build_plant(ecfg.plant)
    estimator = builders.build_estimator(ecfg.get("estimator"))  # before the controller's design
    controller = builders.config_controller(ecfg, plant, TaskSpec(action=action))  # type: ignore[arg-type]
    if estimator.name != "none":
        estimator.bind(plant, 1, default_sensor_std(plant))
    source = {"model": None if model is None else str(Path(str(model)).resolve()),
              "controller": str(ecfg.controller.name)}  # fmt: skip
    spec = export_folder(controller, plant, estimator, run_dir, source)
    cmd = command if command is not None else command_line()
    write_text(run_dir / "README.md", _readme(spec, cmd))
    print(f"exported {spec['controller']} ({plant.name}, {plant.preset}) to {run_dir}")
    return {"run_dir": str(run_dir), "controller": spec["controller"]}
