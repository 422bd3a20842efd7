"""Wall time of `hppo train plant=acrobot controller=hybrid` until 95 % evaluation success.

Runs :func:`hppo.commands.train.run_train` on the composed config
``hppo train plant=acrobot task=swingup_balance controller=hybrid seed=S
eval_every=E eval_episodes=N total_steps=<budget-steps> checkpoint_every=0``
(plus any ``--override``), i.e. exactly what the CLI runs, with
``stop_metric=eval/success_rate stop_at=<--target>`` (default 0.95) and
``max_seconds=<--budget-seconds>``, the train settings that end training at
the first passing evaluation or when the wall-clock budget is spent.
Success is the task's own bar: every angle
error below 2 deg over the last 10 s of a 20 s episode, deterministic
policy, balancer in the loop, no shaping in evaluation, the model's
VecNormalize statistics applied.

Figure: wall time from the start of ``model.learn`` to the end of the
evaluation that reached the target (evaluations included), and the env steps
then; "not reached within budget" otherwise.  There is no external baseline:
the "baseline" column is the budget, so the ratio is the share of the budget
used (no bar).  The best evaluation success rate seen is reported against
the target.

Command (from the checkout root)::

    .venv/bin/python benchmarks/acrobot_hybrid.py --budget-seconds 1800 --seeds 1
    .venv/bin/python benchmarks/acrobot_hybrid.py --budget-seconds 120 --eval-every 10000  # smoke
"""

from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json
from time_to_solve import compose_train

from hppo.commands.train import run_train


def run_one(seed: int, args: argparse.Namespace) -> dict[str, Any]:
    overrides = [
        "plant=acrobot",
        "task=swingup_balance",
        "controller=hybrid",
        f"seed={seed}",
        f"total_steps={args.budget_steps}",
        f"eval_every={args.eval_every}",
        f"eval_episodes={args.eval_episodes}",
        "stop_metric=eval/success_rate",
        f"stop_at={args.target}",
        f"max_seconds={args.budget_seconds}",
        "checkpoint_every=0",
        "progress=false",
        *args.override,
    ]
    cfg = compose_train(overrides)
    run_dir = Path(tempfile.mkdtemp(prefix="hppo_acro_"))
    try:
        result = run_train(cfg, run_dir / "run")
    finally:
        if not args.keep:
            shutil.rmtree(run_dir, ignore_errors=True)
    hist = result["evaluations"]
    for h in hist:
        print(f"  seed {seed}: {h['env_steps']:.0f} steps: success "
              f"{h['eval/success_rate']:.2f}, return {h['eval/mean_return']:.1f}, "
              f"switch rate {h['eval/switch_rate']:.2f}")  # fmt: skip
    stop = result["stopped_early"] or {}
    best = max((h["eval/success_rate"] for h in hist), default=math.nan)
    r = stop if stop.get("reason") == "stop_when" else None
    return {
        "reached": r is not None,
        "wall": r["wall_time"] if r else math.inf,
        "steps": float(r["env_steps"]) if r else math.inf,
        "best_success": best,
        "timed_out": stop.get("reason") == "max_seconds",
        "num_timesteps": result["num_timesteps"],
        "steps_per_second": result["steps_per_second"],
        "history": hist,
        "overrides": overrides,
        "run_dir": str(run_dir) if args.keep else None,
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument(
        "--budget-seconds", type=float, default=1800.0, help="wall-clock budget per seed"
    )
    ap.add_argument("--budget-steps", type=int, default=3_000_000, help="total_steps per seed")
    ap.add_argument("--eval-every", type=int, default=25_000)
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--target", type=float, default=0.95, help="evaluation success rate")
    ap.add_argument("--override", action="append", default=[], help="extra hppo train override")
    ap.add_argument("--keep", action="store_true", help="keep the run folders")
    add_out_option(ap)
    args = ap.parse_args(argv)

    info = machine()
    runs = []
    for seed in range(args.seeds):
        r = run_one(seed, args)
        runs.append({"seed": seed, **r})
        status = (
            f"reached at {r['wall']:.0f} s, {r['steps']:.0f} steps"
            if r["reached"]
            else "not reached within budget"
        )
        print(
            f"seed {seed}: {status}; best success {r['best_success']:.2f}; "
            f"{r['num_timesteps']} steps at {r['steps_per_second']:.0f} steps/s",
            flush=True,
        )
    n_ok = sum(r["reached"] for r in runs)
    rows = [
        Row(
            "wall time to >= 95% eval success",
            median([r["wall"] for r in runs]),
            args.budget_seconds,
            None,
            higher_is_better=False,
            unit="s",
            note=f"reached {n_ok}/{args.seeds}" + ("" if n_ok else " -- not reached within budget"),
        ),
        Row(
            "env steps to >= 95% eval success",
            median([r["steps"] for r in runs]),
            float(args.budget_steps),
            None,
            higher_is_better=False,
            unit="steps",
        ),
        Row(
            "best eval success rate",
            median([r["best_success"] for r in runs]),
            args.target,
            None,
            unit="fraction",
        ),
        Row(
            "training steps/s (hybrid env)",
            median([r["steps_per_second"] for r in runs]),
            math.nan,
            None,
            unit="steps/s",
        ),
    ]
    print_table(
        "acrobot_hybrid: hppo train plant=acrobot controller=hybrid task=swingup_balance "
        f"(median of {args.seeds} seeds; baseline column = budget / target)",
        rows,
        info,
    )
    if not n_ok:
        print("\nRESULT: not reached within budget")
    write_json("acrobot_hybrid", args, rows, info, runs)
    return 0 if n_ok * 2 > args.seeds else 1


if __name__ == "__main__":
    sys.exit(main())
