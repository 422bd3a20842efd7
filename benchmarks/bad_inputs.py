"""Rerun the corpus of bad or unusual inputs (``bad_input_cases.py``): every outcome checked.

Each case of :data:`bad_input_cases.CASES` runs as a user meets it, one process each
in a scratch folder (``HYDRA_FULL_ERROR`` unset): ``hppo <command> ...``, or a short
Python program that loads a changed ``controller.json`` with :func:`hppo.deploy.load`
and steps it once.  One line per case::

    case | rc | first line of stderr | verdict

The verdict: ``clean error`` (exit 2, or the case's ``error_rc``, one line
``hppo <command>: error: ...``), ``ok``,
``clean stop`` (a signal: exit 128 + n, one line), or what went wrong: ``traceback``,
``internal error`` (exit 1, hppo's one line for a bug), ``silent-wrong`` (nonsense
accepted: exit 0, or a deployed input that is not finite or out of its limit),
``refused`` (a valid input refused), ``messy error`` (exit 2 but not one line, or
without the expected text), ``data loss`` (a folder the case must leave alone
changed), ``hang`` (over ``--timeout``).  A summary counts them; exit status 1 when
any case went wrong, else 0.  The fixtures (a tiny trained model, a two-job sweep, an
export) are made by the corpus's first cases.

Command (from the checkout root; several minutes: ~2 s a case, ~25 s a training)::

    .venv/bin/python benchmarks/bad_inputs.py           # every case
    .venv/bin/python benchmarks/bad_inputs.py --tiny    # a handful (the smoke test)
    .venv/bin/python benchmarks/bad_inputs.py --only deploy: --only fit:
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import _common
from _common import machine
from bad_input_cases import CASES, Case

HPPO = Path(sys.executable).with_name("hppo")
#: verdicts that are fine
GOOD = ("clean error", "ok", "clean stop")

#: the deploy case's program: argv = export folder, scratch folder, case JSON
DEPLOY = r"""
import json, math, shutil, sys
from pathlib import Path
import hppo.deploy
src, tmp, case = Path(sys.argv[1]), Path(sys.argv[2]), json.loads(sys.argv[3])
folder = tmp / "export"
shutil.copytree(src, folder)
path = folder / "controller.json"
if "whole" in case:
    path.write_text(case["whole"])
else:
    spec = json.loads(path.read_text())
    for key, value in case["set"].items():
        *parents, leaf = key.split(".")
        node = spec
        for p in parents:
            node = node[p]
        node[leaf] = value
    path.write_text(json.dumps(spec))
try:
    ctrl = hppo.deploy.load(folder, on_bad_measurement=case.get("mode", "raise"))
    u = ctrl.step(case["y"])
except hppo.deploy.DeployError as e:
    print("hppo.deploy: error: " + " ".join(str(e).split()), file=sys.stderr)
    sys.exit(2)
if not (isinstance(u, float) and math.isfinite(u) and abs(u) <= ctrl.input_limit):
    print(f"hppo.deploy: input {u!r} (limit {ctrl.input_limit!r})", file=sys.stderr)
    sys.exit(3)
print(f"u = {u!r}")
"""


def digest(folder: Path) -> str:
    """The names, sizes and contents of every file below ``folder`` (missing: '')."""
    if not folder.exists():
        return ""
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(folder)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


def fill(text: str, where: dict[str, str]) -> str:
    for k, v in where.items():
        text = text.replace("{" + k + "}", v)
    return text


def run_case(
    case: Case, where: dict[str, str], env: dict[str, str], cwd: Path, timeout: float
) -> tuple[int | None, str, str]:
    """Run one case: its exit status (None: timed out), stdout and stderr."""
    if case.deploy is not None:
        with tempfile.TemporaryDirectory(dir=cwd) as t:
            argv = [sys.executable, "-c", DEPLOY, where["export"], t, json.dumps(case.deploy)]
            return _run(argv, env, cwd, timeout, case)
    return _run([str(HPPO), *(fill(a, where) for a in case.argv)], env, cwd, timeout, case)


def _default_sigint() -> None:
    """A background job's children start with SIGINT ignored: a user's Ctrl-C is not."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _run(
    argv: list[str], env: dict[str, str], cwd: Path, timeout: float, case: Case
) -> tuple[int | None, str, str]:
    p = subprocess.Popen(argv, cwd=cwd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                         text=True, start_new_session=True,
                         preexec_fn=_default_sigint)  # fmt: skip
    try:
        if case.signal:
            try:
                p.wait(case.after)
            except subprocess.TimeoutExpired:
                p.send_signal(getattr(signal, case.signal))
        out, err = p.communicate(timeout=timeout)
        return p.returncode, out, err
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        return None, out, err


