"""Do SB3's torch update and the compiled one learn alike?  Seeds of both, compared by test.

``ppo.update=torch`` is Stable-Baselines3's own PPO code (its rollout collection
and its ``train()``); ``ppo.update=compiled`` is the same algorithm compiled
(:mod:`hppo.rl.compiled_rollouts` and :mod:`hppo.rl.compiled_update`: the rollouts' forward
pass and the update as numba loops, equal to torch's to float32 rounding, not bit for
bit).  Over a run the two drift apart, so they can only be compared as distributions
over seeds.  For each task below, ``--seeds`` runs of each update (seeds 0..n-1, the
same for both), as :func:`hppo.commands.train.run_train` runs ``hppo train`` with
the task's overrides (stop rule, budget and evaluations as composed), then:

- **steps to threshold**: env steps of the first training evaluation whose mixed
  success rate reached ``stop_at`` (where training stopped); a run that never did
  counts as the budget (censored; their number is reported);
- **final success**: the kept model (``best/``) on fresh episodes it never saw:
  ``--fresh`` episodes from each of the training evaluation's scenarios
  (``eval_scenarios``), seeds ``FRESH_SEED + 1000 * seed + i`` (training evaluates
  at ``seed + 10000 + i``), their mean success rate.

Each metric: the two samples' means and medians, the **Mann–Whitney U test**
(two-sided, ``scipy.stats.mannwhitneyu``) with its p-value, and a 95 % bootstrap
CI (``--boot`` resamples) of the difference of means, compiled minus torch.  No
bar: the verdict is the reader's; the JSON keeps every run.

Tasks (``--tasks``):

``acrobot_hybrid``
    ``hppo train plant=acrobot`` as typed (the hybrid, robust, Kalman filter).
``cartpole_swingup``
    ``hppo train plant=cartpole controller=ppo``, PPO alone on the swing-up and
    balance task, with compare's settings for it (PPO every 5 periods, evaluations
    every 25k steps, a 300k budget).

Command (from the checkout root; ~20 min on 2 cores)::

    .venv/bin/python benchmarks/update_equivalence.py --seeds 10 --jobs 2
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import math
import multiprocessing
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, print_table, write_json
from time_to_solve import compose_train

#: overrides of each task's ``hppo train``
TASKS: dict[str, list[str]] = {
    "acrobot_hybrid": ["plant=acrobot"],
    "cartpole_swingup": [
        "plant=cartpole", "controller=ppo", "action_repeat=5", "total_steps=300000",
        "eval_every=25000",
    ],
}  # fmt: skip
UPDATES = ("torch", "compiled")
#: first seed of the fresh evaluation episodes (training evaluates from seed + 10000)
FRESH_SEED = 500_000


def fresh_success(cfg: Any, best: Path, seed: int, episodes: int) -> dict[str, float]:
    """The kept model's success rate on fresh episodes of each evaluation scenario."""
    from hppo.config.builders import build_estimator, build_plant, build_task, load_controller
    from hppo.disturbances import make_disturbance
    from hppo.evaluation.simulate import simulate

    plant, spec = build_plant(cfg.plant), build_task(cfg.task)
    out = {}
    for k, name in enumerate(cfg.eval_scenarios):
        ctrl = load_controller(plant, spec, cfg.controller, best)
        res = simulate(plant, spec, make_disturbance(str(name)), ctrl, episodes=episodes,
                       seed=FRESH_SEED + 1000 * seed + 100_000 * k, record=0,
                       estimator=build_estimator(cfg.get("estimator")))  # fmt: skip
        out[str(name)] = float(np.mean(res.success))
    return out


def run_one(task: str, update: str, seed: int, fresh: int, extra: list[str]) -> dict[str, Any]:
    """One training run of ``task`` with ``update`` and its fresh evaluation."""
    return train_and_test([*TASKS[task], f"ppo.update={update}"], seed, fresh, extra,
                          task=task, update=update)  # fmt: skip


def train_and_test(overrides: list[str], seed: int, fresh: int, extra: list[str],
                   **tags: Any) -> dict[str, Any]:  # fmt: skip
    """One ``hppo train`` run (``overrides``, ``seed``) and its kept model's success on
    fresh episodes; ``tags`` are copied into the result (in a worker process)."""
    from hppo.commands.train import run_train

    cfg = compose_train([*overrides, f"seed={seed}", "progress=false", "checkpoint_every=0",
                   *extra])  # fmt: skip
    tmp = Path(tempfile.mkdtemp(prefix="hppo-equiv-"))
    try:
        t0 = time.perf_counter()
        r = run_train(cfg, tmp / "run")
        wall = time.perf_counter() - t0
        bar = float(cfg.stop_at)
        hits = [e["env_steps"] for e in r["evaluations"] if e.get("eval/success_rate", 0) >= bar]
        success = fresh_success(cfg, tmp / "run" / "best", seed, fresh)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return {
        **tags, "seed": seed, "wall": wall,
        "budget": int(cfg.total_steps), "steps": int(r["num_timesteps"]),
        "steps_to_threshold": float(hits[0]) if hits else math.inf,
        "reached": bool(hits), "fresh_success": float(np.mean(list(success.values()))),
        "fresh_by_scenario": success, "best_eval": r["best_eval"],
        "evaluations": r["evaluations"], "stopped_early": r["stopped_early"],
        "stop_refuted": r.get("stop_refuted", []),
    }  # fmt: skip


