"""Call time of the compiled vector-env step with its records as plain tuples or as NamedTuples.

The compiled loops of :mod:`hppo.envs.stepping` take three records
(:class:`~hppo.plants.kernels.StepArgs`, :class:`~hppo.envs.tasks.TaskConstants`,
:class:`~hppo.envs.stepping.EpisodeState`) and rebuild them by name inside
(``TaskConstants(*task)``), so either form is accepted.  Ours: what
:meth:`hppo.envs.core.EpisodeBatch.step_restart` passes, ``tuple(record)``
(``StepArgs.plain()``).
Baseline: the NamedTuples themselves.  Same batch (``BatchedVecEnv`` of
``--copies`` cart-poles, ``task=balance``, ``preset=gymnasium``, discrete
push-right actions, so episodes end and restart), the two forms alternating
in every repeat.  Figure: microseconds per call of
:func:`~hppo.envs.stepping.advance_restart` (median over ``--repeats`` of the
mean over ``--calls`` calls).  Bar: ours <= 1x the baseline.

Command (from the checkout root)::

    .venv/bin/python benchmarks/record_passing.py --repeats 7
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

from hppo.envs import stepping
from hppo.envs.core import OBS_BOUND, EpisodeBatch
from hppo.envs.vector import BatchedVecEnv


def per_call_us(batch: EpisodeBatch, records: tuple[Any, Any, Any], calls: int) -> float:
    """Mean microseconds of one ``advance_restart`` call with ``records`` as given."""
    u = batch.inputs(np.ones(batch.n, dtype=np.int64))
    draws = batch._draws
    assert draws is not None  # one kind of bit generator: the compiled restart applies
    draw, states = draws.next_double, draws.states
    step_args, task, state = records
    t0 = time.perf_counter()
    for _ in range(calls):
        stepping.advance_restart(step_args, task, state, u, 1, draw, states, OBS_BOUND)
    return (time.perf_counter() - t0) / calls * 1e6


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--calls", type=int, default=20_000, help="calls per measurement")
    ap.add_argument("--copies", type=int, default=64)
    add_out_option(ap)
    args = ap.parse_args(argv)
    info = machine()
    env = BatchedVecEnv(args.copies, task="balance", action="discrete", preset="gymnasium")
    env.seed(0)
    env.reset()
    b = env.batch
    named = (b.plant.step_args(b.n), b.task.constants, b.state)
    plain = (named[0].plain(), tuple(named[1]), tuple(named[2]))
    samples: dict[str, list[float]] = {"plain": [], "named": []}
    for form in ("plain", "named"):  # compile both signatures before the clock starts
        per_call_us(b, plain if form == "plain" else named, 100)
    for _ in range(args.repeats):
        samples["plain"].append(per_call_us(b, plain, args.calls))
        samples["named"].append(per_call_us(b, named, args.calls))
    row = Row(
        f"advance_restart call, n={args.copies}, records as plain tuples vs NamedTuples",
        median(samples["plain"]),
        median(samples["named"]),
        1.0,
        higher_is_better=False,
        unit="us",
    )
    print_table(f"record_passing (median of {args.repeats})", [row], info)
    write_json("record_passing", args, [row], info, samples)
    return 0 if row.verdict == "PASS" else 1


if __name__ == "__main__":
    sys.exit(main())
