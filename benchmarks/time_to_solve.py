"""Time to solve cart-pole balance: `hppo train` against SB3 PPO with RL-Zoo hyper-parameters.

Ours: :func:`hppo.commands.train.run_train` on the composed config
``hppo train plant=cartpole plant.preset=gymnasium task=balance
task.action=discrete controller=ppo disturbance=none estimator=none
action_repeat=1 ppo=<preset> seed=S`` (one run per preset in ``--presets``;
``experiment.n_envs`` as composed, 16 by default): Gymnasium's balance task,
undisturbed and with the state observed, not train's robust defaults
(``disturbance=robust estimator=kalman``, for the swing-up).
Theirs: SB3 PPO on Gymnasium's ``CartPole-v1`` with RL-Baselines3-Zoo's tuned
hyper-parameters (``hyperparams/ppo.yml``, written out in :data:`ZOO_CARTPOLE`).

Both are judged by the same rule, every 5000 env steps: 10 deterministic
episodes (the same evaluation seed each time), mean return >= 475 = solved,
and training stops there, through hppo's ``EvalCallback`` with
``StopOnEvalMetric("eval/mean_return", 475)``.  Ours is evaluated as
``hppo train`` evaluates (``eval_every=5000 eval_episodes=10 eval_scenarios=[]``,
i.e. under the training disturbance, none, rather than train's default mix of
scenarios; train's default ``stop_metric``/``stop_at``, ``total_steps`` and
``max_seconds`` are overridden too: the toolkit's episode loop on our task, the
model's VecNormalize statistics applied);
theirs on Gymnasium's ``CartPole-v1`` (no normalisation, as in the Zoo),
which is not an :class:`~hppo.envs.core.EpisodeBatch`, so it is stepped by
:func:`evaluate_gym`, a plain loop over 10 copies in a ``DummyVecEnv``.
Wall time to solve = from the start of ``model.learn`` to the end of the
solving evaluation (evaluations included, for both); steps to solve =
``model.num_timesteps`` then.  A run that never solves within ``--budget``
counts as ``inf``.  Medians over seeds.  Bars: our median wall time <= 0.5x
theirs, our median env steps <= theirs (ratio <= 1).

Command (from the checkout root)::

    .venv/bin/python benchmarks/time_to_solve.py --seeds 5
    .venv/bin/python benchmarks/time_to_solve.py --seeds 2 --presets tuned paper

A setting that met both bars in an earlier session (figures in
``benchmarks/README.md``, "Measurement history"): ``ppo=balance`` with 8 envs
x 32 steps, one minibatch of 256, 6 epochs, lr 2e-3 (linear decay over the
100k budget)::

    .venv/bin/python benchmarks/time_to_solve.py --seeds 5 --presets balance \
        --override experiment.n_envs=8 --override ppo.rollout_batch=256 \
        --override ppo.batch_size=256 --override ppo.n_epochs=6 \
        --override ppo.learning_rate=0.002
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

from hppo.commands.train import run_train
from hppo.rl.stop_rules import StopOnEvalMetric
from hppo.rl.train_evaluation import EvalCallback

SOLVED_RETURN = 475.0
EVAL_EVERY = 5000
EVAL_EPISODES = 10
EVAL_SEED = 12_345
MAX_STEPS = 500


def linear(initial: float) -> Callable[[float], float]:
    """RL-Zoo's ``lin_<x>``: ``progress_remaining * x`` (1 at the start, 0 at the end)."""
    return lambda progress_remaining: progress_remaining * initial


#: rl-baselines3-zoo hyperparams/ppo.yml, CartPole-v1
ZOO_CARTPOLE: dict[str, Any] = {
    "n_envs": 8,
    "n_timesteps": int(1e5),
    "policy": "MlpPolicy",
    "n_steps": 32,
    "batch_size": 256,
    "gae_lambda": 0.8,
    "gamma": 0.98,
    "n_epochs": 20,
    "ent_coef": 0.0,
    "learning_rate": "lin_0.001",
    "clip_range": "lin_0.2",
}


SOLVED_METRIC = "eval/mean_return"


def compose_train(overrides: list[str]) -> Any:
    """``hppo train``'s config with ``overrides``, as the command composes it."""
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    return compose("train", overrides)


def run_ours(preset: str, seed: int, budget: int, extra: list[str]) -> dict[str, Any]:
    overrides = [
        "plant=cartpole",
        "plant.preset=gymnasium",
        "task=balance",
        "task.action=discrete",
        "controller=ppo",
        # Gymnasium's balance task: undisturbed, PPO sees the state (train's defaults,
        # disturbance=robust estimator=kalman, are for the robust swing-up)
        "disturbance=none",
        "estimator=none",
        "action_repeat=1",  # a PPO step is an env step, as in CartPole-v1
        f"ppo={preset}",
        f"seed={seed}",
        f"total_steps={budget}",
        # the benchmark's evaluation rule, not train's (its mixed scenarios, success stop)
        f"eval_every={EVAL_EVERY}",
        f"eval_episodes={EVAL_EPISODES}",
        "eval_scenarios=[]",  # evaluate under the training disturbance (none)
        f"eval_seed={EVAL_SEED}",
        f"stop_metric={SOLVED_METRIC}",
        f"stop_at={SOLVED_RETURN}",
        "max_seconds=null",
        "checkpoint_every=0",
        "progress=false",
        *extra,
    ]
    cfg = compose_train(overrides)
    run_dir = Path(tempfile.mkdtemp(prefix="hppo_tts_"))
    try:
        t0 = time.perf_counter()
        result = run_train(cfg, run_dir / "run")
        total = time.perf_counter() - t0
    finally:
        shutil.rmtree(run_dir, ignore_errors=True)
    s = result["stopped_early"]
    return {
        "solved": s is not None,
        "wall": s["wall_time"] if s else math.inf,
        "steps": float(s["env_steps"]) if s else math.inf,
        "num_timesteps": result["num_timesteps"],
        "run_train_wall": total,
        "evals": len(result["evaluations"]),
        "n_envs": int(cfg.experiment.n_envs),
        "overrides": overrides,
    }


