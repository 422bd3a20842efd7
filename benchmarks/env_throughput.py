"""Env-steps per second: hppo's BatchedVecEnv against Gymnasium's envs in SB3's DummyVecEnv.

For each plant (cart-pole, acrobot) and each number of copies (1, 16, 64,
256): random discrete actions (drawn before the clock starts), disturbance
``none``, Gymnasium's physics preset (``preset=gymnasium``: same dt and
integrator as CartPole-v1 / Acrobot-v1), auto-reset on.  The baseline is
``DummyVecEnv([lambda: gymnasium.make("CartPole-v1")] * n)`` (resp.
``Acrobot-v1``) with the same number of copies, measured in the same run,
alternating with ours in every repeat so a shared machine's load hits both.
Figure: the median over ``--repeats`` of env-steps/s (vector steps x copies).
Bar: ours >= 20x the baseline at 64 copies.

Command (from the checkout root)::

    .venv/bin/python benchmarks/env_throughput.py --repeats 5

Reference rows (no bar) for cart-pole: Gymnasium's own numpy-vectorised
``gym.make_vec("CartPole-v1", vectorization_mode="vector_entry_point")``
against the same DummyVecEnv baseline: what pure-numpy batching reaches.
``--full-info`` adds rows for ``BatchedVecEnv(step_info="full")`` (every
step's info also carries state, input and time, as the single env's does)
to show what those per-row dicts cost.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

from hppo.envs.vector import BatchedVecEnv

GYM_IDS = {"cartpole": "CartPole-v1", "acrobot": "Acrobot-v1"}
N_ACTIONS = {"cartpole": 2, "acrobot": 3}
BAR_COPIES = 64
BAR = 20.0


def make_ours(plant: str, task: str, n: int, preset: str, step_info: str = "none") -> VecEnv:
    return BatchedVecEnv(
        n, plant=plant, task=task, action="discrete", preset=preset, step_info=step_info
    )


def make_gym(plant: str, n: int) -> VecEnv:
    gid = GYM_IDS[plant]
    return DummyVecEnv([lambda: gym.make(gid) for _ in range(n)])


def timed_steps(step: Callable[[np.ndarray], Any], actions: np.ndarray, warmup: int = 5) -> float:
    """Env-steps/s of ``step`` called on each row of ``actions`` (vec_steps, n), after a warm-up."""
    for a in actions[:warmup]:
        step(a)
    t0 = time.perf_counter()
    for a in actions:
        step(a)
    return actions.size / (time.perf_counter() - t0)


def steps_per_second(venv: VecEnv, actions: np.ndarray) -> float:
    """Env-steps/s of an SB3 ``venv`` (seeded 0, reset) stepping through ``actions``."""
    venv.seed(0)
    venv.reset()
    return timed_steps(venv.step, actions)


def gym_vector_steps_per_second(n: int, actions: np.ndarray) -> float:
    """Reference: Gymnasium's own numpy-vectorised CartPole (``vector_entry_point``)."""
    e = gym.make_vec("CartPole-v1", num_envs=n, vectorization_mode="vector_entry_point")
    e.reset(seed=0)
    rate = timed_steps(e.step, actions)
    e.close()
    return rate


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--copies", type=int, nargs="+", default=[1, 16, 64, 256])
    ap.add_argument("--plants", nargs="+", default=["cartpole", "acrobot"], choices=list(GYM_IDS))
    ap.add_argument("--cartpole-task", default="balance")
    ap.add_argument("--acrobot-task", default="swingup_balance")
    ap.add_argument("--preset", default="gymnasium", help="hppo plant preset")
    ap.add_argument(
        "--env-steps",
        type=int,
        default=20_000,
        help="env steps per measurement (at least --min-vec-steps vector steps)",
    )
    ap.add_argument("--min-vec-steps", type=int, default=100)
    ap.add_argument(
        "--full-info",
        action="store_true",
        help='also time BatchedVecEnv(step_info="full")',
    )
    ap.add_argument(
        "--no-reference",
        action="store_true",
        help="skip Gymnasium's own CartPoleVectorEnv reference rows",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)

    info = machine()
    rows: list[Row] = []
    raw: dict[str, Any] = {}
    for plant in args.plants:
        task = args.cartpole_task if plant == "cartpole" else args.acrobot_task
        for n in args.copies:
            vec_steps = max(args.min_vec_steps, -(-args.env_steps // n))
            actions = np.random.default_rng(0).integers(0, N_ACTIONS[plant], size=(vec_steps, n))
            envs = {"ours": make_ours(plant, task, n, args.preset), "gym": make_gym(plant, n)}
            if args.full_info:
                envs["full"] = make_ours(plant, task, n, args.preset, step_info="full")
            samples: dict[str, list[float]] = {k: [] for k in envs}
            for _ in range(args.repeats):
                for k, e in envs.items():
                    samples[k].append(steps_per_second(e, actions))
            for e in envs.values():
                e.close()
            if plant == "cartpole" and not args.no_reference:
                samples["gym_vector"] = [
                    gym_vector_steps_per_second(n, actions) for _ in range(args.repeats)
                ]
            key = f"{plant}/{task}/n={n}"
            raw[key] = samples
            base = median(samples["gym"])
            bar = BAR if n == BAR_COPIES else None
            rows.append(
                Row(
                    f"{plant} {task} n={n}",
                    median(samples["ours"]),
                    base,
                    bar,
                    unit="env-steps/s",
                    note="" if n != BAR_COPIES else f"vs DummyVecEnv({GYM_IDS[plant]})",
                )
            )
            if args.full_info:
                rows.append(
                    Row(
                        f"{plant} {task} n={n} step_info=full",
                        median(samples["full"]),
                        base,
                        None,  # a reference: what per-step dicts cost, not the env's default
                        unit="env-steps/s",
                    )
                )
            if "gym_vector" in samples:
                rows.append(
                    Row(
                        f"{plant} {task} n={n} REFERENCE gymnasium CartPoleVectorEnv",
                        median(samples["gym_vector"]),
                        base,
                        None,
                        unit="env-steps/s",
                        note=""
                        if n != BAR_COPIES
                        else "Gymnasium's own numpy-vectorised cart-pole: what pure-numpy "
                        "batching reaches",
                    )
                )
            r = next(x for x in rows if x.figure == f"{plant} {task} n={n}")
            print(
                f"{key}: ours {r.ours:,.0f}/s  gym {base:,.0f}/s  ratio {r.ratio:.2f}x", flush=True
            )
    print_table(
        "env_throughput: BatchedVecEnv vs DummyVecEnv(gymnasium), env-steps/s "
        f"(median of {args.repeats})",
        rows,
        info,
    )
    write_json("env_throughput", args, rows, info, raw)
    bar_rows = [r for r in rows if r.bar is not None]
    return 0 if all(r.verdict == "PASS" for r in bar_rows) else 1


if __name__ == "__main__":
    sys.exit(main())
