"""Fill numba's on-disk cache of hppo's compiled loops, so a first command does not compile.

``python -m hppo.warmup`` (the last step of ``scripts/setup.sh``) runs the toolkit's
public paths at a tiny size, in this process: ``run_train`` of the acrobot hybrid with
``hppo train``'s defaults (robust disturbance, Kalman filter) and of PPO alone,
the cart-pole's, the Gym convergence setting (discrete actions) and the compiled PPO
update; ``run_evaluate`` of every classical controller on both plants (with and
without the estimator), under every disturbance, and of the trained policies;
``run_linearize``'s hand-over check; ``run_robustness``'s categories; the Python path (a
user's own controller's, period by period) and the plant's ``step``; and a few steps of
the Gymnasium env and of ``BatchedVecEnv`` from Python.  Numba
compiles one specialisation per argument types, and these calls pass the types the
real commands pass because they are the real commands' code, so every loop a command
runs is in the cache afterwards (:mod:`hppo._numba_cache`: a folder named after the
compiled sources).  Nothing is written into the checkout but that cache: each run's
output goes to a temporary folder, and what the commands print is dropped.  The
package's cache folders of other sources (an earlier version's) are removed first.

A warm cache makes the whole pass cheap (the compiled loops load from disk), and a
stamp in the cache's folder (the compiled sources' stat, this module's source, the
interpreter and the CPU) makes a repeated warm-up skip it entirely: ``--force`` runs it
anyway.  Prints one line: what it did and how long it took.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import os
import shutil
import sys
import tempfile
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

STAMP = "warmed.json"

#: the tiny budgets every training run here gets (one rollout, one update, one evaluation)
TRAIN_TINY = ["total_steps=64", "eval_every=0", "eval_episodes=1", "checkpoint_every=0",
              "progress=false", "experiment.n_envs=2", "ppo.rollout_batch=64",
              "ppo.batch_size=32", "ppo.n_epochs=1"]  # fmt: skip
#: the tiny evaluation
EVAL_TINY = ["episodes=2", "experiment.trajectories=1", "task.duration=0.5", "task.hold_window=0.2",
             "plots=false"]  # fmt: skip
#: the robustness protocol's, tiny (its pulses need more than 7 s)
ROBUSTNESS_TINY = ["protocol.levels=2", "protocol.repeats=1", "protocol.perturbation_runs=2",
                   "protocol.duration=8", "progress=false", "plots=false"]  # fmt: skip
#: the trained controllers (the other options of the controller group are classical)
LEARNED = ("ppo", "hybrid")


def options(group: str) -> list[str]:
    """The options of a config group (``conf/<group>/*.yaml``).

    Read from the files, so the warm-up covers an option added later.
    """
    from importlib.resources import files

    folder = files("hppo.conf") / group
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def _stamp() -> dict[str, Any]:
    """What a warm cache depends on beyond its folder's name.

    The sources' content and numba's version: numba checks each cached loop against its
    source file's time and size, the interpreter and the CPU; and what this module runs.
    """
    import llvmlite.binding as llvm

    from hppo import _numba_cache

    stat = {s: [(_numba_cache.ROOT / s).stat().st_mtime_ns, (_numba_cache.ROOT / s).stat().st_size]
            for s in _numba_cache.SOURCES}  # fmt: skip
    return {
        "sources": stat,
        "warmup": hashlib.sha256(Path(__file__).read_bytes()).hexdigest()[:16],
        "python": sys.version,
        "cpu": llvm.get_host_cpu_name(),
    }


@contextlib.contextmanager
def _quiet() -> Iterator[None]:
    """The commands' output (tables, progress, warnings) is not the warm-up's."""
    import warnings

    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            yield


def _compose(cmd: str, overrides: list[str]) -> Any:
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose(cmd, overrides=overrides)
    GlobalHydra.instance().clear()
    return cfg


@dataclass(frozen=True)
class Run:
    """One warm-up run: a command's task on its composed config."""

    name: str
    #: train | evaluate | linearize | robustness (the commands' tasks, ``overrides`` theirs);
    #: env (a Gymnasium id) | vec (``BatchedVecEnv``: plant, task, action, action_repeat) |
    #: python (the Python path: a plant)
    command: str
    overrides: tuple[str, ...]
    keep: str | None = None  #: train: the model's name, for a later run's ``model``
    model: str | None = None  #: evaluate, robustness: the model trained as this name


def plan() -> list[Run]:
    """Every warm-up run, in order (a model is trained before it is evaluated)."""
    out: list[Run] = []

    def add(name: str, command: str, *overrides: str, **kw: str) -> None:
        tiny = {"train": TRAIN_TINY, "evaluate": EVAL_TINY, "robustness": ROBUSTNESS_TINY}
        out.append(Run(name, command, (*tiny.get(command, ()), *overrides), **kw))

    gym = ("plant.preset=gymnasium", "task=balance", "task.action=discrete", "disturbance=none",
           "estimator=none", "ppo=balance")  # fmt: skip
    # training: hppo train's defaults (acrobot hybrid, robust disturbance, Kalman filter),
    # PPO alone, the cart-pole's; compare's convergence row (Gym's discrete balance); the
    # compiled PPO update
    from hppo.plants import PRESETS

    for plant in options("plant"):
        has_gym = "gymnasium" in PRESETS.get(plant, {})  # the pendubot has no Gym preset
        for ctrl in LEARNED:
            add(f"train {plant} {ctrl}", "train", f"plant={plant}", f"controller={ctrl}",
                keep=f"{plant}/{ctrl}")  # fmt: skip
            if has_gym:
                add(f"train {plant} {ctrl} discrete", "train", f"plant={plant}",
                    f"controller={ctrl}", *gym)  # fmt: skip
        add(f"train {plant} ppo compiled", "train", f"plant={plant}", "controller=ppo",
            "ppo.update=compiled")  # fmt: skip
        if has_gym:
            add(f"train {plant} ppo discrete compiled", "train", f"plant={plant}",
                "controller=ppo", *gym, "ppo.update=compiled")  # fmt: skip
    # evaluation: each classical controller on each task, with and without the estimator;
    # every disturbance; the policies trained above
    import hppo.config.controllers  # noqa: F401  (the registry's built-in lines)
    from hppo.config.registry import option_entry

    classical = [c for c in options("controller") if c not in LEARNED]
    #: the tasks each can be asked to do (a balancer alone refuses to start hanging)
    tasks = {c: [t for t in options("task") if t == "balance" or option_entry(c).swings_up]
             for c in classical}  # fmt: skip
    for plant in options("plant"):
        for ctrl in classical:
            for task in tasks[ctrl]:
                for est in options("estimator"):
                    add(f"evaluate {plant} {ctrl} {task} estimator={est}", "evaluate",
                        f"plant={plant}", f"controller={ctrl}", f"task={task}",
                        f"estimator={est}")  # fmt: skip
        for dist in options("disturbance"):
            add(f"evaluate {plant} energy {dist}", "evaluate", f"plant={plant}",
                f"disturbance={dist}")  # fmt: skip
        for ctrl in LEARNED:
            for est in options("estimator"):
                # each with and without the estimator it trained with (as compare's noise sweep)
                add(f"evaluate {plant} {ctrl} estimator={est}", "evaluate", f"plant={plant}",
                    f"controller={ctrl}", f"estimator={est}", "controller.allow_mismatch=true",
                    model=f"{plant}/{ctrl}")  # fmt: skip
        # the linear analysis' hand-over check
        add(f"linearize {plant}", "linearize", f"plant={plant}", "region_samples=4")
    # the robustness protocol (the acrobot's): every category, the classical controllers and
    # the hybrid
    for ctrl in (c for c in classical if option_entry(c).swings_up):
        add(f"robustness {ctrl}", "robustness", f"controller={ctrl}")
    add(
        "robustness hybrid",
        "robustness",
        "controller=hybrid",
        "controller.allow_mismatch=true",
        model="acrobot/hybrid",
    )  # the model of the paper preset: any will do to compile
    # the Python path (a user's own controller, disturbance or estimator; the reference the
    # compiled period is tested against): the energy bench period by period, every hook
    for plant in options("plant"):
        add(f"python {plant}", "python", plant)
    # the Gymnasium envs, stepped from Python: one env by its id, the vector env
    from hppo.envs.registration import env_id

    for plant in options("plant"):
        for action in ("continuous", "discrete"):
            add(f"env {plant} {action}", "env", env_id(plant, "swingup_balance", action))
            for repeat in ("1", "3"):
                add(f"vec {plant} {action} action_repeat={repeat}", "vec", plant,
                    "swingup_balance", action, repeat)  # fmt: skip
    return out


def execute(run: Run, run_dir: Path, models: dict[str, Path]) -> Any:
    """``run``'s task on its config, its output in ``run_dir``.

    A kept model goes into ``models``.
    """
    if run.command in ("env", "vec"):
        return _step_env(run)
    if run.command == "python":
        return _python_path(run.overrides[0])
    given = [] if run.model is None else [f"model={models[run.model]}"]
    cfg = _compose(run.command, [*run.overrides, *given])
    if run.command == "train":
        from hppo.commands.train import run_train

        result = run_train(cfg, run_dir)
        if run.keep is not None:
            models[run.keep] = run_dir
        return result
    if run.command == "evaluate":
        from hppo.commands.evaluate import run_evaluate

        return run_evaluate(cfg, run_dir, command="warmup")
    if run.command == "linearize":
        from hppo.commands.linearize import run_linearize

        return run_linearize(cfg, run_dir)
    from hppo.commands.robustness import run_robustness

    return run_robustness(cfg, run_dir, command="warmup")


def _python_path(plant_name: str) -> None:
    """The energy bench (a hand-over switch) through the Python path, and the plant's API.

    Under pulses, torque noise and response, a measurement delay and the Kalman filter:
    ``run_episodes(..., compiled=False)``, then ``Plant.step`` and ``derivatives``, the
    task's ``evaluate`` and the level set's ``value``.
    """
    import numpy as np

    from hppo.config import builders
    from hppo.disturbances import make_disturbance
    from hppo.envs.rollout import evaluation_batch, run_episodes, seed_rows
    from hppo.task_spec import TaskSpec

    cfg = _compose("evaluate", [f"plant={plant_name}", "controller=energy",
                                "controller.switch.handover=0.05"])  # fmt: skip
    plant = builders.build_plant(cfg.plant)
    spec = TaskSpec(name="swingup_balance", duration=0.2, hold_window=0.1, start_spread=0.05)
    parts = {"pulses": {"horizon": 0.2, "min_gap": 0.02}, "torque_noise": {"std": 0.1},
             "torque_response": {"k": 0.5}, "measurement_delay": {"delay": 0.004},
             "sensor_noise": {}}  # fmt: skip
    batch = evaluation_batch(plant, spec, make_disturbance("combined", parts=parts), 2,
                             builders.build_estimator(cfg.estimator))  # fmt: skip
    seed_rows(batch, 0)
    controller = builders.config_controller(cfg, plant, spec)
    run_episodes(batch, controller, batch.task.max_steps, compiled=False)
    x = np.tile(plant.hanging, (2, 1))
    plant.step(x, np.zeros((2, 1)))
    plant.derivatives(x, np.zeros((2, 1)))
    batch.task.evaluate(x, np.zeros(2))
    controller.rule.value(x)


def _step_env(run: Run, steps: int = 8) -> None:
    """A few seeded random steps of a Gymnasium env (``env``) or a vector env (``vec``)."""
    import numpy as np

    if run.command == "env":
        import gymnasium

        import hppo.envs  # noqa: F401  (registers the ids)

        env = gymnasium.make(run.overrides[0])
        env.action_space.seed(0)
        env.reset(seed=0)
        for _ in range(steps):
            env.step(env.action_space.sample())
        env.close()
        return
    from hppo.envs.vector import BatchedVecEnv

    plant, task, action, repeat = run.overrides
    vec = BatchedVecEnv(4, plant=plant, task=task, action=action, action_repeat=int(repeat))
    vec.seed(0)
    vec.reset()
    vec.action_space.seed(0)
    for _ in range(steps):
        vec.step(np.stack([vec.action_space.sample() for _ in range(vec.num_envs)]))
    vec.close()


def warm(force: bool = False, verbose: bool = False) -> str:
    """Run the warm-up (unless the stamp says the cache is warm); the line to print.

    ``verbose``: also each run's name and seconds, on stderr.
    """
    from hppo import _numba_cache

    t0 = time.perf_counter()
    for old in _numba_cache.stale():  # an upgrade's leftovers: they would only take space
        shutil.rmtree(old, ignore_errors=True)
    folder = Path(_numba_cache.cache_dir())
    stamp = folder / STAMP
    want = _stamp()
    if not force and stamp.is_file():
        try:
            if json.loads(stamp.read_text()) == want:
                return (f"hppo warm-up: numba cache already warm in {folder} "
                        f"({time.perf_counter() - t0:.1f} s)")  # fmt: skip
        except (OSError, ValueError):
            pass
    before = sum(1 for _ in folder.rglob("*.nbc"))
    from hppo.cli.main import share_config_store
    from hppo.config.commands import register_configs

    share_config_store()  # 100 and more compositions: as cheap as the command line's
    register_configs()
    done = 0
    with tempfile.TemporaryDirectory(prefix="hppo-warmup-") as tmp:
        models: dict[str, Path] = {}
        for i, run in enumerate(plan()):
            t = time.perf_counter()
            with _quiet():
                execute(run, Path(tmp) / f"run{i}", models)
            done += 1
            if verbose:
                print(f"  {run.name}: {time.perf_counter() - t:.1f} s", file=sys.stderr,
                      flush=True)  # fmt: skip
    after = sum(1 for _ in folder.rglob("*.nbc"))
    stamp.write_text(json.dumps(want, indent=1))
    return (f"hppo warm-up: {done} tiny runs (train, evaluate, linearize, robustness, the "
            f"Python path, envs) "
            f"compiled {after - before} new loop specialisations into {folder} in "
            f"{time.perf_counter() - t0:.0f} s")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """``python -m hppo.warmup [--force] [--verbose]``: warm the cache, print its line; 0."""
    ap = argparse.ArgumentParser(prog="python -m hppo.warmup", description=__doc__.split("\n")[0])
    ap.add_argument("--force", action="store_true", help="run even if the cache is stamped warm")
    ap.add_argument("--verbose", action="store_true", help="each run's name and time (stderr)")
    args = ap.parse_args(argv)
    os.environ.setdefault("MPLBACKEND", "Agg")
    print(warm(force=args.force, verbose=args.verbose), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
