"""Wall time of ``hppo <command> --help`` and of config errors, against ``python -c pass``.

Each figure is one ``hppo`` process, started as a user starts it (the ``hppo``
script next to this interpreter, in a scratch folder, ``HYDRA_FULL_ERROR``
unset), timed from start to exit: ``--help`` of every command (exit status 0)
and a few config errors (exit status 2 and one line ``hppo <command>: error:
...`` that contains the expected text): Hydra's composition errors (an unknown
group option, a misspelt key, a wrong type) and value errors found while building
the plant, task, disturbance, estimator or controller.  A run whose exit status
or message is not the expected one fails its row.  Baseline, in the same run and
interleaved with the figures: ``python -c pass`` with this interpreter.  Median
over ``--repeats``; bar: ours <= 1 s (absolute; the ratio to the bare interpreter
is reported, not judged).

Command (from the checkout root)::

    .venv/bin/python benchmarks/startup.py --repeats 5
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common
from _common import Row, machine, median, print_table, write_json

HPPO = Path(sys.executable).with_name("hppo")
COMMANDS = ("train", "evaluate", "compare", "linearize", "robustness", "export", "report")
BAR_S = 1.0  #: the issue's bar, absolute

#: config errors: (name, command line, text of the one error line)
ERRORS: dict[str, tuple[list[str], str]] = {
    "unknown_option": (["evaluate", "plant=pendulum"], "unknown plant 'pendulum'"),
    "misspelt_key": (["evaluate", "plant.cart_mas=1"], "unknown key 'plant.cart_mas'"),
    "wrong_type": (["train", "total_steps=abc"], "could not be converted to Integer"),
    "evaluate_mass": (["evaluate", "plant.pole_mass=-1"],
                      "CartPoleParams.pole_mass must be finite and > 0 [kg], got -1.0"),
    "evaluate_disturbance": (["evaluate", "disturbance=impulse", "disturbance.duration=-1"],
                             "impulse.duration must be > 0 s"),
    "train_mass": (["train", "plant.link_mass_1=-1"], "AcrobotParams.link_mass_1 must be finite"),
    "train_dt": (["train", "plant.dt=0"], "plant dt must be > 0 s"),
    "linearize_samples": (["linearize", "region_samples=-1"], "region_samples must be a whole"),
    "robustness_mass": (["robustness", "plant.link_mass_1=-1"],
                        "AcrobotParams.link_mass_1 must be finite"),
    "export_mass": (["export", "plant.link_mass_1=-1"], "AcrobotParams.link_mass_1 must be"),
    "evaluate_lqr_weights": (["evaluate", "controller=lqr", "controller.R=-1"],
                             "R must be symmetric positive semi-definite"),
    "evaluate_estimator": (["evaluate", "estimator.process_std=-1"],
                           "estimator.process_std must be > 0"),  # after the LQR design
    "train_ppo": (["train", "ppo.learning_rate=-1"], "learning_rate"),
    "compare_seeds": (["compare", "seeds=0"], "seeds must be a whole number"),
}  # fmt: skip


@dataclass
class WallRow(Row):
    """``ours`` against an absolute ceiling ``bar`` (seconds); the ratio to the baseline is
    reported, not judged."""

    failed: str = ""  #: why a run did not end as expected (the row fails)

    def bar_text(self) -> str:
        return "-" if self.bar is None else f"<= {self.bar:g} s"

    @property
    def verdict(self) -> str:
        if self.bar is None:
            return "-"
        ok = not self.failed and self.ours == self.ours and self.ours <= self.bar
        return "PASS" if ok else "FAIL"


def timed_run(argv: list[str], cwd: Path, env: dict[str, str]) -> tuple[float, Any]:
    """One process: its wall time and the finished process."""
    t0 = time.perf_counter()
    p = subprocess.run(argv, cwd=cwd, env=env, capture_output=True, text=True, timeout=600)
    return time.perf_counter() - t0, p


def problem(p: Any, cmd: str, expect: str | None) -> str:
    """Why a run did not end as expected: ``expect`` None for ``--help``, else the text of
    the one error line."""
    if expect is None:
        return "" if p.returncode == 0 and p.stdout.strip() else f"exit {p.returncode}"
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    if p.returncode != 2:
        return f"exit {p.returncode}: {(lines or ['(no output)'])[-1][:200]}"
    if len(lines) != 1 or not lines[0].startswith(f"hppo {cmd}: error: ") or expect not in lines[0]:
        return f"unexpected message: {' | '.join(lines)[:300]}"
    return ""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--commands", nargs="*", default=list(COMMANDS), choices=COMMANDS,
                    help="commands whose --help is timed (default: all)")  # fmt: skip
    ap.add_argument("--errors", nargs="*", default=list(ERRORS), choices=list(ERRORS),
                    help="config errors timed (default: all; --errors alone: none)")  # fmt: skip
    ap.add_argument("--tiny", action="store_true",
                    help="one repeat of `hppo linearize --help` only (a smoke test)")  # fmt: skip
    ap.add_argument("--hppo", default=str(HPPO), help="the hppo executable")
    _common.add_out_option(ap)
    args = ap.parse_args(argv)
    if args.tiny:
        args.repeats, args.commands, args.errors = 1, ["linearize"], []
    info = machine()
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    figures: dict[str, tuple[list[str], str, str | None]] = {
        f"hppo {c} --help": ([c, "--help"], c, None) for c in args.commands
    }
    for name in args.errors:
        line, error = ERRORS[name]
        figures[f"hppo {' '.join(line)}"] = (line, line[0], error)
    samples: dict[str, list[float]] = {"python -c pass": [], **{f: [] for f in figures}}
    failed: dict[str, str] = {}
    with tempfile.TemporaryDirectory(prefix="hppo_startup_") as tmp:
        work = Path(tmp)
        for _ in range(args.repeats):
            for figure, (line, cmd, expect) in figures.items():
                wall, _p = timed_run([sys.executable, "-c", "pass"], work, env)
                samples["python -c pass"].append(wall)
                wall, p = timed_run([args.hppo, *line], work, env)
                samples[figure].append(wall)
                why = problem(p, cmd, expect)
                if why:
                    failed.setdefault(figure, why)
    base = median(samples["python -c pass"])
    rows = [
        WallRow(figure, median(samples[figure]), base, BAR_S, higher_is_better=False, unit="s",
                note=failed.get(figure, ""), failed=failed.get(figure, ""))
        for figure in figures
    ]  # fmt: skip
    print_table(f"startup (median of {args.repeats}; baseline: python -c pass)", rows, info)
    write_json("startup", args, rows, info, samples)
    return 0 if all(r.verdict == "PASS" for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
