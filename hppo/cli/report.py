"""``hppo report <sweep>``: the command line of :func:`hppo.reports.sweep_report.build_report`.

Exit status 0 when at least one job could be read (with a warning line on
stderr if any job failed or is missing), 1 when none could, 2 for a bad
argument; every error is one line ``hppo report: error: ...``.
"""

from __future__ import annotations

import argparse
import re
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

from hppo.reports import CURVE_WINDOW

#: what :func:`build_report` raises for a sweep it cannot report on (a ``--by`` key the jobs
#: lack, a folder it cannot write)
REPORT_ERRORS = (ValueError, OSError)


def one_line(e: BaseException) -> str:
    """An error's message on one line."""
    return " ".join(str(e).split())


class _Parser(argparse.ArgumentParser):
    """argparse's usage errors as hppo's one line (``hppo report: error: ...``, status 2)."""

    def error(self, message: str) -> NoReturn:
        import difflib

        hint = ""
        bad = re.search(r"unrecognized arguments: (\S+)", message)
        if bad:  # a misspelt option: the nearest one
            options = [o for a in self._actions for o in a.option_strings if o.startswith("--")]
            near = difflib.get_close_matches(bad.group(1).split("=")[0], options, n=1)
            hint = f"; did you mean {near[0]}?" if near else ""
        self.exit(2, f"hppo report: error: {' '.join(message.split())}{hint} (hppo report --help "
                     "lists the options)\n")  # fmt: skip


def _parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="hppo report",
        description="Aggregate a Hydra sweep folder (hppo evaluate -m / hppo train -m) into "
        "tidy CSV files, a summary with 95 % confidence intervals, plots and report.md.",
    )
    p.add_argument("sweep", type=Path, help="the sweep folder (outputs/multirun/<command>/<time>)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default <sweep>/report)")
    p.add_argument("--by", action="append", default=None, metavar="KEY",
                   help="override key to group by (repeatable; default: every swept key "
                        "except seed)")  # fmt: skip
    p.add_argument("--metric", action="append", default=None, metavar="NAME",
                   help="metric to plot (repeatable; default: the headline metrics, or the "
                        "return and max_verticality learning curves)")  # fmt: skip
    p.add_argument(
        "--window",
        type=int,
        default=CURVE_WINDOW,
        help=f"episodes of the learning curves' rolling mean (default {CURVE_WINDOW})",
    )
    return p


def report_main(args: Sequence[str]) -> int:
    """``hppo report <sweep> [--out DIR] [--by KEY] [--metric NAME] [--window N]``.

    Parameters
    ----------
    args : sequence of str
        The command line after ``report``.

    Returns
    -------
    int
        The exit status: 0, 1 (no job could be read) or 2 (bad argument).
    """
    try:
        ns = _parser().parse_args(list(args))
    except SystemExit as e:  # argparse: --help (0) or a usage error (2)
        return int(e.code or 0)
    sweep: Path = ns.sweep
    if not sweep.is_dir():
        print(f"hppo report: error: {sweep} is not a folder", file=sys.stderr)
        return 2
    if ns.window < 1:
        print(f"hppo report: error: --window must be >= 1, got {ns.window}", file=sys.stderr)
        return 2
    out = ns.out if ns.out is not None else sweep / "report"
    from hppo.runs.folders import holds_run

    found = holds_run(out)
    if found:  # its episodes.csv and summary.csv would be overwritten
        print(f"hppo report: error: --out {out} holds a run ({', '.join(found)}); hppo report "
              f"never writes into a run: choose a new folder (default: {sweep / 'report'})",
              file=sys.stderr)  # fmt: skip
        return 2
    from hppo.runs.folders import release, reserve

    try:  # while it writes: a second report into the same folder is refused
        reserve(out, " ".join(["hppo", "report", *args]), "--out")
    except FileExistsError as e:  # another command took it first
        if (not out.is_dir() and out.exists()) or any(p.is_file() for p in out.parents):
            print(f"hppo report: error: --out {out} cannot be made: a file is in the way; "
                  "choose a folder", file=sys.stderr)  # fmt: skip
        else:
            print(f"hppo report: error: {one_line(e)}", file=sys.stderr)
        return 2
    except OSError as e:
        print(f"hppo report: error: --out {out} cannot be made ({e.strerror or one_line(e)}): "
              "choose a folder you can write", file=sys.stderr)  # fmt: skip
        return 2
    from hppo.reports.sweep_report import build_report  # pandas, matplotlib: after the checks

    failed = True
    try:
        res = build_report(sweep, out, by=ns.by, metrics=ns.metric, window=ns.window)
        failed = False
    except REPORT_ERRORS as e:
        print(f"hppo report: error: {one_line(e)}", file=sys.stderr)
        return 2
    finally:
        release(out, refused=failed)
    jobs, problems = res["jobs"], res["problems"]
    for j in problems:
        print(f"  job {j.num}: {j.status}: {j.reason}", file=sys.stderr)
    if res["read"] == 0:
        print(f"hppo report: error: no job results could be read in {sweep} "
              f"({len(jobs)} job folder(s) or numbers found)", file=sys.stderr)  # fmt: skip
        return 1
    if problems:
        print(f"hppo report: warning: {len(problems)} of {len(jobs)} jobs failed, are "
              f"incomplete or missing (listed in {out / 'report.md'})",
              file=sys.stderr)  # fmt: skip
    print(f"{res['read']} of {len(jobs)} jobs read; grouped by "
          f"{', '.join(res['by']) or '(nothing swept)'}")  # fmt: skip
    print(f"written to {out}")
    return 0
