"""End-to-end wall time and peak memory of ``hppo compare`` (quick default) as a subprocess.

Each measured command runs under its own small Python wrapper process, which
reports ``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` (the peak resident
set of the largest child it waited for, KiB on Linux) and the wall time, so
repeats and the baseline do not share one maximum.  Baseline, measured in the
same run: ``hppo --version`` (interpreter start-up plus ``import hppo``), so
the ratio says how much more than a bare start-up ``compare`` costs; no bar.

If ``hppo compare`` is not available yet (the CLI answers "'compare' is not
available in this version of hppo", or ``hppo.experiments.compare`` cannot be
imported) the script says so and exits with status 3.

Command (from the checkout root)::

    .venv/bin/python benchmarks/compare_quick.py --repeats 1
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, machine, median, print_table, write_json

ROOT = Path(__file__).resolve().parent.parent
HPPO = Path(sys.executable).with_name("hppo")

WRAPPER = r"""
import json, resource, subprocess, sys, time
t0 = time.perf_counter()
p = subprocess.run(sys.argv[2:], cwd=sys.argv[1], capture_output=True, text=True)
wall = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"rc": p.returncode, "wall": wall, "maxrss_kib": ru.ru_maxrss,
                  "user": ru.ru_utime, "sys": ru.ru_stime,
                  "stdout": p.stdout[-2000:], "stderr": p.stderr[-2000:]}))
"""


def measure(cmd: list[str], cwd: Path) -> dict:
    out = subprocess.run(
        [sys.executable, "-c", WRAPPER, str(cwd), *cmd], capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--hppo", default=str(HPPO), help="the hppo executable")
    ap.add_argument("args", nargs="*", help="extra overrides for hppo compare")
    a = ap.parse_args(argv)

    info = machine()
    if importlib.util.find_spec("hppo.experiments.compare") is None:
        print(
            "hppo compare is NOT AVAILABLE: hppo.experiments.compare does not exist yet "
            "(someone else is writing it); nothing measured.",
            file=sys.stderr,
        )
        return 3
    work = Path(
        tempfile.mkdtemp(prefix="hppo_compare_")
    )  # outputs/ lands here, not in the checkout
    os.environ.setdefault("MPLBACKEND", "Agg")
    comp, base = [], []
    for _ in range(a.repeats):
        base.append(measure([a.hppo, "--version"], work))
        r = measure([a.hppo, "compare", *a.args], work)
        if r["rc"] != 0:
            msg = (r["stderr"] or r["stdout"]).strip().splitlines()[-1:] or ["(no output)"]
            if "not available" in msg[0]:
                print(f"hppo compare is NOT AVAILABLE yet: {msg[0]}", file=sys.stderr)
                return 3
            print(f"hppo compare FAILED (exit {r['rc']}): {msg[0]}", file=sys.stderr)
            return 4
        comp.append(r)
        print(f"compare: {r['wall']:.1f} s, peak RSS {r['maxrss_kib'] / 1024:.0f} MiB", flush=True)
    rows = [
        Row(
            "hppo compare wall time",
            median([r["wall"] for r in comp]),
            median([r["wall"] for r in base]),
            None,
            higher_is_better=False,
            unit="s",
            note="baseline: hppo --version",
        ),
        Row(
            "hppo compare peak RSS (RUSAGE_CHILDREN)",
            median([r["maxrss_kib"] / 1024 for r in comp]),
            median([r["maxrss_kib"] / 1024 for r in base]),
            None,
            higher_is_better=False,
            unit="MiB",
        ),
    ]
    print_table(
        f"compare_quick: hppo compare {' '.join(a.args)} (median of {a.repeats})", rows, info
    )
    write_json(
        "compare_quick", a, rows, info, {"compare": comp, "baseline": base, "workdir": str(work)}
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
