"""Wall time of the whole robustness protocol of one controller, batched vs one run at a time.

Ours: :func:`hppo.evaluation.protocol.run_protocol` (every level and repeat of a
category in one batch; the published protocol, 722 runs of 10 s at dt 0.002 s on
``plant.preset=realaigym``), for each controller asked for (``--controllers``,
default the classical ``energy``; ``--model <run>`` adds the hybrid).  Baseline:
the same protocol's runs one at a time (a batch of one row, as a loop over runs
would do), measured on ``--sample`` runs of every category and extrapolated to the
category's count.  Rows per controller: the batched wall time against the
one-at-a-time estimate (the speed-up; no bar), and against the issue's budget of
180 s (bar: ratio <= 1).  Median over ``--repeats``.  ``--tiny`` runs a small
protocol instead (2 levels, 1 repeat, 1 perturbation run of one pulse per
joint, 0.1 s runs), against
the budget scaled by its share of the full protocol's simulated time: it checks
that the script works and measures nothing.

Command (from the checkout root)::

    .venv/bin/python benchmarks/robustness_speed.py --model <train run>/best
    .venv/bin/python benchmarks/robustness_speed.py --tiny   # smoke
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

#: the issue's budget for the whole protocol of one controller on 2 cores [s]
BUDGET_S = 180.0
#: --tiny's protocol (Protocol fields)
TINY = {"levels": 2, "repeats": 1, "perturbation_runs": 1, "duration": 0.1,
        "pulses_per_joint": 1, "pulse_gap": 0.02}  # fmt: skip


def simulated_seconds(protocol: Any) -> float:
    """Run-seconds the protocol simulates: runs x duration over its categories."""
    return sum(protocol.runs(c) for c in protocol.categories) * float(protocol.duration)


def _controller(name: str, model: str | None, estimator: str) -> tuple[Any, Any, Any]:
    from hydra import compose, initialize_config_module

    from hppo.config import builders
    from hppo.config.commands import register_configs
    from hppo.evaluation.protocol import Protocol, protocol_task

    register_configs()
    ov = [f"controller={name}", f"estimator={estimator}"] + ([f"model={model}"] if model else [])
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose("robustness", overrides=ov)
    plant = builders.build_plant(cfg.plant)
    ctrl = builders.config_controller(cfg, plant, protocol_task(Protocol()))
    return plant, ctrl, cfg.estimator


def one_at_a_time(plant: Any, ctrl: Any, estimator: Any, sample: int, full: Any) -> float:
    """Seconds the whole protocol ``full`` would take one run per batch, from ``sample`` runs
    of every category (each a protocol of one run: the category's first levels)."""
    from hppo.config import builders
    from hppo.evaluation.protocol import run_protocol

    total = 0.0
    for cat in full.categories:
        one = dataclasses.replace(full, categories=(cat,), levels=1, repeats=1,
                                  perturbation_runs=1)  # fmt: skip
        t0 = time.perf_counter()
        for _ in range(sample):
            run_protocol(plant, ctrl, one,
                         estimator_factory=lambda: builders.build_estimator(estimator))  # fmt: skip
        total += (time.perf_counter() - t0) / sample * full.runs(cat)
    return total


def batched(plant: Any, ctrl: Any, estimator: Any, protocol: Any) -> float:
    from hppo.config import builders
    from hppo.evaluation.protocol import run_protocol

    t0 = time.perf_counter()
    run_protocol(plant, ctrl, protocol,
                 estimator_factory=lambda: builders.build_estimator(estimator))  # fmt: skip
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controllers", nargs="+", default=["energy"])
    ap.add_argument("--model", default=None, help="a trained hybrid run: adds controller=hybrid")
    ap.add_argument(
        "--estimator",
        default="kalman",
        help="between the sensor and the controllers (hppo train's default: kalman)",
    )
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--sample", type=int, default=3, help="one-at-a-time runs per category")
    ap.add_argument(
        "--tiny",
        action="store_true",
        help="a small protocol (smoke size), the budget scaled to its simulated time",
    )
    add_out_option(ap)
    args = ap.parse_args(argv)
    from hppo.evaluation.protocol import Protocol
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    full = Protocol()
    protocol = Protocol(**TINY) if args.tiny else full  # type: ignore[arg-type]
    share = simulated_seconds(protocol) / simulated_seconds(full)
    budget = BUDGET_S * share
    info = machine()
    names = list(args.controllers) + (["hybrid"] if args.model else [])
    rows, raw = [], {}
    for name in names:
        model = args.model if name in ("ppo", "hybrid") else None
        plant, ctrl, est = _controller(name, model, args.estimator)
        ours = [batched(plant, ctrl, est, protocol) for _ in range(args.repeats)]
        base = [one_at_a_time(plant, ctrl, est, args.sample, protocol)
                for _ in range(args.repeats)]  # fmt: skip
        raw[name] = {"batched_s": ours, "one_at_a_time_s": base}
        t = median(ours)
        rows.append(Row(f"{name}: protocol, batched vs one run at a time", t, median(base),
                        higher_is_better=False, unit="s",
                        note="baseline extrapolated from --sample runs per category"))  # fmt: skip
        rows.append(Row(f"{name}: protocol vs the {budget:.3g} s budget", t, budget, bar=1.0,
                        higher_is_better=False, unit="s",
                        note="" if share == 1 else f"--tiny: {BUDGET_S:g} s x {share:.2g}, the "
                        "protocol's share of the full one's simulated time"))  # fmt: skip
    runs = sum(protocol.runs(c) for c in protocol.categories)
    print_table(f"robustness protocol wall time ({runs} runs of {protocol.duration:g} s, "
                f"dt {plant.dt:g} s)", rows, info)  # fmt: skip
    write_json("robustness_speed", args, rows, info, raw)
    return 0 if all(r.verdict != "FAIL" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
