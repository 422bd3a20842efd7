"""Model folders written whole or not at all (best/, checkpoints), the checkpoint resume=
takes, and train_summary.json as strict JSON."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import pytest
from stable_baselines3.common.vec_env import VecMonitor

import hppo.rl.model_io as model_io
from hppo.commands.train import run_train
from hppo.config.resume import resume_source
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.plants import make_plant
from hppo.rl.model_io import save_model_aside
from hppo.rl.ppo import PPOSettings, build_ppo
from hppo.rl.training_state import TRAINING_STATE_FILE


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in folder.iterdir()}


def test_a_model_folder_is_replaced_whole_or_not_at_all(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    env = VecMonitor(BatchedVecEnv(2, plant=make_plant("cartpole", "gymnasium"),
                                   task=TaskSpec(name="balance", action="discrete")))  # fmt: skip
    model = build_ppo(env, PPOSettings.from_preset("paper", rollout_batch=64, batch_size=32),
                      seed=0)  # fmt: skip
    meta = {"ppo": {}, "gamma": 0.99, "seed": 0}
    best = save_model_aside(tmp_path / "best", model, {**meta, "round": 1})
    before = _files(best)
    written = model_io.save_model

    def killed(folder: Path, *args: Any, **kw: Any) -> Path:
        written(folder, *args, **kw)
        (Path(folder) / "policy.pt").write_bytes(b"half a file")
        raise KeyboardInterrupt  # killed before the folder is renamed into place

    monkeypatch.setattr(model_io, "save_model", killed)
    for _ in range(2):
        with pytest.raises(KeyboardInterrupt):
            save_model_aside(best, model, {**meta, "round": 2})
        assert _files(best) == before  # the earlier model, whole
    monkeypatch.undo()
    save_model_aside(best, model, {**meta, "round": 3})  # the killed attempt's files removed
    assert json.loads((best / "model_meta.json").read_text())["round"] == 3
    assert [p.name for p in tmp_path.iterdir()] == ["best"]


def _set_steps(folder: Path, steps: int) -> None:
    meta = json.loads((folder / "model_meta.json").read_text())
    (folder / "model_meta.json").write_text(json.dumps({**meta, "num_timesteps": steps}))


def test_resume_takes_the_newest_consistent_checkpoint(
    trained_run: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    run = tmp_path / "run"
    shutil.copytree(trained_run[0], run)
    cks = run / "checkpoints"
    assert all((p / TRAINING_STATE_FILE).is_file() for p in [run, *cks.iterdir()])
    # an earlier hppo's checkpoint taken mid-rollout (no training state), with more steps,
    # and the run's own model, with more still
    newer = cks / "step_0000001200"
    shutil.copytree(cks / "step_0000001024", newer)
    (newer / TRAINING_STATE_FILE).unlink()
    _set_steps(newer, 1200)
    (run / TRAINING_STATE_FILE).unlink()
    _set_steps(run, 1300)
    assert resume_source(run) == cks / "step_0000001024"
    for p in cks.iterdir():  # none consistent (an earlier hppo's run): the most steps
        (p / TRAINING_STATE_FILE).unlink(missing_ok=True)
    assert resume_source(run) == run


def test_the_summary_is_strict_json_and_names_only_a_best_model_that_is_there(
    trained_run: tuple[Path, dict[str, Any]], make_cfg: Any, tmp_path: Path
) -> None:
    run, _ = trained_run
    new = tmp_path / "again"
    # the budget already trained: no step, so no rate (NaN in the result)
    res = run_train(make_cfg(resume=str(run), eval_episodes=0), new)
    assert res["num_timesteps"] == 1024 and res["steps_per_second"] != res["steps_per_second"]

    def bare(name: str) -> None:
        raise AssertionError(f"bare {name} in train_summary.json")

    summary = json.loads((new / "train_summary.json").read_text(), parse_constant=bare)
    assert summary["steps_per_second"] is None
    assert summary["best"] is None and res["best"] is None and not (new / "best").exists()


def test_a_restored_training_state_replays_the_same_steps(make_cfg: Any) -> None:
    """The hybrid under every disturbance, through a Kalman filter: after restore, the
    env, the normaliser and the generators give again what they gave after capture."""
    import numpy as np
    import torch

    from hppo.commands.train_envs import EnvFactory
    from hppo.config.builders import build_plant, build_ppo_settings, build_task
    from hppo.rl.normalize import FastVecNormalize
    from hppo.rl.training_state import capture, restore

    robust = {"name": "combined", "preset_parts": True, "random_init": {},
              "param_mismatch": {}, "sensor_noise": {}}  # fmt: skip
    cfg = make_cfg(plant={"name": "acrobot", "preset": "realaigym"},
                   task={"name": "swingup_balance", "action": "continuous", "duration": 0.4,
                         "hold_window": 0.2},
                   controller={"name": "hybrid"}, disturbance=robust, estimator={"name": "kalman"},
                   ppo={"preset": "tuned", "rollout_batch": 64, "batch_size": 32})  # fmt: skip
    factory = EnvFactory(cfg, build_plant(cfg.plant), build_task(cfg.task))
    env = FastVecNormalize(VecMonitor(factory(4)), gamma=0.99)
    model = build_ppo(env, build_ppo_settings(cfg), seed=3)
    model._last_obs = env.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(60, 4, 1)).astype(np.float32)

    def run() -> list[Any]:
        out = [torch.rand(3), np.random.random(3)]  # noqa: NPY002 - the global one
        for a in actions:  # long enough for episodes to end and start again
            obs, reward, done, _ = env.step(a)
            out += [obs, reward, done]
        ends = (env.obs_rms.mean, env.returns, env.venv.episode_returns)
        return [*out, *(np.array(x, copy=True) for x in ends)]  # restore writes into them

    state = capture(model)
    first = run()
    restore(model, state)
    assert model._last_obs is not None
    again = run()
    differ = [i for i, (a, b) in enumerate(zip(first, again)) if not np.array_equal(a, b)]
    assert not differ, (differ, len(first))
    assert any(first[2 + 3 * k + 2].any() for k in range(len(actions)))  # episodes ended
