"""``benchmarks/bad_inputs.py`` at its tiny size, and its verdicts on made-up outcomes.

The full corpus (every case, several minutes) is ``-m slow``.
"""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path
from types import ModuleType

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


@pytest.fixture(scope="module")
def bad() -> ModuleType:
    sys.path.insert(0, str(BENCH))
    try:
        spec = importlib.util.spec_from_file_location(
            "hppo_bench_bad_inputs", BENCH / "bad_inputs.py"
        )
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod
    finally:
        sys.path.remove(str(BENCH))


def test_the_corpus_is_large_and_named_once(bad: ModuleType) -> None:
    cases = bad.CASES
    names = [c.name for c in cases]
    assert len(cases) >= 150 and len(set(names)) == len(names)
    categories = {c.category for c in cases}
    assert {"data loss", "resume", "deploy", "silent", "newcomer", "typo", "sweep", "type",
            "numbers", "unknown", "path", "fit", "signal"} <= categories  # fmt: skip
    assert {c.expect for c in cases} <= {"error", "ok", "either", "signal"}


@pytest.mark.parametrize(
    ("expect", "rc", "err", "verdict"),
    [
        ("error", 2, "hppo train: error: total_steps must be >= 1\n", "clean error"),
        ("error", 0, "", "silent-wrong"),
        ("error", 2, "Traceback (most recent call last):\n  ...\nValueError: x\n", "traceback"),
        ("error", 1, "hppo train: internal error: KeyError: 'x' (a bug in hppo...)\n",
         "internal error"),
        ("error", 2, "usage: hppo report\nhppo report: error: x\n", "messy error"),
        ("ok", 2, "hppo evaluate: error: x\n", "refused"),
        ("ok", 0, "", "ok"),
        ("either", 2, "hppo evaluate: error: x\n", "clean error"),
        ("error", None, "", "hang"),
    ],
)  # fmt: skip
def test_verdicts(bad: ModuleType, expect: str, rc: int | None, err: str, verdict: str) -> None:
    case = bad.Case("x", "typo", ("train",), expect)
    assert bad.verdict(case, rc, "", err) == verdict


def test_a_deployed_nan_input_is_silent_wrong(bad: ModuleType) -> None:
    case = bad.Case("d", "deploy", deploy={"set": {}, "y": [0, 0, 0, 0]})
    assert bad.verdict(case, 3, "", "hppo.deploy: input nan (limit 20.0)\n") == "silent-wrong"


def test_the_tiny_run(bad: ModuleType, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = bad.main(["--tiny", "--out", str(tmp_path)])
    out = capsys.readouterr().out
    doc = json.loads((tmp_path / "bad_inputs.json").read_text())
    tiny = [c.name for c in bad.CASES if c.tiny]
    assert 3 <= len(tiny) <= 8 and [r["case"] for r in doc["cases"]] == tiny
    for r in doc["cases"]:
        assert r["verdict"] == "clean error" and r["rc"] == 2, r
        assert f"{r['case']}" in out and "| clean error" in out
    assert f"{len(tiny)} cases in" in out and code == 0


@pytest.mark.slow
def test_the_whole_corpus(bad: ModuleType, tmp_path: Path) -> None:
    """Every case (several minutes): no traceback, no silent-wrong, no data loss."""
    code = bad.main(["--out", str(tmp_path)])
    doc = json.loads((tmp_path / "bad_inputs.json").read_text())
    wrong = [(r["case"], r["verdict"]) for r in doc["cases"]
             if r["verdict"] not in bad.GOOD]  # fmt: skip
    assert code == 0 and not wrong, wrong
