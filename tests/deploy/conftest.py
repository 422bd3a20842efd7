"""Valid export folders for the schema's tests and the fuzz, without training.

Three classical exports by ``hppo export`` (every balancer, swing-up, switch and
estimator kind between them), and a hybrid and a PPO folder made from two of them with
a tiny ONNX policy (a linear map, clipped to the input limit) in place of a trained one:
the ``policy`` section as :func:`hppo.commands.export.export_onnx` writes it.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hppo.commands.export import run_export
from hppo.config.commands import register_configs
from hppo.config.compose import compose

#: name: hppo export overrides
CLASSICAL = {
    "acrobot_energy": ["controller=energy", "plant=acrobot", "plant.preset=realaigym"],
    "cartpole_energy": ["controller=energy", "plant=cartpole", "controller.balancer.variant=paper",
                        "controller.switch.kind=verticality", "estimator=none"],
    "cartpole_lqr": ["controller=lqr", "plant=cartpole"],
}  # fmt: skip


def write_policy(path: Path, obs_dim: int, limit: float) -> None:
    """A policy.onnx: observation (n, obs_dim) float32 -> input (n, 1), |input| <= limit."""
    onnx = pytest.importorskip("onnx")
    from onnx import TensorProto, helper, numpy_helper

    w = np.linspace(-1.0, 1.0, obs_dim, dtype=np.float32).reshape(obs_dim, 1) * limit
    inits = [numpy_helper.from_array(w, "W"),
             numpy_helper.from_array(np.array(-limit, dtype=np.float32), "lo"),
             numpy_helper.from_array(np.array(limit, dtype=np.float32), "hi")]  # fmt: skip
    nodes = [helper.make_node("MatMul", ["observation", "W"], ["z"]),
             helper.make_node("Clip", ["z", "lo", "hi"], ["input"])]  # fmt: skip
    graph = helper.make_graph(
        nodes, "policy",
        [helper.make_tensor_value_info("observation", TensorProto.FLOAT, ["n", obs_dim])],
        [helper.make_tensor_value_info("input", TensorProto.FLOAT, ["n", 1])], inits,
    )  # fmt: skip
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)])
    model.ir_version = 8
    onnx.save(model, str(path))


def _with_policy(src: Path, out: Path, controller: str, drop: tuple[str, ...]) -> Path:
    shutil.copytree(src, out)
    spec: dict[str, Any] = json.loads((out / "controller.json").read_text())
    obs_dim = len(spec["plant"]["observation"])
    write_policy(out / "policy.onnx", obs_dim, float(spec["plant"]["input_limit"]))
    spec["policy"] = {"file": "policy.onnx", "observation": "observation", "output": "input",
                      "obs_dim": obs_dim, "action": "continuous",
                      "normalized_inside": False}  # fmt: skip
    spec["controller"], spec["action_repeat"] = controller, 2
    for key in drop:
        spec.pop(key)
    (out / "controller.json").write_text(json.dumps(spec, indent=2) + "\n")
    return out


@pytest.fixture(scope="session")
def exports(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Five valid export folders by name (three exported, two with a tiny policy)."""
    register_configs()
    root = tmp_path_factory.mktemp("exports")
    out = {}
    for name, ov in CLASSICAL.items():
        out[name] = root / name
        run_export(compose("export", ov), out[name], command="hppo export " + " ".join(ov))
    out["acrobot_hybrid"] = _with_policy(out["acrobot_energy"], root / "acrobot_hybrid",
                                         "hybrid", ("swingup",))  # fmt: skip
    out["cartpole_ppo"] = _with_policy(out["cartpole_lqr"], root / "cartpole_ppo", "ppo",
                                       ("balancer",))  # fmt: skip
    return out
