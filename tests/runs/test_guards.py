"""The run-time guards: sizes a machine cannot hold, steps a plant cannot take, diverged
episodes; through the ``hppo`` command as a user runs it (in-process ``main``)."""

from __future__ import annotations

import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pytest
from hydra import compose, initialize_config_module

from hppo.commands import evaluate as ev
from hppo.config import builders
from hppo.config.base import ConfigError
from hppo.config.commands import register_configs
from hppo.envs.rollout import Trajectory
from hppo.evaluation.simulate import derived, recorded_values
from hppo.plants import make_plant
from hppo.runs import resources

register_configs()
BIG = "1000000000000"


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["evaluate", f"episodes={BIG}"],
         f"episodes={BIG} of 2001 samples (20 s at plant.dt=0.01 s) would need about "),
        (["evaluate", "episodes=100000000000000000000000"], "episodes must be a whole number"),
        (["evaluate", "episodes=0"], "episodes must be a whole number from 1 to"),
        (["evaluate", "task.duration=1e5", "plant.dt=0.001"],
         "episodes=20 of 1e+08 samples (100000 s at plant.dt=0.001 s) would need"),
        (["evaluate", "task.duration=1e6"], "task duration must be at most 100000 s"),
        (["evaluate", "plant.dt=1e-9"], "a shorter task.duration or a longer plant.dt"),
        (["evaluate", "task.duration=inf"], "task duration must be > 0 s and finite, got inf"),
        (["evaluate", "experiment.trajectories=-1"], "experiment.trajectories must be a whole"),
        (["evaluate", "plant.dt=1e9"], "plant dt must be at most 1 s (a control period)"),
        (["evaluate", "plant=acrobot", "plant.dt=0.3"], "use plant.dt <= 0.216 s"),
        (["train", f"experiment.n_envs={BIG}"], f"experiment.n_envs={BIG} would need about"),
        (["train", "experiment.n_envs=-2"], "experiment.n_envs must be a whole number from 1"),
        (["train", f"eval_episodes={BIG}"], f"eval_episodes={BIG} (x 4 scenarios) would need"),
        (["train", f"ppo.rollout_batch={BIG}"], "use a smaller ppo.rollout_batch"),
        (["train", "plant.dt=1e9"], "plant dt must be at most 1 s (a control period)"),
        (["train", "task.duration=1e30"], "task duration must be at most 100000 s"),
        (["train", "action_repeat=100000000000000000000000"], "action_repeat must be a whole"),
        (["linearize", f"region_samples={BIG}"], "or region_samples=0 to skip the check"),
        (["linearize", "region_samples=-1"], "region_samples must be a whole number from 0"),
        (["linearize", "plant.dt=1e9"], "plant dt must be at most 1 s"),
        (["compare", f"seeds={BIG}"], f"seeds={BIG} would need about"),
        (["compare", "plant=cartpole", f"episodes={BIG}"], "per episode of the 30 cells"),
        (["compare", "plant=cartpole", f"compare.cartpole.main.n_envs={BIG}"],
         f"compare.cartpole.main.n_envs={BIG} would need"),
    ],
)  # fmt: skip
def test_what_cannot_run_is_refused_in_one_line_before_anything_runs(
    args: list[str], pattern: str, tmp_path: Path, hppo_main: Any
) -> None:
    code, err = hppo_main(args, tmp_path)
    assert code == 2
    assert len(err) == 1, err
    assert err[0].startswith(f"hppo {args[0]}: error: ") and pattern in err[0], err[0]
    assert "Traceback" not in err[0]
    if "would need about" in err[0]:
        assert "of memory (" in err[0] and "available: use " in err[0]
    written = [p.name for p in tmp_path.rglob("*") if p.is_file() and ".hydra" not in p.parts]
    assert set(written) <= {"command.txt", "run_info.json", f"{args[0]}.log"}, written  # no run


def test_the_evaluation_estimate_is_within_3x_of_the_memory_it_takes(
    tmp_path: Path, hppo_main: Any
) -> None:
    """tracemalloc's peak of a real ``hppo evaluate`` (numpy and pandas report to it)."""
    args = ["evaluate", "plant=cartpole", "controller=energy", "task.duration=10",
            "task.hold_window=5", "plots=false"]  # fmt: skip
    run = tmp_path / "run"
    # imports and compiled code loaded
    assert hppo_main([*args, "episodes=2", f"hydra.run.dir={run}0"], tmp_path)[0] == 0
    episodes = 600
    tracemalloc.start()
    try:
        code, _ = hppo_main([*args, f"episodes={episodes}", f"hydra.run.dir={run}"], tmp_path)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert code == 0
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose("evaluate", overrides=[*args[1:], f"episodes={episodes}"])
    plant, spec = builders.build_plant(cfg.plant), builders.build_task(cfg.task)
    estimate = resources.require_memory(resources.evaluation_needs(plant, spec, episodes, 3))
    assert estimate > 50e6  # a size where the episodes dominate
    print(f"evaluate, {episodes} episodes: peak {peak:.3g} B, estimate {estimate:.3g} B")
    assert 1 / 3 <= peak / estimate <= 3, (peak, estimate)


def test_the_record_holds_the_values_counted(capsys: pytest.CaptureFixture[str]) -> None:
    for name in ("cartpole", "acrobot"):
        plant = make_plant(name)
        traj = Trajectory.empty(7, 10)  # 11 samples
        err, vert, cart_x = derived(plant, traj)
        kept = traj.x[:2].copy()
        arrays = [traj.x, traj.u, traj.mode, err, vert, kept]
        held = sum(a.nbytes for a in arrays)  # the cart's position is a view of the states
        assert cart_x is None or np.shares_memory(cart_x, traj.x)
        per_episode, per_kept = recorded_values(plant)
        assert held == 8 * 11 * (7 * per_episode + 2 * per_kept)


