"""End-to-end wall time and peak memory of ``hppo compare`` (quick default) as a subprocess.

Each measured command runs under its own small Python wrapper process, in a
session of its own, which reports the wall time, the peak of the *summed*
resident set of every process in that session (the command and its training
workers, sampled every 0.5 s from /proc) and, for reference,
``resource.getrusage(RUSAGE_CHILDREN).ru_maxrss`` (the largest single
process), so repeats and the baseline do not share one maximum.  Baseline, measured in the
same run: ``hppo --version`` (interpreter start-up plus ``import hppo``), so
the ratio says how much more than a bare start-up ``compare`` costs; no bar.
Every repeat runs in a fresh temporary folder (nothing cached: compare keeps
its trained models in ``outputs/models`` and would reuse them).

Command (from the checkout root)::

    .venv/bin/python benchmarks/compare_quick.py --repeats 1
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, median, print_table, write_json

ROOT = Path(__file__).resolve().parent.parent
HPPO = Path(sys.executable).with_name("hppo")
WALL_BAR = 15 * 60.0  #: the issue's bars, absolute: 15 minutes, 2 GiB
MEM_BAR_MIB = 2048.0

WRAPPER = r"""
import json, os, resource, subprocess, sys, time

def tree_rss_kib(sid):
    # summed resident set of every process in session sid (the command and its workers)
    total = 0
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
            if int(fields[3]) != sid:  # field 6 of stat: session id
                continue
            with open(f"/proc/{d}/statm") as f:
                total += int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
        except (OSError, IndexError, ValueError):
            pass
    return total

t0 = time.perf_counter()
p = subprocess.Popen(sys.argv[2:], cwd=sys.argv[1], stdout=subprocess.PIPE,
                     stderr=subprocess.PIPE, text=True, start_new_session=True)
peak = 0
while p.poll() is None:
    peak = max(peak, tree_rss_kib(p.pid))
    time.sleep(0.5)
out, err = p.communicate()
wall = time.perf_counter() - t0
ru = resource.getrusage(resource.RUSAGE_CHILDREN)
print(json.dumps({"rc": p.returncode, "wall": wall, "maxrss_kib": ru.ru_maxrss,
                  "tree_peak_kib": peak, "user": ru.ru_utime, "sys": ru.ru_stime,
                  "stdout": out[-2000:], "stderr": err[-2000:]}))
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
    add_out_option(ap)
    a = ap.parse_args(argv)

    info = machine()
    os.environ.setdefault("MPLBACKEND", "Agg")
    comp, base, works = [], [], []
    for _ in range(a.repeats):
        # a fresh folder per repeat: outputs/ (and compare's model cache in
        # outputs/models) land there, not in the checkout, and nothing is reused
        work = Path(tempfile.mkdtemp(prefix="hppo_compare_"))
        works.append(str(work))
        base.append(measure([a.hppo, "--version"], work))
        r = measure([a.hppo, "compare", *a.args], work)
        if r["rc"] != 0:
            msg = (r["stderr"] or r["stdout"]).strip().splitlines()[-1:] or ["(no output)"]
            print(f"hppo compare FAILED (exit {r['rc']}): {msg[0]}", file=sys.stderr)
            return 4
        comp.append(r)
        print(
            f"compare: {r['wall']:.1f} s, peak RSS of all its processes "
            f"{r['tree_peak_kib'] / 1024:.0f} MiB (largest one {r['maxrss_kib'] / 1024:.0f} MiB)",
            flush=True,
        )
    wall = median([r["wall"] for r in comp])
    mem = median([r["tree_peak_kib"] / 1024 for r in comp])
    rows = [
        Row(
            "hppo compare wall time",
            median([r["wall"] for r in comp]),
            median([r["wall"] for r in base]),
            None,
            higher_is_better=False,
            unit="s",
            note=f"baseline: hppo --version; bar <= {WALL_BAR:.0f} s: "
            + ("PASS" if wall <= WALL_BAR else "FAIL"),
        ),
        Row(
            "hppo compare peak RSS, all processes summed",
            mem,
            median([r["tree_peak_kib"] / 1024 for r in base]),
            None,
            higher_is_better=False,
            unit="MiB",
            note=f"bar <= {MEM_BAR_MIB:.0f} MiB: " + ("PASS" if mem <= MEM_BAR_MIB else "FAIL"),
        ),
        Row(
            "hppo compare peak RSS, largest process",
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
        "compare_quick", a, rows, info, {"compare": comp, "baseline": base, "workdirs": works}
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
