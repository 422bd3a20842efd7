"""PPO steps/s of the robust acrobot hybrid as ``hppo train plant=acrobot`` trains it.

What ``hppo train plant=acrobot`` trains by default: ``controller=hybrid
disturbance=robust estimator=kalman ppo=tuned``, ``experiment.n_envs`` copies,
PPO acting every ``action_repeat`` control periods (null: a 0.1 s PPO period).
Every one of those is read from the config composed at run time (Hydra's
compose API on ``hppo.conf``, ``train`` with ``plant=acrobot`` and any
``--override``), never written here, so the figure follows the defaults as
they change.  Four ways in one run, alternating, ``--repeats`` each:

``ours``
    The env and PPO as ``hppo train`` builds them:
    :class:`hppo.commands.train_envs.EnvFactory` gives the raw env (a
    :class:`~hppo.rl.hybrid_env.HybridVecEnv`, its whole control period
    compiled), wrapped in VecMonitor and VecNormalize (the settings' norms,
    gamma at PPO's period), :func:`hppo.rl.ppo.build_ppo` with
    :func:`hppo.config.builders.build_ppo_settings` (``ppo.update`` as composed).
    Without train's callbacks (learning curve, evaluations, checkpoints) and
    TensorBoard.
``released``
    Today's path as it was released, before the compiled control period: the
    same command's env and PPO at commit ``--released`` (default
    :data:`RELEASED`, the issue's main), run from a snapshot of that commit
    (``git archive``, unpacked once under ``benchmarks/results/``, with its own
    numba cache) in a subprocess per repeat, with this script's own code:
    each control period in Python, SB3's torch update.  ``--released none``
    skips it.
``today``
    This checkout, but the env runs each control period through Python, the
    reference path the compiled period is tested against (``env.control =
    None`` on the raw env), and SB3's own torch update (``update="torch"``).
    Faster than ``released``: its laws, Kalman update and pulse forces are the
    compiled row functions the compiled period calls.
``sb3``
    What a plain SB3 user gets: SB3's ``DummyVecEnv`` of ``n_envs``
    ``gymnasium.make("hppo/AcrobotSwingUpBalance-v0", ...)`` (the same plant,
    task, a fresh robust disturbance and estimator per copy), VecMonitor +
    VecNormalize, SB3's plain ``PPO`` with the same settings
    (``build_ppo(..., plain=True)``), one torch thread as hppo uses.  **PPO
    alone**: the Gymnasium env has no balancer, and no action repeat, so each
    of its steps is one control period where ours and today's are
    ``action_repeat`` periods (the "control periods/s" row counts those).

Figure: ``total_timesteps / wall time of model.learn`` (PPO steps/s, rollout
and update), median over ``--repeats``.  Also, without a bar: rollout-only
steps/s (between SB3's rollout start and end callbacks) and the update's share
of wall time.  Each way is warmed up first (one rollout and update: numba
compiles or loads its cache, torch's first calls) before the clock starts.
Bar: ours >= 8x today's path as released (``released``); the ratio to the
Python reference path of this checkout (``today``) is reported beside it.

Command (from the checkout root)::

    .venv/bin/python benchmarks/robust_training.py --repeats 3
    .venv/bin/python benchmarks/robust_training.py --tiny   # smoke: works, measures nothing
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
from omegaconf import DictConfig, OmegaConf, open_dict
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, VecNormalize

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json
from ppo_throughput import PhaseTimer

import hppo.envs  # noqa: F401  (registers the hppo/... ids)

try:  # this checkout's rooms
    from hppo.commands.train_envs import EnvFactory
    from hppo.config.builders import build_disturbance, build_estimator, build_plant, build_task
    from hppo.config.builders import build_ppo_settings as ppo_settings
    from hppo.config.commands import register_configs
except ModuleNotFoundError:  # --released: the snapshot runs this script, with hppo.experiments
    from hppo.experiments.builders import (  # type: ignore[no-redef]
        build_disturbance,
        build_estimator,
        build_plant,
        build_task,
    )
    from hppo.experiments.config import register_configs  # type: ignore[no-redef]
    from hppo.experiments.train import EnvFactory, ppo_settings  # type: ignore[no-redef]
from hppo.envs.registration import env_id
from hppo.rl.ppo import PPOSettings, build_ppo, one_torch_thread

BAR = 8.0
KINDS = ("ours", "released", "today", "sb3")
LABELS = {
    "ours": "ours (hppo train's env and PPO)",
    "released": "today's path as released (Python control period, SB3's torch update)",
    "today": "the Python reference path of this checkout, SB3's torch update",
    "sb3": "SB3 PPO on DummyVecEnv(gymnasium.make), PPO alone",
}
#: the commit whose ``hppo train`` is today's path: the main the issue measured
RELEASED = "ffc4832"
ROOT = Path(__file__).resolve().parent.parent
#: PPO rollouts per timed run when --steps is not given
ROLLOUTS = 4


def compose_train(overrides: list[str]) -> tuple[DictConfig, dict[str, str]]:
    """``hppo train``'s config with ``overrides``, and its group choices (``disturbance:
    robust``...), as Hydra's compose API gives them."""
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    register_configs()
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("hppo.conf", version_base="1.3"):
            cfg = compose("train", overrides=overrides, return_hydra_config=True)
    finally:
        GlobalHydra.instance().clear()
    choices = OmegaConf.to_container(cfg.hydra.runtime.choices)
    assert isinstance(choices, dict)
    with open_dict(cfg):
        del cfg["hydra"]
    return cfg, {str(k): str(v) for k, v in choices.items() if not str(k).startswith("hydra/")}


