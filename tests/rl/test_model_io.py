"""Model folders: hppo's format, read without unpickling anything; pickles only on trust.

Real files throughout: models trained here, saved by :func:`hppo.rl.model_io.save_model`
(or the way hppo saved them before, for the legacy folders), damaged or crafted on disk,
and loaded through the real readers and the real ``hppo evaluate``.  A crafted payload
creates a marker file when it is unpickled, so "nothing ran" is checked on disk.
"""

from __future__ import annotations

import base64
import json
import os
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import cloudpickle
import numpy as np
import pytest
import torch
from omegaconf import OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from hppo.cli.main import main
from hppo.commands.train import run_train
from hppo.config.builders import ConfigError, load_controller
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.plants import make_plant
from hppo.rl.model_io import NoOptimizer, load_for_training, save_model
from hppo.rl.policy import PPOController
from hppo.rl.ppo import PPOSettings, build_ppo

SETTINGS = PPOSettings.from_preset("paper", rollout_batch=256, batch_size=64, n_epochs=2)
ACTIONS = ("discrete", "continuous")


class Payload:
    """Unpickling this creates the folder ``marker``: what a malicious pickle could do,
    harmlessly (``os.mkdir`` stands for any function)."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple[Any, ...]:
        return (os.mkdir, (str(self.marker),))


def _spec(action: str) -> TaskSpec:
    return TaskSpec(name="balance", action=action)


def _env(action: str, n: int = 4) -> VecMonitor:
    return VecMonitor(BatchedVecEnv(n, plant=make_plant("cartpole", "gymnasium"),
                                    task=_spec(action)))  # fmt: skip


def _meta(action: str) -> dict[str, Any]:
    """What ``hppo train`` records about the training, as far as loading reads it."""
    return {"plant": "cartpole", "preset": "gymnasium", "task": "balance", "action": action,
            "obs_dim": 5, "ppo": SETTINGS.as_dict(), "gamma": 0.99, "seed": 0}  # fmt: skip


@pytest.fixture(scope="module")
def models() -> dict[str, PPO]:
    """A PPO trained for 512 steps (2 updates) per action space, in VecNormalize."""
    out = {}
    for action in ACTIONS:  # (seed 1: a policy whose actions differ across the test's batch)
        model = build_ppo(VecNormalize(_env(action), gamma=0.99), SETTINGS, seed=1)
        model.learn(512)
        out[action] = model
    return out


def save_legacy(folder: Path, model: PPO, meta: dict[str, Any], payload: Any = None) -> Path:
    """A model folder as hppo wrote it before its own format: SB3's zip and pickled VecNormalize."""
    folder.mkdir(parents=True)
    model.save(folder / "model.zip")
    norm = model.get_vec_normalize_env()
    assert norm is not None
    if payload is not None:  # an extra attribute: VecNormalize pickles its whole __dict__
        norm.hppo_payload = payload  # type: ignore[attr-defined]
    try:
        norm.save(str(folder / "vecnormalize.pkl"))
    finally:
        norm.__dict__.pop("hppo_payload", None)
    meta = {**meta, "num_timesteps": model.num_timesteps}
    (folder / "model_meta.json").write_text(json.dumps(meta))
    return folder


