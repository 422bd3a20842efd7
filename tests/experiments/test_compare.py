"""``hppo compare`` end to end at toy size: files, tables, model reuse, same bytes."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pandas as pd

TINY = [
    "plant=cartpole", "seeds=1", "episodes=2", "workers=1", "scenarios=[none,impulse]",
    "compare.cartpole.convergence.total_steps=512", "compare.cartpole.convergence.n_envs=4",
    "compare.cartpole.main.total_steps=512", "compare.cartpole.main.n_envs=4",
    "gif_seconds=0.5",
]  # fmt: skip


def _compare(cwd: Path, *extra: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "hppo.cli.main", "compare", *TINY, *extra],
        cwd=cwd, capture_output=True, text=True, timeout=600, env=dict(os.environ),
    )  # fmt: skip


def test_compare_writes_tables_figures_report_and_reuses_models(tmp_path: Path) -> None:
    first = _compare(tmp_path)
    assert first.returncode == 0, first.stderr[-3000:]
    assert "training 4 models" in first.stdout
    runs = sorted((tmp_path / "outputs" / "compare").iterdir())
    run = runs[0]
    for name in ("table1.csv", "table1.md", "table1.tex", "episodes.csv", "report.md",
                 "cartpole_learning_curves.png", "cartpole_trajectories.png",
                 "cartpole_push_response.png", "cartpole_hybrid_swingup.gif"):  # fmt: skip
        assert (run / name).is_file(), name
    table = pd.read_csv(run / "table1.csv", dtype=str)
    assert {"PPO", "PPO: paper", "SMC (as printed)", "Hybrid PPO-SMC", "LQR"} <= set(table)
    row = table[(table.metric == "rms_angle_error_deg") & (table.scenario == "none")].iloc[0]
    assert row["PPO: paper"] == "0.8" and "[" in row["LQR"]  # mean [95 % CI]
    episodes = pd.read_csv(run / "episodes.csv")
    # 6 controllers x 2 scenarios x 1 seed x 2 episodes
    assert len(episodes) == 24
    assert set(episodes.controller) == {"ppo", "smc_paper", "smc", "hybrid", "lqr", "energy"}
    report = (run / "report.md").read_text()
    assert "Table 1" in report and "![cartpole_trajectories.png]" in report

    second = _compare(tmp_path)  # same config: models come from the cache
    assert second.returncode == 0, second.stderr[-3000:]
    assert "all models found in the cache" in second.stdout
    run2 = sorted((tmp_path / "outputs" / "compare").iterdir())[1]
    for name in ("table1.csv", "episodes.csv"):
        assert (run / name).read_bytes() == (run2 / name).read_bytes(), name


def test_compare_rejects_bad_scenarios(tmp_path: Path) -> None:
    r = _compare(tmp_path, "scenarios=[none,wind]")
    assert r.returncode == 2
    assert "compare.scenarios" in r.stderr and "Traceback" not in r.stderr
