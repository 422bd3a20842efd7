"""Which training defaults hold the acrobot hybrid?  Variants on validation seeds.

``hppo train plant=acrobot`` as typed must keep a model (``best/``) that holds from
hanging and under the evaluation scenarios on fresh episodes, within a laptop's minute.
This runs variants of its defaults (``--variant NAME=override,override``; the built-in
ones below) on **validation seeds** (``--seeds``, default 100..107: never seed 0, the
seed of the command as typed, which is the test), each as
:func:`hppo.commands.train.run_train` runs it, and reports per variant: the share of
runs whose training evaluation reached the stop bar, their steps and wall time, and the
kept model's success on fresh episodes of each scenario
(:func:`update_equivalence.fresh_success`: seeds training never evaluates).  No bar:
the choice is made on these figures, then checked once on the command as typed.

Built-in variants:

- ``default``: the defaults as composed;
- ``budget``: a 1.5M-step budget;
- ``budget+confirm``: that, and a stop confirmed on 100 fresh episodes per scenario;
- ``budget+linear``: that budget with the learning rate and clip range decaying
  linearly over it;
- ``budget+worst``, ``budget+worst96``: that budget, stopping once the worst
  scenario's success rate (``eval/min_success_rate``) reaches 0.92 or 0.96.

Command (from the checkout root; ~25 min on 2 cores)::

    .venv/bin/python benchmarks/train_defaults.py --jobs 2
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, print_table, write_json
from update_equivalence import run_jobs, train_and_test

VARIANTS: dict[str, list[str]] = {
    "default": [],
    "budget": ["total_steps=1500000"],
    "budget+confirm": ["total_steps=1500000", "stop_confirm=100"],
    "budget+linear": ["total_steps=1500000", "ppo.schedule=linear"],
    "budget+worst": ["total_steps=1500000", "stop_metric=eval/min_success_rate", "stop_at=0.92"],
    "budget+worst96": [
        "total_steps=1500000",
        "stop_metric=eval/min_success_rate",
        "stop_at=0.96",
    ],
}
SEEDS = tuple(range(100, 108))
#: The bar a kept model is held to on fresh episodes: from hanging ("none") and under
#: every other scenario.
HOLDS = {"none": 0.95}
HOLDS_OTHERS = 0.90


def holds(fresh: dict[str, float]) -> bool:
    """Whether fresh success by scenario meets :data:`HOLDS` (others: HOLDS_OTHERS)."""
    return all(v >= HOLDS.get(k, HOLDS_OTHERS) for k, v in fresh.items())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=list(SEEDS))
    ap.add_argument("--variants", nargs="*", default=list(VARIANTS), choices=list(VARIANTS),
                    help="built-in variants to run (default: all; --variants alone: none, "
                         "for --variant only)")  # fmt: skip
    ap.add_argument(
        "--variant", action="append", default=[], help="an extra variant NAME=override,override"
    )
    ap.add_argument(
        "--base",
        nargs="*",
        default=["plant=acrobot"],
        help="the command's overrides (default: plant=acrobot)",
    )
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--fresh", type=int, default=100, help="fresh episodes per scenario")
    ap.add_argument(
        "--override",
        action="append",
        default=[],
        help="extra override for every run (e.g. a tiny budget)",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)
    if 0 in args.seeds:
        ap.error("seed 0 is the command as typed, the test: choose on other seeds")
    variants = {k: VARIANTS[k] for k in args.variants}
    for v in args.variant:
        name, _, ovs = v.partition("=")
        variants[name] = [o for o in ovs.split(",") if o]
    if not variants:
        ap.error("no variant to run: name built-in ones (--variants) or add one (--variant)")
    jobs = [(name, ov, seed) for name, ov in variants.items() for seed in args.seeds]

    def report(r: dict[str, Any]) -> None:
        print(f"{r['variant']} seed {r['seed']}: bar at {r['steps_to_threshold']:.0f} steps, "
              f"fresh {r['fresh_by_scenario']} "
              f"({'holds' if holds(r['fresh_by_scenario']) else 'fails'}, {r['wall']:.0f} s)",
              flush=True)  # fmt: skip

    calls = [(([*args.base, *ov], seed, args.fresh, args.override), {"variant": name})
             for name, ov, seed in jobs]  # fmt: skip
    runs = run_jobs(train_and_test, calls, args.jobs, report)
    rows, summary = [], {}
    for name in variants:
        got = [r for r in runs if r["variant"] == name]
        scen = {k: float(np.mean([r["fresh_by_scenario"][k] for r in got]))
                for k in got[0]["fresh_by_scenario"]}  # fmt: skip
        worst = float(np.mean([min(r["fresh_by_scenario"].values()) for r in got]))
        reached = float(np.mean([r["reached"] for r in got]))
        passed = [r["seed"] for r in got if holds(r["fresh_by_scenario"])]
        summary[name] = {"reached": reached, "holds": passed, "fresh": scen,
                         "mean_worst_scenario": worst,
                         "median_wall": float(np.median([r["wall"] for r in got])),
                         "median_steps": float(np.median([r["steps"] for r in got]))}  # fmt: skip
        text = ", ".join(f"{k} {v:.3f}" for k, v in scen.items())
        rows.append(Row(f"{name}: fresh success ({text}); reached the bar in {reached:.0%}; "
                        f"holds for {len(passed)}/{len(got)} seeds {passed}; "
                        f"median {summary[name]['median_steps']:,.0f} steps, "
                        f"{summary[name]['median_wall']:.0f} s", worst, reached,
                        unit="worst scenario vs share reached"))  # fmt: skip
    print_table(f"train_defaults: {' '.join(args.base)}, seeds {args.seeds}", rows, machine())
    write_json("train_defaults", args, rows, machine(), {"runs": runs, "summary": summary})
    return 0


if __name__ == "__main__":
    sys.exit(main())
