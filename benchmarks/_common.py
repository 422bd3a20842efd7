"""Shared helpers of the benchmark scripts: machine facts, medians, the table, the JSON.

Every benchmark measures its baseline in the same run (the machine is shared,
so absolute figures drift), takes the median over ``--repeats``, and prints
one table row per figure::

    cores | figure | ours | baseline | ratio | bar | PASS/FAIL

and writes ``benchmarks/results/<name>.json`` (``--out DIR``: into ``DIR``).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

RESULTS = Path(__file__).resolve().parent / "results"


def machine() -> dict[str, Any]:
    """What the figures depend on: cores, load, versions."""
    info: dict[str, Any] = {
        "cpu_count": os.cpu_count(),
        "python": sys.version.split()[0],
        "platform": platform.platform(),
    }
    try:
        info["loadavg_1m"] = round(os.getloadavg()[0], 2)
    except OSError:
        pass
    for mod in ("numpy", "torch", "gymnasium", "stable_baselines3"):
        try:
            info[mod] = __import__(mod).__version__
        except Exception:  # not installed / import failure: just not reported
            pass
    return info


def median(xs: Sequence[float]) -> float:
    xs = [x for x in xs if x == x]  # drop NaN
    return float(statistics.median(xs)) if xs else float("nan")


def timed(fn: Callable[[], Any]) -> tuple[float, Any]:
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


@dataclass
class Row:
    """One figure against its baseline.

    ``higher_is_better`` picks the ratio: ours/baseline (throughputs) or
    ours/baseline read against a ceiling (times, steps): ``bar`` is then the
    largest acceptable ratio.
    """

    figure: str
    ours: float
    baseline: float
    bar: float | None = None
    higher_is_better: bool = True
    unit: str = ""
    note: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def ratio(self) -> float:
        if self.baseline == 0 or self.baseline != self.baseline or self.ours != self.ours:
            return float("nan")
        return self.ours / self.baseline

    @property
    def verdict(self) -> str:
        if self.bar is None:
            return "-"
        r = self.ratio
        if r != r:
            return "FAIL"
        ok = r >= self.bar if self.higher_is_better else r <= self.bar
        return "PASS" if ok else "FAIL"

    def bar_text(self) -> str:
        if self.bar is None:
            return "-"
        return f">= {self.bar:g}x" if self.higher_is_better else f"<= {self.bar:g}x"


def _fmt(x: float) -> str:
    if x != x:
        return "n/a"
    if abs(x) >= 1000:
        return f"{x:,.0f}"
    if abs(x) >= 10:
        return f"{x:.1f}"
    return f"{x:.3g}"


def print_table(title: str, rows: Sequence[Row], info: dict[str, Any]) -> None:
    head = ("cores", "figure", "ours", "baseline", "ratio", "bar", "result")
    cells = [
        (
            str(info["cpu_count"]),
            r.figure + (f" [{r.unit}]" if r.unit else ""),
            _fmt(r.ours),
            _fmt(r.baseline),
            "n/a"
            if r.ratio != r.ratio
            else "inf"
            if r.ratio == float("inf")
            else f"{r.ratio:.2f}x",
            r.bar_text(),
            r.verdict,
        )
        for r in rows
    ]
    widths = [
        max(len(h), *(len(c[i]) for c in cells)) if cells else len(h) for i, h in enumerate(head)
    ]
    print(f"\n{title}  (os.cpu_count()={info['cpu_count']}, load {info.get('loadavg_1m', '?')})")
    line = "  ".join(h.ljust(w) for h, w in zip(head, widths))
    print(line)
    print("-" * len(line))
    for c in cells:
        print("  ".join(v.ljust(w) for v, w in zip(c, widths)))
    for r in rows:
        if r.note:
            print(f"  note ({r.figure}): {r.note}")


def add_out_option(ap: argparse.ArgumentParser) -> None:
    """``--out DIR``: where :func:`write_json` writes (default ``benchmarks/results``)."""
    ap.add_argument("--out", default=None, help=f"folder for the JSON result (default {RESULTS})")


def write_json(
    name: str, args: Any, rows: Sequence[Row], info: dict[str, Any], raw: Any = None
) -> Path:
    """``<name>.json`` in ``args.out`` (the ``--out`` option) or ``benchmarks/results``."""
    folder = Path(getattr(args, "out", None) or RESULTS)
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}.json"
    doc = {
        "benchmark": name,
        "command": " ".join([Path(sys.executable).name, *sys.argv]),
        "args": vars(args) if args is not None else None,
        "machine": info,
        "finished": time.strftime("%Y-%m-%dT%H:%M:%S"),
        "rows": [{**asdict(r), "ratio": r.ratio, "verdict": r.verdict} for r in rows],
        "raw": raw,
    }
    path.write_text(json.dumps(doc, indent=2, default=str))
    print(f"\nwrote {path}")
    return path
