""":mod:`hppo.deploy.schema`: every export loads; nonsense is refused in one line naming it;
what the runtime returns is finite and within the input limit."""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import hppo.deploy
from hppo.deploy import DeployError
from hppo.deploy.checks import show


def _copy(exports: dict[str, Path], name: str, tmp_path: Path) -> tuple[Path, dict[str, Any]]:
    folder = tmp_path / name
    shutil.copytree(exports[name], folder)
    return folder, json.loads((folder / "controller.json").read_text())


def _write(folder: Path, spec: Any) -> Path:
    (folder / "controller.json").write_text(json.dumps(spec))
    return folder


def _set(spec: dict[str, Any], path: str, value: Any) -> dict[str, Any]:
    *up, last = path.split(".")
    node = spec
    for k in up:
        node = node[k]
    node[last] = value
    return spec


@pytest.mark.parametrize("name", ["acrobot_energy", "acrobot_hybrid", "cartpole_energy",
                                  "cartpole_lqr", "cartpole_ppo"])  # fmt: skip
def test_every_export_loads_and_its_inputs_are_finite_and_bounded(
    name: str, exports: dict[str, Path]
) -> None:
    ctrl = hppo.deploy.load(exports[name])
    rng = np.random.default_rng(0)
    inputs = [ctrl.step(rng.uniform(-4.0, 4.0, 4)) for _ in range(30)]
    assert all(math.isfinite(u) and abs(u) <= ctrl.input_limit for u in inputs)
    assert len(set(inputs)) > 1  # the controller acts on what it measures


#: (export, field, value): the reviewer's nonsense; each must be refused naming the field
NONSENSE = [
    ("cartpole_lqr", "plant.dt", 0), ("cartpole_lqr", "plant.dt", -1),
    ("cartpole_lqr", "plant.dt", math.nan), ("acrobot_energy", "plant.dt", 2.0),
    ("cartpole_lqr", "plant.input_limit", 0), ("cartpole_lqr", "plant.input_limit", 1e308),
    ("cartpole_lqr", "plant.input_limit", math.nan), ("cartpole_ppo", "action_repeat", -3),
    ("cartpole_ppo", "action_repeat", 0), ("cartpole_ppo", "action_repeat", 2.0),
    ("cartpole_ppo", "policy.obs_dim", 7), ("cartpole_lqr", "plant.params.pole_mass", -1),
    ("acrobot_energy", "plant.substeps", 0), ("acrobot_energy", "estimator.M", [[1.0]]),
    ("cartpole_lqr", "balancer.K", [1.0, 2.0, math.inf, 4.0]),
    ("acrobot_energy", "switch.c", -1.0), ("cartpole_energy", "switch.threshold", 1.5),
    ("acrobot_energy", "swingup.rate_scale", 0.0), ("acrobot_hybrid", "controller", "lqr"),
    ("cartpole_ppo", "policy.file", "/etc/passwd"), ("cartpole_ppo", "policy.file", "../x.onnx"),
    ("cartpole_ppo", "policy.file", "sub/x.onnx"), ("cartpole_ppo", "policy.file", "nope.onnx"),
    ("acrobot_energy", "estimator.delay_steps", -1),
    ("acrobot_energy", "estimator.delay_steps", [0, 5, 5]),
    ("acrobot_energy", "estimator.delay_steps", [0, 2.5]),
    ("acrobot_energy", "estimator.delay_memory", 2.0),  # without a bank
]  # fmt: skip


@pytest.mark.parametrize(("name", "field", "value"), NONSENSE,
                         ids=[f"{f}={v!r}" for _, f, v in NONSENSE])  # fmt: skip
def test_nonsense_is_refused_in_one_line_naming_the_field(
    name: str, field: str, value: Any, exports: dict[str, Path], tmp_path: Path
) -> None:
    folder, spec = _copy(exports, name, tmp_path)
    (folder / "sub").mkdir()  # the files the paths name exist: the path itself is refused
    policy = exports["cartpole_ppo"] / "policy.onnx"
    shutil.copy(policy, folder / "sub" / "x.onnx")
    shutil.copy(policy, tmp_path / "x.onnx")
    with pytest.raises(DeployError) as err:
        hppo.deploy.load(_write(folder, _set(spec, field, value)))
    msg = str(err.value)
    assert "\n" not in msg and msg.startswith(str(folder / "controller.json"))
    top = "controller" if field == "controller" else field
    assert top in msg, msg
    if isinstance(value, list):  # the message names the item that is wrong
        value = next(v for v in value if not (isinstance(v, float) and math.isfinite(v)))
    assert show(value) in msg, msg