def evaluate_gym(model: Any, venv: VecEnv) -> dict[str, float]:
    """One deterministic episode per copy of ``venv`` (seeded ``EVAL_SEED + i``)."""
    import numpy as np

    n = venv.num_envs
    venv.seed(EVAL_SEED)
    obs = venv.reset()
    ret, length = np.zeros(n), np.zeros(n, dtype=np.int64)
    running = np.ones(n, dtype=bool)
    for _ in range(MAX_STEPS):
        obs, reward, dones, _ = venv.step(model.predict(obs, deterministic=True)[0])
        ret += np.where(running, reward, 0.0)
        length += running
        running &= ~np.asarray(dones, dtype=bool)
        if not running.any():
            break
    return {"eval/mean_return": float(ret.mean()), "eval/success_rate": 0.0,
            "eval/mean_length": float(length.mean()), "eval/max_verticality": float("nan"),
            "eval/switch_rate": 0.0}  # fmt: skip


def run_theirs(seed: int, budget: int) -> dict[str, Any]:
    torch.set_num_threads(1)  # as run_train does, so both use one torch thread
    hp = ZOO_CARTPOLE
    venv = make_vec_env("CartPole-v1", n_envs=hp["n_envs"], seed=seed)
    model = PPO(
        hp["policy"],
        venv,
        n_steps=hp["n_steps"],
        batch_size=hp["batch_size"],
        gae_lambda=hp["gae_lambda"],
        gamma=hp["gamma"],
        n_epochs=hp["n_epochs"],
        ent_coef=hp["ent_coef"],
        learning_rate=linear(0.001),
        clip_range=linear(0.2),
        seed=seed,
        device="cpu",
        verbose=0,
    )

    venv_eval = DummyVecEnv([lambda: gym.make("CartPole-v1") for _ in range(EVAL_EPISODES)])
    stop = StopOnEvalMetric(SOLVED_METRIC, SOLVED_RETURN)
    ev = EvalCallback(lambda m: evaluate_gym(m, venv_eval), EVAL_EVERY, callback_after_eval=stop)
    t0 = time.perf_counter()
    model.learn(min(budget, hp["n_timesteps"]), callback=ev)
    total = time.perf_counter() - t0
    s = stop.stopped
    return {
        "solved": s is not None,
        "wall": s["wall_time"] if s else math.inf,
        "steps": float(s["env_steps"]) if s else math.inf,
        "num_timesteps": model.num_timesteps,
        "learn_wall": total,
        "evals": len(ev.history),
        "n_envs": hp["n_envs"],
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..N-1 for each trainer")
    ap.add_argument("--presets", nargs="+", default=["tuned", "paper"], help="hppo ppo= presets")
    ap.add_argument("--budget", type=int, default=100_000, help="max env steps per run")
    ap.add_argument(
        "--override",
        action="append",
        default=[],
        help="extra hppo train override for ours, e.g. experiment.n_envs=8",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)

    info = machine()
    runs: dict[str, list[dict[str, Any]]] = {"zoo": [], **{p: [] for p in args.presets}}
    for seed in range(args.seeds):
        r = run_theirs(seed, args.budget)
        runs["zoo"].append({"seed": seed, **r})
        print(
            f"seed {seed} zoo   : solved={r['solved']} wall={r['wall']:.1f}s steps={r['steps']}",
            flush=True,
        )
        for p in args.presets:
            r = run_ours(p, seed, args.budget, args.override)
            runs[p].append({"seed": seed, **r})
            print(
                f"seed {seed} {p:6s}: solved={r['solved']} wall={r['wall']:.1f}s "
                f"steps={r['steps']} (n_envs={r['n_envs']})",
                flush=True,
            )

    def med(k: str, key: str) -> float:
        return median([r[key] for r in runs[k]])

    rows: list[Row] = []
    for p in args.presets:
        solved = sum(r["solved"] for r in runs[p])
        zs = sum(r["solved"] for r in runs["zoo"])
        rows.append(
            Row(
                f"ppo={p}: median wall time to solve",
                med(p, "wall"),
                med("zoo", "wall"),
                0.5,
                higher_is_better=False,
                unit="s",
                note=f"solved {solved}/{args.seeds} (zoo {zs}/{args.seeds}); "
                f"ours n_envs={runs[p][0]['n_envs']}",
            )
        )
        rows.append(
            Row(
                f"ppo={p}: median env steps to solve",
                med(p, "steps"),
                med("zoo", "steps"),
                1.0,
                higher_is_better=False,
                unit="steps",
            )
        )
    print_table(
        f"time_to_solve: cart-pole balance (eval mean return >= {SOLVED_RETURN:g} over "
        f"{EVAL_EPISODES} episodes every {EVAL_EVERY} steps), median of {args.seeds} seeds",
        rows,
        info,
    )
    write_json("time_to_solve", args, rows, info, runs)
    return 0 if all(r.verdict == "PASS" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
