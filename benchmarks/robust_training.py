"""PPO steps/s of the robust acrobot hybrid as ``hppo train plant=acrobot`` trains it.

What ``hppo train plant=acrobot`` trains by default: ``controller=hybrid
disturbance=robust estimator=kalman ppo=tuned``, ``experiment.n_envs`` copies,
PPO acting every ``action_repeat`` control periods (null: a 0.1 s PPO period).
Every one of those is read from the config composed at run time (Hydra's
compose API on ``hppo.conf``, ``train`` with ``plant=acrobot`` and any
``--override``), never written here, so the figure follows the defaults as
they change.  Three ways in one run, alternating, ``--repeats`` each:

``ours``
    The env and PPO as ``hppo train`` builds them:
    :class:`hppo.experiments.train.EnvFactory` gives the raw env (a
    :class:`~hppo.rl.hybrid_env.HybridVecEnv`, its whole control period
    compiled), wrapped in VecMonitor and VecNormalize (the settings' norms,
    gamma at PPO's period), :func:`hppo.rl.ppo.build_ppo` with
    :func:`hppo.experiments.train.ppo_settings` (``ppo.update`` as composed).
    Without train's callbacks (learning curve, evaluations, checkpoints) and
    TensorBoard.
``today``
    The same, but the env runs each control period through Python, as before
    the compiled control period existed (``env.control = None`` on the raw
    env, the reference path of ``BatchedVecEnv``/``HybridVecEnv``), and SB3's
    own torch update (``update="torch"``).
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
Bar: ours >= 8x today's path.

Command (from the checkout root)::

    .venv/bin/python benchmarks/robust_training.py --repeats 3
    .venv/bin/python benchmarks/robust_training.py --tiny   # smoke: works, measures nothing
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
from omegaconf import DictConfig, OmegaConf, open_dict
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, VecNormalize

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

import hppo.envs  # noqa: F401  (registers the hppo/... ids)
from hppo.envs.registration import env_id
from hppo.experiments.builders import (
    build_disturbance,
    build_estimator,
    build_plant,
    build_task,
)
from hppo.experiments.config import register_configs
from hppo.experiments.train import EnvFactory, ppo_settings
from hppo.rl.ppo import PPOSettings, build_ppo, one_torch_thread

BAR = 8.0
KINDS = ("ours", "today", "sb3")
LABELS = {
    "ours": "ours (hppo train's env and PPO)",
    "today": "today's path (Python control period, SB3's torch update)",
    "sb3": "SB3 PPO on DummyVecEnv(gymnasium.make), PPO alone",
}
#: PPO rollouts per timed run when --steps is not given
ROLLOUTS = 4


class PhaseTimer(BaseCallback):
    """Wall time spent collecting rollouts (rollout start -> end)."""

    def __init__(self) -> None:
        super().__init__()
        self.collect = 0.0
        self._t = 0.0

    def _on_rollout_start(self) -> None:
        self._t = time.perf_counter()

    def _on_rollout_end(self) -> None:
        self.collect += time.perf_counter() - self._t

    def _on_step(self) -> bool:
        return True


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
    if kind == "today":
        raw.control = None  # type: ignore[attr-defined]  # the Python reference path
        settings = dataclasses.replace(settings, update="torch")
    facts = {"env": type(raw).__name__, "compiled_control": compiled and kind == "ours",
             "periods_per_step": s.factory.action_repeat}  # fmt: skip
    return raw, settings, facts


def train_once(kind: str, s: Setup, steps: int, seed: int) -> dict[str, Any]:
    raw, settings, facts = make_venv(kind, s)
    venv: VecEnv = VecMonitor(raw)
    if settings.norm_obs or settings.norm_reward:
        venv = VecNormalize(venv, norm_obs=settings.norm_obs, norm_reward=settings.norm_reward,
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

    warmup: dict[str, Any] = {}
    for kind in KINDS:  # numba compiles or loads its cache, torch's first calls
        warmup[kind] = train_once(kind, s, rollout, args.seed)
        print(f"warm-up {kind}: {warmup[kind]['wall']:.1f} s", flush=True)
    samples: dict[str, list[dict[str, Any]]] = {k: [] for k in KINDS}
    for rep in range(args.repeats):
        for kind in KINDS:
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

    upd = {k: samples[k][0]["update"] for k in KINDS}
    label = (f"{config['controller']} {config['disturbance']} {config['estimator']}, "
             f"n={s.n_envs}, action_repeat={s.factory.action_repeat}, "
             f"ppo={s.settings.preset} update={upd['ours']}")  # fmt: skip
    alone = ("PPO alone (no balancer), one control period per step "
             f"(ours: {s.factory.action_repeat})")  # fmt: skip
    rows = [
        Row(f"PPO steps/s vs today's path, {label}", med("ours", "steps_per_s"),
            med("today", "steps_per_s"), BAR, unit="steps/s",
            note=f"today's: env.control=None, update={upd['today']}; "
            f"ours compiled control: {samples['ours'][0]['compiled_control']}"),
        Row("PPO steps/s vs SB3 on DummyVecEnv(gymnasium.make)", med("ours", "steps_per_s"),
            med("sb3", "steps_per_s"), unit="steps/s", note=alone),
        Row("rollout steps/s vs today's path", med("ours", "rollout_steps_per_s"),
            med("today", "rollout_steps_per_s"), unit="steps/s"),
        Row("rollout steps/s vs SB3 DummyVecEnv", med("ours", "rollout_steps_per_s"),
            med("sb3", "rollout_steps_per_s"), unit="steps/s"),
        Row("update share of wall time vs today's path", med("ours", "update_share"),
            med("today", "update_share"), higher_is_better=False, unit="fraction"),
        Row("update share of wall time vs SB3 DummyVecEnv", med("ours", "update_share"),
            med("sb3", "update_share"), higher_is_better=False, unit="fraction"),
        Row("control periods/s vs SB3 DummyVecEnv", med("ours", "periods_per_s"),
            med("sb3", "periods_per_s"), unit="periods/s",
            note="PPO steps/s x periods per step (an upper bound for ours: a row that ends "
            "inside a block is not stepped on)"),
    ]  # fmt: skip
    for kind in KINDS:
        print(f"{kind}: {LABELS[kind]}: {med(kind, 'steps_per_s'):,.0f} steps/s")
    print_table(
        f"robust_training: hppo train plant=acrobot, PPO steps/s end to end, {steps} steps "
        f"per run (median of {args.repeats})",
        rows,
        info,
    )
    write_json("robust_training", args, rows, info,
               {"config": config, "warmup": warmup, "samples": samples})  # fmt: skip
    return 0 if rows[0].verdict == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())