def add_serialized_field(zip_path: Path, key: str, obj: Any) -> None:
    """Add ``key`` to an SB3 zip's ``data`` as SB3's ``data_to_json`` stores what JSON cannot
    hold: ``{":type:": ..., ":serialized:": base64 of cloudpickle}``; ``PPO.load`` unpickles it.
    """
    with zipfile.ZipFile(zip_path) as z:
        entries = {name: z.read(name) for name in z.namelist()}
    data = json.loads(entries["data"])
    data[key] = {":type:": str(type(obj)),
                 ":serialized:": base64.b64encode(cloudpickle.dumps(obj)).decode()}  # fmt: skip
    entries["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(zip_path, "w") as z:
        for name, blob in entries.items():
            z.writestr(name, blob)


def hppo_evaluate(model: Path, out: Path, capsys: pytest.CaptureFixture[str],
                  *extra: str) -> tuple[int, list[str]]:  # fmt: skip
    """``hppo evaluate`` of a discrete cart-pole balance model; (exit status, stderr lines)."""
    code = main(["evaluate", "plant=cartpole", "plant.preset=gymnasium", "task=balance",
                 "task.action=discrete", "controller=ppo", "estimator=none", f"model={model}",
                 "episodes=2", "plots=false", f"hydra.run.dir={out}", *extra])  # fmt: skip
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    return code, err


def _refused(code: int, err: list[str], *parts: str) -> None:
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("hppo evaluate: error: controller ppo: "), err[0]
    for p in parts:
        assert p in err[0], (p, err[0])


# -------------------------------------------------------------------- the format itself


@pytest.mark.parametrize("action", ACTIONS)
def test_a_saved_model_predicts_exactly_as_the_ppo_that_saved_it(
    action: str, models: dict[str, PPO], tmp_path: Path
) -> None:
    model = models[action]
    folder = save_model(tmp_path / "m", model, _meta(action))
    assert sorted(p.name for p in folder.iterdir()) == ["model_meta.json", "normalization.npz",
                                                        "policy.pt"]  # fmt: skip
    obs = np.random.default_rng(0).normal(size=(256, 5)).astype(np.float32)
    obs[:, 2] *= 0.1  # near upright too, where the actions of a balance policy differ
    norm = model.get_vec_normalize_env()
    assert norm is not None
    expected, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
    plant = make_plant("cartpole", "gymnasium")
    ctrl = load_controller(plant, _spec(action), {"name": "ppo"}, folder)
    assert isinstance(ctrl, PPOController)
    assert np.array_equal(ctrl.normalize(obs), norm.normalize_obs(obs))
    assert np.array_equal(ctrl.predict_native(obs), expected)
    assert np.unique(expected, axis=0).shape[0] > 1  # the batch tells the actions apart
    for k, v in model.policy.state_dict().items():
        assert torch.equal(ctrl.model.state_dict()[k], v), k
    # a policy loaded to predict steps nothing (resume builds its own Adam: the test below)
    assert isinstance(ctrl.model.optimizer, NoOptimizer)
    # a file in the folder names it as well
    again = load_controller(plant, _spec(action), {"name": "ppo"}, folder / "policy.pt")
    assert np.array_equal(again.predict(obs)[0], ctrl.predict(obs)[0])


def test_the_legacy_format_on_trust_predicts_as_the_new_one(
    models: dict[str, PPO], tmp_path: Path
) -> None:
    model, plant = models["continuous"], make_plant("cartpole", "gymnasium")
    new = save_model(tmp_path / "new", model, _meta("continuous"))
    old = save_legacy(tmp_path / "old", model, _meta("continuous"))
    obs = np.random.default_rng(1).normal(size=(128, 5)).astype(np.float32)
    with pytest.raises(ConfigError, match="holds a pickled model"):
        load_controller(plant, _spec("continuous"), {"name": "ppo"}, old)
    trusted = load_controller(plant, _spec("continuous"), {"name": "ppo"}, old,
                              trust_model=True)  # fmt: skip
    assert isinstance(trusted, PPOController) and isinstance(trusted.model, PPO)
    safe = load_controller(plant, _spec("continuous"), {"name": "ppo"}, new)
    assert np.array_equal(trusted.predict_native(obs), safe.predict_native(obs))
    assert np.array_equal(trusted.predict(obs)[0], safe.predict(obs)[0])


def test_resume_restores_steps_updates_optimizer_and_statistics(
    models: dict[str, PPO], tmp_path: Path
) -> None:
    model = models["discrete"]
    folder = save_model(tmp_path / "ck", model, _meta("discrete"))
    again = load_for_training(folder, _env("discrete"))
    assert again.num_timesteps == model.num_timesteps == 512
    assert again._n_updates == model._n_updates == 2 * 2  # rollouts x epochs
    for k, v in model.policy.state_dict().items():
        assert torch.equal(again.policy.state_dict()[k], v), k
    saved, loaded = model.policy.optimizer.state_dict(), again.policy.optimizer.state_dict()
    assert loaded["param_groups"] == saved["param_groups"]
    for i, state in saved["state"].items():  # Adam's step count and moments, every parameter
        for k in ("step", "exp_avg", "exp_avg_sq"):
            assert torch.equal(loaded["state"][i][k], state[k]), (i, k)
    norm, old = again.get_vec_normalize_env(), model.get_vec_normalize_env()
    assert norm is not None and old is not None and norm is not old
    assert np.array_equal(norm.obs_rms.mean, old.obs_rms.mean)
    assert np.array_equal(norm.obs_rms.var, old.obs_rms.var)
    assert norm.obs_rms.count == old.obs_rms.count and norm.training
    # training carries on from there: the step count and Adam's
    again.learn(256, reset_num_timesteps=False)
    assert again.num_timesteps == 768 and again._n_updates == 2 * 2 + 2
    first = next(iter(again.policy.parameters()))
    assert float(again.policy.optimizer.state[first]["step"]) == 3 * 2 * (256 // 64)


# ------------------------------------------------------------------------- pickles


def test_a_payload_in_vecnormalize_pkl_runs_only_on_trust(
    models: dict[str, PPO], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "ran"
    old = save_legacy(tmp_path / "old", models["discrete"], _meta("discrete"), Payload(marker))
    code, err = hppo_evaluate(old / "vecnormalize.pkl", tmp_path / "out1", capsys)
    _refused(code, err, f"{old} holds a pickled model (Stable-Baselines3 model.zip / "
             "vecnormalize.pkl), which runs code stored in it when loaded; load it only if you "
             "trust its source, with trust_model=true")  # fmt: skip
    assert not marker.exists()
    code, err = hppo_evaluate(old, tmp_path / "out2", capsys, "trust_model=true")
    assert code == 0, err
    assert marker.exists()  # what trust_model=true means: the pickle's code ran
    assert (tmp_path / "out2" / "episodes.csv").is_file()


def test_a_payload_in_model_zip_runs_only_on_trust(
    models: dict[str, PPO], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "ran"
    old = save_legacy(tmp_path / "old", models["discrete"], _meta("discrete"))
    (old / "vecnormalize.pkl").unlink()  # a bare SB3 zip
    add_serialized_field(old / "model.zip", "hppo_payload", Payload(marker))
    code, err = hppo_evaluate(old / "model.zip", tmp_path / "out1", capsys)
    _refused(code, err, "holds a pickled model", "trust_model=true")
    assert not marker.exists()
    code, err = hppo_evaluate(old, tmp_path / "out2", capsys, "trust_model=true")
    assert code == 0, err
    assert marker.exists()


def test_a_payload_in_policy_pt_is_refused(
    models: dict[str, PPO], tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    marker = tmp_path / "ran"
    folder = save_model(tmp_path / "m", models["discrete"], _meta("discrete"))
    payload = torch.load(folder / "policy.pt", weights_only=True)
    torch.save({**payload, "extra": Payload(marker)}, folder / "policy.pt")
    for trust in ("false", "true"):  # trust_model is about the legacy pickles, not this file
        code, err = hppo_evaluate(folder, tmp_path / f"out-{trust}", capsys,
                                  f"trust_model={trust}")  # fmt: skip
        _refused(code, err, f"{folder / 'policy.pt'} holds more than tensors and numbers",
                 "unsupported GLOBAL", "hppo never unpickles")  # fmt: skip
    assert not marker.exists()


@pytest.mark.slow
def test_the_real_command_refuses_a_pickle_and_loads_it_on_trust(
    models: dict[str, PPO], tmp_path: Path
) -> None:
    """``hppo evaluate`` as a user runs it (a subprocess), on a crafted legacy folder."""
    marker = tmp_path / "ran"
    old = save_legacy(tmp_path / "old", models["discrete"], _meta("discrete"), Payload(marker))
    cmd = [sys.executable, "-m", "hppo.cli.main", "evaluate", "plant=cartpole",
           "plant.preset=gymnasium", "task=balance", "task.action=discrete", "controller=ppo",
           f"model={old}", "episodes=2", "plots=false"]  # fmt: skip
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    run = [*cmd, f"hydra.run.dir={tmp_path / 'out1'}"]
    r = subprocess.run(run, capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "holds a pickled model" in lines[0] and "trust_model=true" in lines[0]
    assert not marker.exists()
    run = [*cmd, "trust_model=true", f"hydra.run.dir={tmp_path / 'out2'}"]
    r = subprocess.run(run, capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert marker.exists()


# ------------------------------------------------------------- damaged or inconsistent


def _edit_meta(folder: Path, **change: Any) -> None:
    meta = json.loads((folder / "model_meta.json").read_text())
    for path, value in change.items():
        node = meta
        *parents, key = path.split("__")
        for p in parents:
            node = node[p]
        node[key] = value
    (folder / "model_meta.json").write_text(json.dumps(meta))


def _objects(marker: Path) -> np.ndarray:
    a = np.empty(5, dtype=object)
    a[:] = [Payload(marker)] * 5
    return a


def _zip_of_junk(f: Path) -> None:
    with zipfile.ZipFile(f, "w") as z:
        z.writestr("junk.txt", "not a torch archive")


def _truncate(f: Path) -> None:
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])


#: (name, how to damage a good folder, what the one line says)
DAMAGE: list[tuple[str, Any, tuple[str, ...]]] = [
    ("truncated policy.pt", lambda d: _truncate(d / "policy.pt"),
     ("policy.pt is not a torch.save archive", "copy it again")),
    ("a zip but not torch's", lambda d: _zip_of_junk(d / "policy.pt"),
     ("policy.pt cannot be read (file in archive is not in a subdirectory: junk.txt)",
      "copy it again")),
    ("random policy.pt", lambda d: (d / "policy.pt").write_bytes(os.urandom(2000)),
     ("policy.pt is not a torch.save archive", "copy it again")),
    ("object array in the npz",  # a pickled object array, whose unpickling would run code
     lambda d: np.savez(d / "normalization.npz", obs_mean=_objects(d.parent / "ran"), obs_var=1,
                        obs_count=1, ret_mean=0, ret_var=1, ret_count=1),
     ("normalization.npz cannot be read safely (Object arrays cannot be loaded",)),
    ("truncated npz", lambda d: _truncate(d / "normalization.npz"),
     ("normalization.npz cannot be read safely (File is not a zip file",)),
    ("npz without a key", lambda d: np.savez(d / "normalization.npz", obs_mean=np.zeros(5)),
     ("normalization.npz cannot be read safely",)),
    ("npz of the wrong shape", lambda d: np.savez(
        d / "normalization.npz", obs_mean=np.zeros(4), obs_var=np.ones(4), obs_count=1.0,
        ret_mean=0.0, ret_var=1.0, ret_count=1.0),
     ("obs_mean is float64 (4,), expected float (5,)",)),
    ("no npz", lambda d: (d / "normalization.npz").unlink(),
     ("normalization.npz is missing", "copy the whole model folder")),
    ("unknown activation", lambda d: _edit_meta(d, policy__activation="gelu"),
     ("cannot rebuild the policy (unknown activation 'gelu' (known: relu, tanh))",)),
    ("unknown policy class", lambda d: _edit_meta(d, policy__class="os.system"),
     ("unknown policy class 'os.system'",)),
    ("other layers", lambda d: _edit_meta(d, policy__net_arch={"pi": [32, 32], "vf": [64, 64]}),
     ("policy.pt does not fit the policy model_meta.json describes", "size mismatch",
      "come from different models")),
    ("other observation space", lambda d: _edit_meta(
        d, policy__observation_space={"type": "Box", "shape": [4], "dtype": "float32",
                                      "low": [-1.0] * 4, "high": [1.0] * 4}),
     ("does not fit the policy model_meta.json describes",)),
    ("other action space", lambda d: _edit_meta(
        d, policy__action_space={"type": "Discrete", "n": 3, "start": 0}),
     ("does not fit the policy model_meta.json describes",)),
    ("a newer format", lambda d: _edit_meta(d, format_version=2),
     ("is format 'hppo-model' version 2; this hppo reads 'hppo-model' version 1",)),
    ("broken meta", lambda d: (d / "model_meta.json").write_text("{not json"),
     ("model_meta.json is not JSON",)),
    ("no meta", lambda d: (d / "model_meta.json").unlink(),
     ("model_meta.json is missing", "copy the whole model folder")),
]  # fmt: skip


@pytest.mark.parametrize(("damage", "says"), [(f, s) for _, f, s in DAMAGE],
                         ids=[n for n, _, _ in DAMAGE])  # fmt: skip
def test_a_damaged_folder_is_one_line(
    damage: Any, says: tuple[str, ...], models: dict[str, PPO], tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    folder = save_model(tmp_path / "m", models["discrete"], _meta("discrete"))
    damage(folder)
    code, err = hppo_evaluate(folder, tmp_path / "out", capsys)
    _refused(code, err, str(folder), *says)
    assert not (tmp_path / "ran").exists()


def test_what_is_not_a_model_is_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.zip").write_bytes(os.urandom(500))
    code, err = hppo_evaluate(tmp_path / "junk" / "x.zip", tmp_path / "out1", capsys)
    _refused(code, err, f"no trained model at '{tmp_path / 'junk' / 'x.zip'}'",
             "give a folder written by `hppo train`")  # fmt: skip
    code, err = hppo_evaluate(tmp_path / "nowhere", tmp_path / "out2", capsys)
    _refused(code, err, "no trained model at")
    (tmp_path / "old").mkdir()  # random bytes where SB3's zip would be
    (tmp_path / "old" / "model.zip").write_bytes(os.urandom(500))
    code, err = hppo_evaluate(tmp_path / "old", tmp_path / "out3", capsys)
    _refused(code, err, "holds a pickled model")
    code, err = hppo_evaluate(tmp_path / "old", tmp_path / "out4", capsys, "trust_model=true")
    _refused(code, err, "its legacy model cannot be loaded", "wasn't a zip-file")


# --------------------------------------------------------------------------- resume


def test_resume_of_a_legacy_run_only_on_trust(
    models: dict[str, PPO], make_cfg: Any, tmp_path: Path
) -> None:
    trained = make_cfg(ppo=SETTINGS.as_dict(), total_steps=512)  # what the model trained with
    meta = {**_meta("discrete"), "config": OmegaConf.to_container(trained)}  # resume reads it
    old = save_legacy(tmp_path / "old", models["discrete"], meta)
    kw = {"total_steps": 768, "eval_episodes": 0, "checkpoint_every": 0, "resume": str(old)}
    with pytest.raises(ConfigError, match=r"resume=.*holds a pickled model.*trust_model=true"):
        run_train(make_cfg(**kw), tmp_path / "r1")
    res = run_train(make_cfg(**kw, trust_model=True), tmp_path / "r2")
    assert res["num_timesteps"] == 768  # 512 + one rollout of 256
    assert (tmp_path / "r2" / "policy.pt").is_file()  # and saved in hppo's format


def test_resume_of_a_damaged_checkpoint_is_a_config_error(
    trained_run: tuple[Path, dict[str, Any]], make_cfg: Any, tmp_path: Path
) -> None:
    run, _ = trained_run
    copy = tmp_path / "run"
    ck = copy / "checkpoints" / "step_0000001024"
    ck.mkdir(parents=True)
    for f in (run / "checkpoints" / ck.name).iterdir():
        (ck / f.name).write_bytes(f.read_bytes())
    _edit_meta(ck, policy__activation="gelu")
    with pytest.raises(ConfigError, match=r"resume=.*step_0000001024.*unknown activation 'gelu'"):
        run_train(make_cfg(resume=str(copy), total_steps=1536), tmp_path / "r")
