"""SB3 PPO training frames/s: hppo's BatchedVecEnv against the same task in DummyVecEnv.

Ours: ``BatchedVecEnv(n)`` as ``hppo train`` builds it (VecMonitor +
VecNormalize, :func:`hppo.rl.ppo.build_ppo` with a preset: :class:`hppo.rl.ppo.HppoPPO`).
Baseline: the *same task* as single Gymnasium envs, ``gymnasium.make("hppo/...")``
(:class:`hppo.envs.env.HppoEnv` behind Gymnasium's standard wrappers), ``n`` of
them in SB3's ``DummyVecEnv``, then the same VecMonitor + VecNormalize and the
same PPO settings and seed, trained by SB3's own ``PPO`` (``--baseline-trainer
hppo``: by ``HppoPPO`` too, so that only the env differs).  Ours trains with
hppo's default ``ppo.update`` (``compiled``: the rollouts' forward pass and the update
compiled, :mod:`hppo.rl.compiled_rollouts` and :mod:`hppo.rl.compiled_update`);
``--update torch`` with SB3's own code, so that only the env differs.  One torch thread
for ours (as ``hppo train``) and, by default, for the baseline too.
Figure: ``total_timesteps / wall time of model.learn`` (median over
``--repeats``, ours and the baseline alternating).  Also reported, without a
bar: rollout-collection frames/s (time between SB3's rollout start and end
callbacks) and the share of wall time spent in PPO's update, which is the same
code for both and bounds the overall ratio.  Bar: ours >= 2x.

Command (from the checkout root)::

    .venv/bin/python benchmarks/ppo_throughput.py --repeats 3

Defaults: cart-pole ``balance``, discrete, ``preset=gymnasium``,
16 envs (``experiment.n_envs``), ``ppo=paper``, 16384 steps (8 updates).
``--baseline-threads 0`` runs the baseline with torch's default thread count
(what a plain SB3 script gets; ``hppo train`` sets one thread).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor, VecNormalize

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

import hppo.envs  # noqa: F401  (registers hppo/... ids)
from hppo.envs.registration import env_id
from hppo.envs.vector import BatchedVecEnv
from hppo.plants import make_plant
from hppo.rl.ppo import PPOSettings, build_ppo

BAR = 2.0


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


def make_venv(kind: str, args: argparse.Namespace) -> VecEnv:
    kw: dict[str, Any] = {
        "plant": args.plant,
        "task": args.task,
        "action": args.action,
        "preset": args.preset,
    }
    if kind == "ours":
        return BatchedVecEnv(args.n_envs, **kw)
    gid = env_id(args.plant, args.task, args.action)
    return DummyVecEnv([lambda: gym.make(gid, preset=args.preset) for _ in range(args.n_envs)])


def train_once(kind: str, args: argparse.Namespace, settings: PPOSettings) -> dict[str, float]:
    dt = make_plant(args.plant, args.preset).dt
    raw = make_venv(kind, args)
    venv: VecEnv = VecMonitor(raw)
    if settings.norm_obs or settings.norm_reward:
        venv = VecNormalize(
            venv,
            norm_obs=settings.norm_obs,
            norm_reward=settings.norm_reward,
            clip_obs=settings.clip_obs,
            gamma=settings.gamma_for(dt),
        )
    plain = kind == "dummy" and args.baseline_trainer == "sb3"
    model = build_ppo(venv, settings, seed=args.seed, dt=dt, plain=plain)
    timer = PhaseTimer()
    t0 = time.perf_counter()
    model.learn(args.steps, callback=timer)
    wall = time.perf_counter() - t0
    frames = model.num_timesteps
    venv.close()
    return {
        "fps": frames / wall,
        "collect_fps": frames / timer.collect,
        "update_share": 1.0 - timer.collect / wall,
        "wall": wall,
        "frames": frames,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--steps", type=int, default=16_384, help="total_timesteps per run")
    ap.add_argument("--n-envs", type=int, default=16)
    ap.add_argument("--plant", default="cartpole", choices=["cartpole", "acrobot"])
    ap.add_argument("--task", default="balance")
    ap.add_argument("--action", default="discrete", choices=["discrete", "continuous"])
    ap.add_argument("--preset", default="gymnasium", help="hppo plant preset")
    ap.add_argument("--ppo", default="paper", help="PPOSettings preset (paper | tuned)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument(
        "--baseline-threads",
        type=int,
        default=1,
        help="torch threads for the baseline runs (0 = torch's default)",
    )
    ap.add_argument(
        "--update",
        default=PPOSettings().update,
        choices=["torch", "compiled"],
        help="ours: ppo.update (default: hppo's, compiled = hppo.rl.compiled_update; "
        "torch = SB3's own code)",
    )
    ap.add_argument(
        "--baseline-trainer",
        default="sb3",
        choices=["sb3", "hppo"],
        help="the baseline's PPO: SB3's own class (default) or hppo's HppoPPO (env-only ratio)",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)

    default_threads = torch.get_num_threads()
    threads = {"ours": 1, "dummy": args.baseline_threads or default_threads}
    settings = PPOSettings.from_preset(args.ppo, update=args.update)
    info = {**machine(), "torch_threads": threads}
    samples: dict[str, list[dict[str, float]]] = {"ours": [], "dummy": []}
    for rep in range(args.repeats):
        for kind in samples:
            torch.set_num_threads(threads[kind])
            r = train_once(kind, args, settings)
            samples[kind].append(r)
            print(
                f"repeat {rep} {kind}: {r['fps']:,.0f} frames/s overall, "
                f"{r['collect_fps']:,.0f} collecting, update {100 * r['update_share']:.0f}% "
                f"of {r['wall']:.1f} s",
                flush=True,
            )

    def med(kind: str, key: str) -> float:
        return median([s[key] for s in samples[kind]])

    o, d = "ours", "dummy"
    gid = env_id(args.plant, args.task, args.action)
    label = f"{args.plant} {args.task} {args.action} n={args.n_envs} ppo={args.ppo}"
    label += f" update={args.update}"
    rows = [
        Row(
            f"PPO frames/s, {label}",
            med(o, "fps"),
            med(d, "fps"),
            BAR,
            unit="frames/s",
            note=f"baseline DummyVecEnv(gymnasium.make({gid!r})) with "
            f"{'SB3 PPO' if args.baseline_trainer == 'sb3' else 'HppoPPO'}, "
            f"torch threads ours {threads['ours']}, baseline {threads['dummy']}",
        ),
        Row(
            "rollout collection frames/s",
            med(o, "collect_fps"),
            med(d, "collect_fps"),
            unit="frames/s",
        ),
        Row(
            "PPO update share of wall time",
            med(o, "update_share"),
            med(d, "update_share"),
            higher_is_better=False,
            unit="fraction",
        ),
    ]
    print_table(
        f"ppo_throughput: SB3 PPO on BatchedVecEnv vs DummyVecEnv (median of {args.repeats})",
        rows,
        info,
    )
    name = f"ppo_throughput_{args.ppo}" + ("" if args.baseline_threads == 1 else "_threads")
    name += "" if args.baseline_trainer == "sb3" else "_hppo_baseline"
    name += "" if args.update == PPOSettings().update else f"_{args.update}"
    write_json(name, args, rows, info, samples)
    return 0 if rows[0].verdict == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())