@dataclasses.dataclass
class Setup:
    """The composed train config and what is built from it once."""

    cfg: DictConfig
    choices: dict[str, str]
    factory: EnvFactory
    settings: PPOSettings
    n_envs: int

    @property
    def agent_dt(self) -> float:
        return float(self.factory.plant.dt * self.factory.action_repeat)


def setup(overrides: list[str]) -> Setup:
    cfg, choices = compose_train(["plant=acrobot", *overrides])
    factory = EnvFactory(cfg, build_plant(cfg.plant), build_task(cfg.task))
    return Setup(cfg, choices, factory, ppo_settings(cfg), int(cfg.experiment.n_envs))


def gym_copy(s: Setup) -> gym.Env[Any, Any]:
    """One Gymnasium env: the same plant and task, its own robust disturbance and estimator."""
    plant = build_plant(s.cfg.plant)
    spec = s.factory.spec
    return gym.make(
        env_id(plant.name, spec.name, spec.action),
        plant=plant,
        task=spec,
        preset=plant.preset,
        disturbance=build_disturbance(s.cfg.disturbance, plant),
        estimator=build_estimator(s.cfg.estimator),
    )


def make_venv(kind: str, s: Setup) -> tuple[VecEnv, PPOSettings, dict[str, Any]]:
    """The raw env of ``kind``, the PPO settings it trains with, and facts about it."""
    if kind == "sb3":
        raw: VecEnv = DummyVecEnv([lambda: gym_copy(s) for _ in range(s.n_envs)])
        return raw, s.settings, {"env": type(raw).__name__, "periods_per_step": 1}
    raw = s.factory(s.n_envs)
    compiled = getattr(raw, "control", None) is not None
    settings = s.settings
    if kind in ("today", "released"):  # (released: the attribute did not exist yet)
        raw.control = None  # type: ignore[attr-defined]  # the Python reference path
        settings = dataclasses.replace(settings, update="torch")
    facts = {"env": type(raw).__name__, "compiled_control": compiled and kind == "ours",
             "periods_per_step": s.factory.action_repeat}  # fmt: skip
    return raw, settings, facts


def released_tree(commit: str) -> Path:
    """A snapshot of ``commit`` laid out as installed (``cli`` and ``conf`` inside the
    package), unpacked once under ``benchmarks/results/``."""
    dest = ROOT / "benchmarks" / "results" / f".released-{commit}"
    if (dest / "hppo" / "conf").is_dir():
        return dest
    tmp = dest.with_name(dest.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", commit], check=True,
                             capture_output=True).stdout  # fmt: skip
    subprocess.run(["tar", "-x", "-C", str(tmp)], input=archive, check=True)
    for part in ("cli", "conf"):  # at the top of the checkout in that commit
        if (tmp / part).is_dir():
            (tmp / part).rename(tmp / "hppo" / part)
    shutil.rmtree(dest, ignore_errors=True)
    tmp.rename(dest)
    return dest