def run_jobs(fn: Any, calls: list[tuple[tuple[Any, ...], dict[str, Any]]], jobs: int,
             report: Any) -> list[dict[str, Any]]:  # fmt: skip
    """``fn(*args, **kw)`` for each call, ``jobs`` at once in spawned processes (in this one
    for 1); ``report(result)`` as each finishes; the results in the order they finished."""
    runs: list[dict[str, Any]] = []
    if jobs <= 1:
        for a, kw in calls:
            runs.append(fn(*a, **kw))
            report(runs[-1])
        return runs
    ctx = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(max_workers=jobs, mp_context=ctx) as pool:
        futures = [pool.submit(fn, *a, **kw) for a, kw in calls]
        for f in cf.as_completed(futures):
            runs.append(f.result())
            report(runs[-1])
    return runs


def compare(a: np.ndarray, b: np.ndarray, boot: int, seed: int = 0) -> dict[str, float]:
    """Means, medians, the Mann–Whitney U test and a bootstrap CI of mean(b) - mean(a)."""
    from scipy.stats import mannwhitneyu

    rng = np.random.default_rng(seed)
    p = float(mannwhitneyu(b, a, alternative="two-sided").pvalue) if len(a) and len(b) else math.nan
    diffs = np.array([rng.choice(b, len(b)).mean() - rng.choice(a, len(a)).mean()
                      for _ in range(boot)])  # fmt: skip
    lo, hi = np.percentile(diffs, [2.5, 97.5])
    return {"mean_torch": float(a.mean()), "mean_compiled": float(b.mean()),
            "median_torch": float(np.median(a)), "median_compiled": float(np.median(b)),
            "p_mannwhitney": p, "diff": float(b.mean() - a.mean()), "ci_lo": float(lo),
            "ci_hi": float(hi)}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--tasks", nargs="+", default=list(TASKS), choices=list(TASKS))
    ap.add_argument("--jobs", type=int, default=2, help="training runs at once")
    ap.add_argument("--fresh", type=int, default=100, help="fresh episodes per scenario")
    ap.add_argument("--boot", type=int, default=10_000, help="bootstrap resamples")
    ap.add_argument(
        "--override",
        action="append",
        default=[],
        help="extra hppo train override for every run (e.g. a tiny budget)",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)

    jobs = [(t, u, s) for t in args.tasks for s in range(args.seeds) for u in UPDATES]

    def report(r: dict[str, Any]) -> None:
        print(f"{r['task']} {r['update']} seed {r['seed']}: threshold at "
              f"{r['steps_to_threshold']:.0f} steps, fresh success {r['fresh_success']:.3f} "
              f"({r['wall']:.0f} s)", flush=True)  # fmt: skip

    calls: list[tuple[tuple[Any, ...], dict[str, Any]]] = [
        ((t, u, s, args.fresh, args.override), {}) for t, u, s in jobs
    ]
    runs = run_jobs(run_one, calls, args.jobs, report)
    rows, stats = [], {}
    for task in args.tasks:
        got = {u: [r for r in runs if r["task"] == task and r["update"] == u] for u in UPDATES}
        for metric, unit in (("steps_to_threshold", "steps"), ("fresh_success", "rate")):
            a, b = (np.array([r[metric] for r in got[u]], dtype=float) for u in UPDATES)
            if metric == "steps_to_threshold":  # a censored run counts as its budget
                a = np.where(np.isfinite(a), a, [r["budget"] for r in got["torch"]])
                b = np.where(np.isfinite(b), b, [r["budget"] for r in got["compiled"]])
            st = compare(a, b, args.boot)
            censored = {u: sum(not r["reached"] for r in got[u]) for u in UPDATES}
            st["censored"] = censored  # type: ignore[assignment]
            stats[f"{task}/{metric}"] = st
            rows.append(Row(
                f"{task} {metric} (mean; compiled vs torch), Mann-Whitney p="
                f"{st['p_mannwhitney']:.3f}, 95% CI of the difference [{st['ci_lo']:.4g}, "
                f"{st['ci_hi']:.4g}], never reached: torch {censored['torch']}, compiled "
                f"{censored['compiled']}", st["mean_compiled"], st["mean_torch"], unit=unit,
                higher_is_better=metric == "fresh_success",
            ))  # fmt: skip
    print_table(f"update_equivalence: {args.seeds} seeds per update and task", rows, machine())
    write_json("update_equivalence", args, rows, machine(), {"runs": runs, "stats": stats})
    return 0


if __name__ == "__main__":
    sys.exit(main())
