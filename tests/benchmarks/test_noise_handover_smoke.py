"""``benchmarks/noise_handover.py`` at its tiny size: it trains, evaluates, prints and writes."""

from __future__ import annotations

import importlib.util
import json
import re
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"


def test_noise_handover_at_tiny_size(tmp_path: Path, capsys: pytest.CaptureFixture[str],
                                     monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    monkeypatch.syspath_prepend(str(BENCH))  # the script imports _common from its folder
    spec = importlib.util.spec_from_file_location("hppo_bench_noise_handover",
                                                  BENCH / "noise_handover.py")  # fmt: skip
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    monkeypatch.setitem(sys.modules, spec.name, mod)
    spec.loader.exec_module(mod)
    assert mod.main(["--tiny", "--out", str(tmp_path)]) == 0
    text = capsys.readouterr().out
    assert re.search(r"^cores\s+figure\s+ours\s+baseline\s+ratio\s+bar\s+result\s*$", text, re.M)
    doc = json.loads((tmp_path / "noise_handover.json").read_text())
    assert doc["benchmark"] == "noise_handover" and doc["args"]["tiny"]
    figures = [r["figure"] for r in doc["rows"]]
    for s in ("1", "10"):
        assert f"{s}x encoder noise: hybrid success vs energy + SMC" in figures
        assert f"{s}x: linear elbow std, designed SMC vs the LQG floor" in figures
    points = doc["raw"]["points"]
    assert {(p["controller"], p["scale"]) for p in points} == {
        (c, s) for c in ("hybrid", "energy") for s in (1.0, 10.0)
    }
    for p in points:
        assert 0.0 <= p["success"] <= 1.0 and p["late_elbow_rms_deg"] >= 0.0
        # the designed SMC's elbow through the filter wanders more than the LQG optimum's,
        # and both ten times as far at 10x the noise
        assert p["linear_elbow_std_deg"] > p["floor_elbow_std_deg"] > 0.0
    by = {p["scale"]: p for p in points if p["controller"] == "energy"}
    assert by[10.0]["floor_elbow_std_deg"] == pytest.approx(10 * by[1.0]["floor_elbow_std_deg"],
                                                            rel=1e-3)  # fmt: skip