def test_an_observers_gain_has_six_rows_and_its_poles_five_or_six(
    exports: dict[str, Path], tmp_path: Path
) -> None:
    """A disturbance observer's gain (two more rows) loads; any other row count, or pole
    counts that do not fit the gain, are refused in one line naming the field."""
    folder, spec = _copy(exports, "acrobot_energy", tmp_path)
    est = spec["estimator"]
    plain_M, plain_poles = est["M"], est["poles"]
    est["M"] = plain_M + [[0.0] * len(plain_M[0])] * 2
    for count in (5, 6):
        est["poles"] = [[0.9, 0.0]] * count
        assert hppo.deploy.load(_write(folder, spec)).estimator.M.shape[0] == 6
    for field, M, poles in (("estimator.poles", est["M"], plain_poles),
                            ("estimator.poles", plain_M, [[0.9, 0.0]] * 5),
                            ("estimator.M", plain_M[:2] + est["M"][4:] + plain_M[2:3],
                             plain_poles)):  # fmt: skip
        est["M"], est["poles"] = M, poles
        with pytest.raises(DeployError) as err:
            hppo.deploy.load(_write(folder, spec))
        assert "\n" not in str(err.value) and f"{field} must be" in str(err.value), err.value


def test_a_bank_of_delays_loads_and_its_choice_settings_are_checked(
    exports: dict[str, Path], tmp_path: Path
) -> None:
    """``delay_steps`` a list: a bank of filters (its members start at the measurement);
    its memory and switch out of range are refused in one line naming the field."""
    folder, spec = _copy(exports, "acrobot_energy", tmp_path)
    spec["estimator"] |= {"delay_steps": [0, 5, 10], "delay_memory": 1.0, "delay_switch": 0.5}
    est = hppo.deploy.load(_write(folder, spec)).estimator
    assert est.bank == [0, 5, 10] and est.current == 0  # type: ignore[union-attr]
    for field, value in (("delay_memory", 0.0), ("delay_switch", 1.5), ("delay_switch", 0)):
        bad = json.loads(json.dumps(spec))
        bad["estimator"][field] = value
        with pytest.raises(DeployError) as err:
            hppo.deploy.load(_write(folder, bad))
        assert "\n" not in str(err.value) and f"estimator.{field} must be" in str(err.value)


@pytest.mark.parametrize("text", ["[]", "null", "", "{", '"x"'])
def test_a_controller_json_that_is_no_object_is_refused(text: str, exports: dict[str, Path],
                                                         tmp_path: Path) -> None:  # fmt: skip
    folder, _ = _copy(exports, "cartpole_lqr", tmp_path)
    (folder / "controller.json").write_text(text)
    with pytest.raises(DeployError, match=r"controller\.json"):
        hppo.deploy.load(folder)


def test_a_policy_that_is_no_onnx_or_a_link_out_of_the_folder_is_refused(
    exports: dict[str, Path], tmp_path: Path
) -> None:
    folder, _ = _copy(exports, "cartpole_ppo", tmp_path)
    (folder / "policy.onnx").write_text("not a model\n")
    with pytest.raises(DeployError, match=r"policy\.file 'policy\.onnx' is not an ONNX model"):
        hppo.deploy.load(folder)
    outside = tmp_path / "elsewhere.onnx"
    shutil.copy(exports["cartpole_ppo"] / "policy.onnx", outside)
    (folder / "policy.onnx").unlink()
    (folder / "policy.onnx").symlink_to(outside)
    with pytest.raises(DeployError, match=r"there is no file 'policy\.onnx' in"):
        hppo.deploy.load(folder)


@pytest.mark.parametrize("bad", [[math.nan, 0, 0, 0], [0, 0, math.inf, 0], [0.0, 1.0, 2.0],
                                 ["1", "2", "3", "4"], None, np.zeros((1, 4))])  # fmt: skip
def test_a_bad_measurement_is_an_error_or_with_zero_the_input_0(
    bad: Any, exports: dict[str, Path]
) -> None:
    ctrl = hppo.deploy.load(exports["acrobot_hybrid"])  # the Kalman filter predicts
    y = np.array([0.1, -0.2, 0.3, 0.0])
    ctrl.step(y)
    with pytest.raises(DeployError, match="measurement") as err:
        ctrl.step(bad)
    assert "\n" not in str(err.value)
    safe = hppo.deploy.load(exports["acrobot_hybrid"], on_bad_measurement="zero")
    u = safe.step(y)
    before = safe.estimate
    assert safe.step(bad) == 0.0
    # the period without a measurement: the model's prediction with the input applied
    np.testing.assert_array_equal(safe.estimate, safe.model.step(before, u))
    assert math.isfinite(safe.step(y))


def test_a_law_whose_input_is_not_finite_gives_0_never_nan(exports: dict[str, Path],
                                                           tmp_path: Path) -> None:  # fmt: skip
    folder, spec = _copy(exports, "cartpole_lqr", tmp_path)
    spec["estimator"] = {"kind": "none"}
    y = np.array([10.0, 10.0, np.pi, 0.0])  # e = (10, 10, 0, 0)
    for K, expected in (([1e308, 1e308, 0, 0], 0.0), ([1e308, -1e308, 0, 0], 0.0),
                        ([1e-3, 0, 0, 0], -1e-2)):  # fmt: skip
        ctrl = hppo.deploy.load(_write(folder, _set(spec, "balancer.K", K)))
        assert ctrl.step(y) == pytest.approx(expected, rel=1e-6)
    with pytest.raises(DeployError, match="on_bad_measurement"):
        hppo.deploy.load(folder, on_bad_measurement="ignore")  # type: ignore[arg-type]