def train_released(commit: str, overrides: list[str], steps: int, seed: int,
                   warm: int) -> dict[str, Any]:  # fmt: skip
    """One timed run (after a warm-up of ``warm`` steps) of ``commit``'s code, in a
    subprocess that imports hppo from :func:`released_tree` and runs this script."""
    tree = released_tree(commit)
    cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "--steps", str(steps),
           "--seed", str(seed), "--warm", str(warm)]  # fmt: skip
    for o in overrides:
        cmd += ["--override", o]
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run(cmd, env=env, cwd=str(tree), capture_output=True, text=True)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith(WORKER_TAG)]
    if out.returncode or not lines:
        raise RuntimeError(f"the released run failed ({out.returncode}): {out.stderr[-2000:]}")
    result: dict[str, Any] = json.loads(lines[-1][len(WORKER_TAG) :])
    return result


WORKER_TAG = "released-result: "


def train_once(kind: str, s: Setup, steps: int, seed: int) -> dict[str, Any]:
    raw, settings, facts = make_venv(kind, s)
    venv: VecEnv = VecMonitor(raw)
    if settings.norm_obs or settings.norm_reward:
        normalize: Any = VecNormalize
        if kind == "ours":  # as hppo train wraps it (SB3's numbers, its statistics compiled)
            from hppo.rl.normalize import FastVecNormalize as normalize
        venv = normalize(venv, norm_obs=settings.norm_obs, norm_reward=settings.norm_reward,
                            clip_obs=settings.clip_obs,
                            gamma=settings.gamma_for(s.agent_dt))  # fmt: skip
    model = build_ppo(venv, settings, seed=seed, dt=s.agent_dt, plain=kind == "sb3")
    timer = PhaseTimer()
    t0 = time.perf_counter()
    model.learn(steps, callback=timer)
    wall = time.perf_counter() - t0
    n = model.num_timesteps
    venv.close()
    return {
        "steps_per_s": n / wall,
        "rollout_steps_per_s": n / timer.collect,
        "update_share": 1.0 - timer.collect / wall,
        "periods_per_s": n * facts["periods_per_step"] / wall,
        "wall": wall,
        "steps": n,
        "update": "sb3" if kind == "sb3" else settings.update,
        **facts,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument(
        "--steps",
        type=int,
        default=None,
        help=f"total_timesteps per run (default: {ROLLOUTS} rollouts of ppo.rollout_batch)",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--override",
        action="append",
        default=[],
        help="extra hppo train override for all three, e.g. experiment.n_envs=8",
    )
    ap.add_argument("--released", default=RELEASED,
                    help=f"the commit of today's path as released (default {RELEASED}); "
                    "'none' skips it")  # fmt: skip
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--warm", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument(
        "--tiny",
        action="store_true",
        help="smoke size: one repeat of one rollout of 4 x n_envs steps (minibatch the same), "
        "after a warm-up of the same: checks that the script works, measures nothing",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)

    one_torch_thread()
    overrides = list(args.override)
    s = setup(overrides)
    if args.worker:  # inside a released snapshot (train_released): one timed run, as JSON
        train_once("released", s, args.warm, args.seed)
        r = train_once("released", s, args.steps, args.seed)
        print(WORKER_TAG + json.dumps(r), flush=True)
        return 0
    if args.tiny:
        batch = 4 * s.n_envs
        overrides += [f"ppo.rollout_batch={batch}", f"ppo.batch_size={batch}"]
        s = setup(overrides)
        args.repeats = 1
    rollout = s.settings.rollout_batch
    steps = args.steps or (rollout if args.tiny else ROLLOUTS * rollout)
    choices = {k: s.choices.get(k) for k in ("controller", "disturbance", "estimator")}
    config = {
        "overrides": ["plant=acrobot", *overrides],
        "plant": s.factory.plant.name, "preset": s.factory.plant.preset,
        "task": s.factory.spec.name, "action": s.factory.spec.action, **choices,
        "n_envs": s.n_envs, "action_repeat": s.factory.action_repeat,
        "agent_dt": s.agent_dt, "ppo": s.settings.as_dict(), "steps": steps,
    }  # fmt: skip
    print(f"config: {config}", flush=True)
    info = {**machine(), "torch_threads": 1}

    kinds = [k for k in KINDS if k != "released" or args.released != "none"]
    warmup: dict[str, Any] = {}
    for kind in kinds:  # numba compiles or loads its cache, torch's first calls
        if kind == "released":  # (each of its runs warms up in its own process)
            warmup[kind] = train_released(args.released, overrides, rollout, args.seed, rollout)
        else:
            warmup[kind] = train_once(kind, s, rollout, args.seed)
        print(f"warm-up {kind}: {warmup[kind]['wall']:.1f} s", flush=True)
    samples: dict[str, list[dict[str, Any]]] = {k: [] for k in kinds}
    for rep in range(args.repeats):
        for kind in kinds:
            if kind == "released":
                r = train_released(args.released, overrides, steps, args.seed, rollout)
            else:
                r = train_once(kind, s, steps, args.seed)
            samples[kind].append(r)
            print(
                f"repeat {rep} {kind}: {r['steps_per_s']:,.0f} steps/s overall, "
                f"{r['rollout_steps_per_s']:,.0f} collecting, update "
                f"{100 * r['update_share']:.0f}% of {r['wall']:.1f} s",
                flush=True,
            )

    def med(kind: str, key: str) -> float:
        return median([x[key] for x in samples[kind]])

    upd = {k: samples[k][0]["update"] for k in kinds}
    label = (f"{config['controller']} {config['disturbance']} {config['estimator']}, "
             f"n={s.n_envs}, action_repeat={s.factory.action_repeat}, "
             f"ppo={s.settings.preset} update={upd['ours']}")  # fmt: skip
    alone = ("PPO alone (no balancer), one control period per step "
             f"(ours: {s.factory.action_repeat})")  # fmt: skip
    released = "released" in samples
    maybe_rows: list[Row | None] = [
        Row(f"PPO steps/s vs today's path as released ({args.released}), {label}",
            med("ours", "steps_per_s"), med("released", "steps_per_s"), BAR, unit="steps/s",
            note=f"released: hppo train's env and PPO at {args.released}, each period in "
            f"Python, update={upd['released']}")
        if released else None,
        Row("PPO steps/s vs the Python reference path of this checkout",
            med("ours", "steps_per_s"), med("today", "steps_per_s"), unit="steps/s",
            note=f"today's: env.control=None, update={upd['today']}; "
            f"ours compiled control: {samples['ours'][0]['compiled_control']}"),
        Row("PPO steps/s vs SB3 on DummyVecEnv(gymnasium.make)", med("ours", "steps_per_s"),
            med("sb3", "steps_per_s"), unit="steps/s", note=alone),
        Row("rollout steps/s vs today's path as released", med("ours", "rollout_steps_per_s"),
            med("released", "rollout_steps_per_s"), unit="steps/s") if released else None,
        Row("rollout steps/s vs the Python reference path", med("ours", "rollout_steps_per_s"),
            med("today", "rollout_steps_per_s"), unit="steps/s"),
        Row("rollout steps/s vs SB3 DummyVecEnv", med("ours", "rollout_steps_per_s"),
            med("sb3", "rollout_steps_per_s"), unit="steps/s"),
        Row("update share of wall time vs today's path as released", med("ours", "update_share"),
            med("released", "update_share"), higher_is_better=False, unit="fraction")
        if released else None,
        Row("update share of wall time vs SB3 DummyVecEnv", med("ours", "update_share"),
            med("sb3", "update_share"), higher_is_better=False, unit="fraction"),
        Row("control periods/s vs SB3 DummyVecEnv", med("ours", "periods_per_s"),
            med("sb3", "periods_per_s"), unit="periods/s",
            note="PPO steps/s x periods per step (an upper bound for ours: a row that ends "
            "inside a block is not stepped on)"),
    ]  # fmt: skip
    rows = [r for r in maybe_rows if r is not None]
    for kind in kinds:
        print(f"{kind}: {LABELS[kind]}: {med(kind, 'steps_per_s'):,.0f} steps/s")
    print_table(
        f"robust_training: hppo train plant=acrobot, PPO steps/s end to end, {steps} steps "
        f"per run (median of {args.repeats})",
        rows,
        info,
    )
    write_json("robust_training", args, rows, info,
               {"config": config, "warmup": warmup, "samples": samples})  # fmt: skip
    return 0 if all(r.verdict in ("PASS", "-") for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
