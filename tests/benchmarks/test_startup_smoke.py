"""``benchmarks/startup.py`` at its tiny size: it runs, prints its table and writes its JSON."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def test_startup_benchmark_at_tiny_size(tmp_path: Path) -> None:
    r = subprocess.run(
        [sys.executable, str(ROOT / "benchmarks" / "startup.py"), "--tiny",
         "--out", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert r.returncode in (0, 1), r.stderr  # 1: a bar failed (a busy machine), not a crash
    assert "hppo linearize --help" in r.stdout and "<= 1 s" in r.stdout
    doc = json.loads((tmp_path / "startup.json").read_text())
    (row,) = doc["rows"]
    assert row["figure"] == "hppo linearize --help" and row["unit"] == "s"
    assert row["failed"] == "" and row["verdict"] in ("PASS", "FAIL")  # it ran as expected
    # one repeat each: on a busy machine `python -c pass` can take longer than the command
    assert 0 < row["baseline"] < 60 and 0 < row["ours"] < 60
    assert len(doc["raw"]["hppo linearize --help"]) == 1  # one repeat