def verdict(case: Case, rc: int | None, out: str, err: str) -> str:
    """What the outcome says of the case (see the module's docstring)."""
    lines = [ln for ln in err.splitlines() if ln.strip()]
    if rc is None:
        return "hang"
    if "Traceback (most recent call last)" in err:
        return "traceback"
    if rc == 1 and "internal error" in err:
        return "internal error"
    one = len(lines) == 1 and lines[0].startswith(("hppo ", "hppo:", "hppo.deploy: error: ")) and (
        case.expect_text in lines[0])  # fmt: skip
    if case.deploy is not None and rc == 3:
        return "silent-wrong"
    if case.expect == "signal":
        want = 128 + int(getattr(signal, case.signal))
        said = "interrupted" in out + err  # the run says it was stopped, and how to resume
        return "clean stop" if rc == want and said else f"rc {rc} (want {want}), said: {said}"
    if rc == 0:
        if case.expect == "error":
            return "silent-wrong"
        return "ok" if case.expect_text in out else "ok, without the expected text"
    if rc == case.error_rc and case.expect in ("error", "either"):
        return "clean error" if one else "messy error"
    if rc == case.error_rc:
        return "refused"
    return f"rc {rc}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--tiny", action="store_true", help="the smoke run: a handful of cases")
    ap.add_argument("--only", action="append", default=None, metavar="TEXT",
                    help="only the cases whose name contains TEXT (repeatable; the fixtures "
                         "run when a case needs them)")  # fmt: skip
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds a case may take")
    ap.add_argument("--keep", default=None, help="run in this folder and keep it")
    _common.add_out_option(ap)
    args = ap.parse_args(argv)
    cases = [c for c in CASES if c.tiny] if args.tiny else list(CASES)
    if args.only:
        cases = [c for c in cases if any(t in c.name for t in args.only)]
    needs = {
        k
        for c in cases
        for a in (*c.argv, *c.guard)
        for k in ("run", "sweep", "export")
        if "{" + k + "}" in a
    } | ({"export"} if any(c.deploy for c in cases) else set())
    fixtures = [c for c in CASES if c.fixture in needs and c not in cases]
    cases = fixtures + [c for c in cases if c.fixture or c not in fixtures]
    env = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"}
    env["PYTHONWARNINGS"] = "ignore"  # a library's warning is not the case's outcome
    with tempfile.TemporaryDirectory(prefix="hppo_bad_inputs_") as scratch:
        tmp = Path(args.keep or scratch)
        tmp.mkdir(parents=True, exist_ok=True)
        where = {"tmp": str(tmp), "run": str(tmp / "run"), "sweep": str(tmp / "sweep"),
                 "export": str(tmp / "export")}  # fmt: skip
        results = []
        t_all = time.perf_counter()
        for case in cases:
            guards = {g: digest(Path(fill(g, where))) for g in case.guard}
            t0 = time.perf_counter()
            rc, out, err = run_case(case, where, env, tmp, args.timeout)
            wall = time.perf_counter() - t0
            v = verdict(case, rc, out, err)
            changed = [g for g in case.guard if digest(Path(fill(g, where))) != guards[g]]
            if changed:
                v = "data loss"
            lines = [ln for ln in err.splitlines() if ln.strip()]
            first = (lines[0] if lines else "")[:160]
            print(f"{case.name[:60]:60s} | {rc!s:>4} | {first} | {v}", flush=True)
            results.append({"case": case.name, "category": case.category, "expect": case.expect,
                            "rc": rc, "stderr": err[-2000:], "verdict": v,
                            "seconds": round(wall, 2)})  # fmt: skip
    counts = Counter(r["verdict"] for r in results)
    bad = [r for r in results if r["verdict"] not in GOOD]
    print(f"\n{len(results)} cases in {time.perf_counter() - t_all:.0f} s: "
          + ", ".join(f"{n} {v}" for v, n in counts.most_common()))  # fmt: skip
    for r in bad:
        print(f"  WRONG {r['case']}: {r['verdict']}")
    folder = Path(args.out or _common.RESULTS)
    folder.mkdir(parents=True, exist_ok=True)
    doc = {"benchmark": "bad_inputs", "args": vars(args), "machine": machine(),
           "counts": dict(counts), "cases": results}  # fmt: skip
    (folder / "bad_inputs.json").write_text(json.dumps(doc, indent=2, default=str))
    print(f"wrote {folder / 'bad_inputs.json'}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