def test_require_memory_adds_the_needs_and_names_the_largest() -> None:
    Need = resources.Need
    needs = [Need("episodes=10", 10, 100.0, "episode", "use fewer episodes"),
             Need("seeds=2", 2, 30.0, "seed", "use fewer seeds")]  # fmt: skip
    assert resources.require_memory(needs, available=1060) == 1060
    with pytest.raises(ConfigError) as e:
        resources.require_memory(needs, available=1059)
    assert str(e.value) == ("episodes=10 would need about 1.0 KiB of memory (100 B per episode); "
                            "this machine has 1.0 KiB available: use fewer episodes")  # fmt: skip
    available = resources.available_memory()
    assert available is not None and 0 < available < 2**60


def test_diverged_episodes_end_with_the_reason_counted_and_warned(
    tmp_path: Path, capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    """A push of 1e9 N m at 5 s: every episode diverges there; nothing after it is kept."""
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose("evaluate", overrides=[
            "plant=acrobot", "disturbance=impulse", "disturbance.magnitude=1e9", "episodes=4",
            "experiment.trajectories=4", "plots=false"])  # fmt: skip
    out = ev.run_evaluate(cfg, tmp_path / "run", command="hppo evaluate ...")
    err = [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]
    assert err == ["hppo evaluate: warning: 4 of 4 episodes diverged (state not finite or beyond "
                   "1e+06); their metrics stop there: check the plant model, plant.dt and the "
                   "disturbance"]  # fmt: skip
    assert out["diverged"] == 4 and out["end_reasons"] == {"diverged": 4}
    df = pd.read_csv(tmp_path / "run" / "episodes.csv")
    assert set(df["end_reason"]) == {"diverged"}
    assert np.all((df["steps"] > 500) & (df["steps"] < 520))  # the push starts at 5 s
    numeric = df.select_dtypes("number").to_numpy(dtype=float)
    assert np.all(np.isfinite(numeric) | np.isnan(numeric)) and np.nanmax(np.abs(numeric)) < 1e6
    traj = pd.read_csv(tmp_path / "run" / "trajectories.csv")
    states = traj[["theta1", "theta2", "theta1_dot", "theta2_dot"]].to_numpy()
    assert np.all(np.isfinite(states)) and np.abs(states).max() <= 1e6
    assert len(traj) == int(df["steps"].sum()) + 4  # samples 0..L, none after the divergence
    assert "**warning**: 4 of 4 episodes diverged" in (tmp_path / "run" / "summary.md").read_text()


def test_held_episodes_warn_of_nothing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose("evaluate", overrides=["controller=lqr", "task=balance", "task.duration=1",
                                             "episodes=3", "plots=false"])  # fmt: skip
    out = ev.run_evaluate(cfg, tmp_path / "run", command="x")
    assert out["diverged"] == 0 and "warning" not in capsys.readouterr().err


def test_compare_names_the_cells_whose_episodes_diverged(
    capsys: pytest.CaptureFixture[str],
) -> None:  # fmt: skip
    from hppo.commands.compare.run import _warn_diverged

    table = pd.DataFrame({
        "plant": ["cartpole"] * 3 + ["acrobot"], "controller": ["lqr", "lqr", "smc", "hybrid"],
        "scenario": ["none", "impulse", "impulse", "impulse"],
        "end_reason": ["time_limit", "diverged", "diverged", "angle_limit"],
    })  # fmt: skip
    _warn_diverged(table)
    assert capsys.readouterr().err == (
        "hppo compare: warning: 2 of 4 episodes diverged (state not finite or beyond 1e+06); "
        "their metrics stop there: check the plant model, plant.dt and the disturbance "
        "(in cartpole/lqr/impulse, cartpole/smc/impulse)\n"
    )
    _warn_diverged(table[table["end_reason"] != "diverged"])
    assert capsys.readouterr().err == ""


@pytest.mark.parametrize(
    ("command", "task", "output", "pattern"),
    [
        ("linearize", "hppo.commands.linearize:run_linearize", "linearize.yaml",
         "linearize never overwrites, use a new folder"),
        ("evaluate", "hppo.commands.evaluate:run_evaluate", "summary.md",
         "evaluate never overwrites, use a new folder"),
        ("robustness", "hppo.commands.robustness:run_robustness", "scores.csv",
         "robustness never overwrites, use a new folder"),
        ("export", "hppo.commands.export:run_export", "controller.json",
         "export never overwrites, use a new folder"),
        ("train", "hppo.commands.train:run_train", "learning_curve.csv",
         "already holds a training run (learning_curve.csv); train never writes into one"),
    ],
)  # fmt: skip
def test_no_task_overwrites_a_result(
    command: str, task: str, output: str, pattern: str, tmp_path: Path
) -> None:
    """Called from Python (no CLI check of the folder first), every command's task refuses
    a folder holding one of its outputs before it writes anything (hppo.runs.folders)."""
    import importlib

    module, name = task.split(":")
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose(command)
    run = tmp_path / "run"
    run.mkdir()
    (run / output).write_text("an earlier result\n")
    with pytest.raises(FileExistsError) as e:
        getattr(importlib.import_module(module), name)(cfg, run)
    assert pattern in str(e.value) and "\n" not in str(e.value)
    assert [p.name for p in run.iterdir()] == [output]
    assert (run / output).read_text() == "an earlier result\n"
