"""Every benchmark script at smoke size, so none breaks unnoticed.

Each script's ``main(argv)`` runs in this process (imported from ``benchmarks/``,
so the interpreter start-up and the imports are paid once), with tiny arguments
and ``--out`` a temporary folder.  A test checks what the script reports: its
table printed with the expected figures, its JSON written with the expected
keys and rows, and the exit status a bar's verdict (0 or 1), never a crash.
The figures themselves mean nothing at this size.  ``compare_quick.py`` runs
``hppo compare`` as a subprocess, as it measures it, at a toy size.
(``startup.py`` has its own smoke test.)
"""

from __future__ import annotations

import importlib.util
import json
import os
import re
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

BENCH = Path(__file__).resolve().parents[2] / "benchmarks"
HEAD = re.compile(r"^cores\s+figure\s+ours\s+baseline\s+ratio\s+bar\s+result\s*$", re.M)
ROW_KEYS = {"figure", "ours", "baseline", "bar", "higher_is_better", "unit", "ratio", "verdict"}


@pytest.fixture(scope="module", autouse=True)
def _bench_path() -> Iterator[None]:
    """The scripts import ``_common`` (and ``time_to_solve``) from their folder."""
    saved = list(sys.path)
    yield
    sys.path[:] = saved


def script(name: str) -> ModuleType:
    """``benchmarks/<name>.py`` as a module (loaded once)."""
    key = f"hppo_bench_{name}"
    if key not in sys.modules:
        spec = importlib.util.spec_from_file_location(key, BENCH / f"{name}.py")
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        sys.modules[key] = mod
        spec.loader.exec_module(mod)
    return sys.modules[key]


Run = Callable[..., tuple[int, str, dict[str, Any]]]


@pytest.fixture
def run(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> Run:
    """``run(script, result_name, *argv)``: exit status, stdout and the JSON written."""

    def go(name: str, result: str, *argv: str) -> tuple[int, str, dict[str, Any]]:
        out = tmp_path / "results"
        rc = script(name).main([*argv, "--out", str(out)])
        text = capsys.readouterr().out
        assert rc in (0, 1), f"{name} exited {rc}"
        assert HEAD.search(text), text[-2000:]
        assert f"wrote {out / result}.json" in text
        doc = json.loads((out / f"{result}.json").read_text())
        assert doc["benchmark"] == result and doc["machine"]["cpu_count"] == os.cpu_count()
        assert doc["args"]["out"] == str(out)
        for row in doc["rows"]:
            assert ROW_KEYS <= set(row), row
            assert row["verdict"] in ("PASS", "FAIL", "-")
            assert (row["verdict"] == "-") == (row["bar"] is None)
        # the exit status is the verdict of the rows with a bar
        barred = [r["verdict"] for r in doc["rows"] if r["bar"] is not None]
        if barred and name != "acrobot_hybrid":
            assert rc == (0 if all(v == "PASS" for v in barred) else 1)
        return rc, text, doc

    return go


def figures(doc: dict[str, Any]) -> list[str]:
    return [r["figure"] for r in doc["rows"]]


def printed(text: str, doc: dict[str, Any]) -> None:
    """Every row of the JSON is a line of the printed table, with its verdict."""
    lines = text.splitlines()
    for r in doc["rows"]:
        label = r["figure"] + (f" [{r['unit']}]" if r["unit"] else "")
        hit = [ln for ln in lines if label in ln and ln.rstrip().endswith(r["verdict"])]
        assert hit, (label, text[-2000:])


# ---------------------------------------------------------------- no input needed


def test_env_throughput(run: Run) -> None:
    _, text, doc = run("env_throughput", "env_throughput", "--repeats", "1", "--copies", "64",
                        "--env-steps", "640", "--min-vec-steps", "5", "--no-reference")  # fmt: skip
    assert figures(doc) == ["cartpole balance n=64", "acrobot swingup_balance n=64"]
    assert all(r["bar"] == 20.0 and r["ours"] > 0 and r["baseline"] > 0 for r in doc["rows"])
    assert set(doc["raw"]) == {"cartpole/balance/n=64", "acrobot/swingup_balance/n=64"}
    assert all(len(v["ours"]) == len(v["gym"]) == 1 for v in doc["raw"].values())
    printed(text, doc)


def test_ppo_throughput(run: Run) -> None:
    _, text, doc = run("ppo_throughput", "ppo_throughput_balance", "--repeats", "1",
                        "--ppo", "balance", "--steps", "128", "--n-envs", "4")  # fmt: skip
    assert figures(doc) == [
        "PPO frames/s, cartpole balance discrete n=4 ppo=balance update=compiled",
        "rollout collection frames/s",
        "PPO update share of wall time",
    ]
    assert doc["rows"][0]["bar"] == 2.0
    for kind in ("ours", "dummy"):
        (s,) = doc["raw"][kind]
        assert s["frames"] == 128 and s["fps"] > 0 and 0 < s["update_share"] < 1
    printed(text, doc)


def test_record_passing(run: Run) -> None:
    _, text, doc = run("record_passing", "record_passing", "--repeats", "2", "--calls", "50",
                        "--copies", "4")  # fmt: skip
    (row,) = doc["rows"]
    assert row["figure"].startswith("advance_restart call, n=4") and row["bar"] == 1.0
    assert len(doc["raw"]["plain"]) == len(doc["raw"]["named"]) == 2
    printed(text, doc)


def test_time_to_solve_runs_ours_on_the_gym_balance_task(run: Run) -> None:
    """train's robust defaults are overridden: before, ours raised ConfigError here."""
    rc, text, doc = run("time_to_solve", "time_to_solve", "--seeds", "1", "--budget", "256",
                        "--presets", "balance")  # fmt: skip
    assert figures(doc) == [
        "ppo=balance: median wall time to solve",
        "ppo=balance: median env steps to solve",
    ]
    (ours,) = doc["raw"]["balance"]
    (zoo,) = doc["raw"]["zoo"]
    for o in ("disturbance=none", "estimator=none", "eval_scenarios=[]", "action_repeat=1",
              "stop_metric=eval/mean_return", "stop_at=475.0", "eval_episodes=10"):  # fmt: skip
        assert o in ours["overrides"]
    assert ours["num_timesteps"] >= 256 and zoo["num_timesteps"] >= 256
    assert not ours["solved"] and rc == 1  # 256 steps solve nothing: inf, FAIL
    printed(text, doc)


def test_acrobot_hybrid(run: Run) -> None:
    rc, text, doc = run("acrobot_hybrid", "acrobot_hybrid", "--seeds", "1",
                        "--budget-steps", "128", "--eval-every", "64", "--eval-episodes", "1",
                        "--budget-seconds", "120", "--override", "experiment.n_envs=4",
                        "--override", "ppo.rollout_batch=64", "--override",
                        "ppo.batch_size=64")  # fmt: skip
    assert figures(doc) == [
        "wall time to >= 95% eval success",
        "env steps to >= 95% eval success",
        "best eval success rate",
        "training steps/s (hybrid env)",
    ]
    (r,) = doc["raw"]
    assert r["num_timesteps"] == 128 and r["history"]  # it evaluated
    assert {"eval/success_rate", "env_steps"} <= set(r["history"][0])
    assert rc == (0 if r["reached"] else 1)
    printed(text, doc)


def test_robust_training(run: Run) -> None:
    _, text, doc = run("robust_training", "robust_training", "--tiny", "--released", "none")
    rows = doc["rows"]
    assert rows[0]["figure"] == "PPO steps/s vs the Python reference path of this checkout"
    assert all(r["bar"] is None for r in rows)  # the bar is against the release, skipped here
    assert figures(doc)[1:] == [
        "PPO steps/s vs SB3 on DummyVecEnv(gymnasium.make)",
        "rollout steps/s vs the Python reference path",
        "rollout steps/s vs SB3 DummyVecEnv",
        "update share of wall time vs SB3 DummyVecEnv",
        "control periods/s vs SB3 DummyVecEnv",
    ]
    raw = doc["raw"]
    cfg = raw["config"]
    assert (cfg["plant"], cfg["controller"], cfg["disturbance"], cfg["estimator"]) == (
        "acrobot", "hybrid", "robust", "kalman",
    )  # fmt: skip
    assert set(raw["samples"]) == set(raw["warmup"]) == {"ours", "today", "sb3"}
    (ours,), (today,), (sb3,) = (raw["samples"][k] for k in ("ours", "today", "sb3"))
    assert ours["env"] == today["env"] == "HybridVecEnv" and sb3["env"] == "DummyVecEnv"
    assert ours["compiled_control"] and not today["compiled_control"]
    assert ours["update"] == cfg["ppo"]["update"] and today["update"] == "torch"
    assert ours["periods_per_step"] == cfg["action_repeat"] and sb3["periods_per_step"] == 1
    for s in (ours, today, sb3):
        assert s["steps"] == cfg["steps"] == 4 * cfg["n_envs"] and s["steps_per_s"] > 0
    printed(text, doc)


@pytest.mark.slow
def test_robust_training_against_the_release(run: Run) -> None:
    """The released path: a snapshot of the issue's main, run in its own process (slow: its
    numba kernels compile once, in the snapshot)."""
    _, text, doc = run("robust_training", "robust_training", "--tiny")
    row = doc["rows"][0]
    assert row["figure"].startswith("PPO steps/s vs today's path as released (ffc4832)")
    assert row["bar"] == 8.0 and row["baseline"] > 0
    released = doc["raw"]["samples"]["released"][0]
    assert released["update"] == "torch" and released["env"] == "HybridVecEnv"
    assert not released["compiled_control"]
    printed(text, doc)


# ------------------------------------------------------ a briefly trained hybrid


@pytest.fixture(scope="module")
def hybrid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """A hybrid trained for one small rollout on RealAIGym's acrobot (the robustness
    protocol's plant), and its ``hppo export``: (run folder, export folder)."""
    from hppo.cli.main import main
    from hppo.commands.train import run_train
    from hppo.config.compose import compose

    root = tmp_path_factory.mktemp("hybrid")
    ov = ["plant=acrobot", "plant.preset=realaigym", "controller=hybrid", "total_steps=64",
          "experiment.n_envs=4", "ppo.rollout_batch=64", "ppo.batch_size=64", "eval_every=0",
          "eval_episodes=0", "checkpoint_every=0", "progress=false"]  # fmt: skip
    run_train(compose("train", ov), root / "run")
    assert main(["export", f"model={root / 'run'}", f"hydra.run.dir={root / 'export'}"]) == 0
    return root / "run", root / "export"


def test_deploy_latency(run: Run, hybrid: tuple[Path, Path]) -> None:
    _, text, doc = run("deploy_latency", "deploy_latency", "--export", str(hybrid[1]),
                        "--seconds", "0.2")  # fmt: skip
    assert figures(doc) == [
        "deploy step, median",
        "deploy step, 99th percentile",
        "deploy median vs the budget",
        "deploy 99th percentile vs the control period",
    ]
    assert doc["rows"][3]["baseline"] == pytest.approx(2000.0)  # realaigym: dt 0.002 s
    assert len(doc["raw"]["deploy_us"]) == len(doc["raw"]["in_process_us"]) == 99
    assert "hybrid on acrobot (realaigym)" in text
    printed(text, doc)


def test_robustness_speed(run: Run, hybrid: tuple[Path, Path]) -> None:
    _, text, doc = run("robustness_speed", "robustness_speed", "--tiny", "--repeats", "1",
                        "--sample", "1", "--model", str(hybrid[0]))  # fmt: skip
    names = figures(doc)
    assert names[0::2] == [f"{c}: protocol, batched vs one run at a time"
                           for c in ("energy", "hybrid")]  # fmt: skip
    assert all(n.endswith(" s budget") for n in names[1::2])
    assert set(doc["raw"]) == {"energy", "hybrid"}
    assert "protocol wall time (29 runs of 0.1 s, dt 0.002 s)" in text
    printed(text, doc)


# ------------------------------------------------------------- a subprocess


#: ``hppo compare`` at toy size: cart-pole, one seed, one episode, no figures but the report's
TINY_COMPARE = [
    "plant=cartpole", "seeds=1", "episodes=1", "workers=1", "scenarios=[none]",
    "compare.cartpole.convergence.total_steps=128",
    "compare.cartpole.convergence.ppo_total_steps=128", "compare.cartpole.convergence.n_envs=4",
    "compare.cartpole.main.total_steps=256", "compare.cartpole.main.ppo_total_steps=256",
    "compare.cartpole.main.n_envs=4", "compare.cartpole.main.eval_every=0",
    "compare.cartpole.main.eval_episodes=1", "compare.cartpole.main.stop_at=null",
    "gif=false", "noise_episodes=0", "experiment.trajectories=1",
]  # fmt: skip


def test_compare_quick(run: Run, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MPLBACKEND", "Agg")  # the script sets it in this process otherwise
    rc, text, doc = run("compare_quick", "compare_quick", "--repeats", "1", *TINY_COMPARE)
    work = Path(doc["raw"]["workdirs"][0])  # the script's own temporary folder
    try:
        _check_compare(rc, text, doc, work)
    finally:
        shutil.rmtree(work, ignore_errors=True)


def _check_compare(rc: int, text: str, doc: dict[str, Any], work: Path) -> None:
    assert rc == 0  # no bar
    assert figures(doc) == [
        "hppo compare wall time",
        "hppo compare peak RSS, all processes summed",
        "hppo compare peak RSS, largest process",
    ]
    (c,) = doc["raw"]["compare"]
    assert c["rc"] == 0 and "written to" in c["stdout"] and c["wall"] > 0
    assert c["tree_peak_kib"] > 0 and c["maxrss_kib"] > 0
    (b,) = doc["raw"]["baseline"]
    assert b["rc"] == 0 and "hppo" in b["stdout"]
    runs = list((work / "outputs" / "compare").iterdir())
    assert len(runs) == 1 and (runs[0] / "table1.csv").is_file()
    printed(text, doc)


def test_update_equivalence(run: Run) -> None:
    """Two seeds of each update on one task at a toy budget (one process: --jobs 1 in a
    spawned worker), every run evaluated afresh, the tests' statistics in the table."""
    tiny = ["total_steps=128", "eval_every=128", "eval_episodes=1", "experiment.n_envs=4",
            "ppo.rollout_batch=128", "ppo.batch_size=64", "ppo.n_epochs=1", "task.duration=2",
            "task.hold_window=1"]  # fmt: skip
    argv = ["--seeds", "2", "--tasks", "cartpole_swingup", "--jobs", "1", "--fresh", "2",
            "--boot", "50", *[a for o in tiny for a in ("--override", o)]]  # fmt: skip
    _, text, doc = run("update_equivalence", "update_equivalence", *argv)
    runs = doc["raw"]["runs"]
    assert sorted((r["update"], r["seed"]) for r in runs) == [
        ("compiled", 0), ("compiled", 1), ("torch", 0), ("torch", 1)]  # fmt: skip
    for r in runs:
        assert r["steps"] == r["budget"] == 128 and 0 <= r["fresh_success"] <= 1
        assert set(r["fresh_by_scenario"]) == {"none", "random_init", "param_mismatch",
                                               "sensor_noise"}  # fmt: skip
    stats = doc["raw"]["stats"]
    assert set(stats) == {"cartpole_swingup/steps_to_threshold", "cartpole_swingup/fresh_success"}
    for s in stats.values():
        assert 0 <= s["p_mannwhitney"] <= 1 and s["ci_lo"] <= s["diff"] <= s["ci_hi"]
    assert [r["figure"].split(" (")[0] for r in doc["rows"]] == [
        "cartpole_swingup steps_to_threshold", "cartpole_swingup fresh_success"]  # fmt: skip
    printed(text, doc)


def test_train_defaults(run: Run) -> None:
    """Two variants of a toy cart-pole training on one validation seed, evaluated afresh;
    seed 0 (the command as typed) is refused."""
    tiny = ["total_steps=128", "eval_every=128", "eval_episodes=1", "experiment.n_envs=4",
            "ppo.rollout_batch=128", "ppo.batch_size=64", "ppo.n_epochs=1", "task.duration=2",
            "task.hold_window=1"]  # fmt: skip
    argv = ["--seeds", "101", "--variants", "default", "--variant", "confirm=stop_confirm=1",
            "--base", "plant=cartpole", "controller=ppo", "--jobs", "1", "--fresh", "1",
            *[a for o in tiny for a in ("--override", o)]]  # fmt: skip
    _, text, doc = run("train_defaults", "train_defaults", *argv)
    runs = doc["raw"]["runs"]
    assert sorted(r["variant"] for r in runs) == ["confirm", "default"]
    assert all(r["seed"] == 101 and r["steps"] == 128 for r in runs)
    assert set(doc["raw"]["summary"]) == {"default", "confirm"}
    assert [r["figure"].split(":")[0] for r in doc["rows"]] == ["default", "confirm"]
    printed(text, doc)
    with pytest.raises(SystemExit):
        script("train_defaults").main(["--seeds", "0"])


def test_realaigym_choices(run: Run) -> None:
    """Energy at smoke size: the incumbent gains and one random set, then two switch levels
    at the chosen gains, each scored on the validation split; the choice is the incumbent
    unless the best leads it by more than two paired standard errors."""
    rc, text, doc = run("realaigym_choices", "realaigym_choices", "--tiny")
    assert rc == 0
    assert [f.split(":")[0] for f in figures(doc)] == ["energy gains", "energy switch levels"]
    raw = doc["raw"]
    assert raw["protocol"]["split"] == "validation"
    for name in ("energy gains", "energy switch levels"):
        cands = raw[name]["candidates"]
        assert len(cands) >= 2 and all("overall" in c["scores"] for c in cands)
        assert sum("(incumbent)" in c["label"] for c in cands) == 1
        scores = [c["scores"]["overall"] for c in cands]
        inc = next(c for c in cands if "(incumbent)" in c["label"])
        assert inc["paired"] == [0.0, 0.0]  # the incumbent against itself
        for c in cands:  # each paired difference is the difference of the overall scores
            gap = c["scores"]["overall"] - inc["scores"]["overall"]
            assert c["paired"][0] == pytest.approx(gap, abs=1e-12)
        # the best (of equal ones the first: latched levels first) if it leads by the margin
        best = cands[scores.index(max(scores))]
        diff, se = best["paired"]
        lead = diff > 0 and diff > raw[name]["margin"] * se
        assert raw[name]["chosen"] == (best if lead else inc)["label"]
    gains, levels = raw["energy gains"]["candidates"], raw["energy switch levels"]["candidates"]
    assert gains[0]["label"] == "gains (incumbent)" and gains[0]["overrides"] == []
    assert all(o.startswith("++controller.gains.") for o in gains[1]["overrides"])
    chosen_gains = next(g for g in gains if g["label"] == raw["energy gains"]["chosen"])
    for c in levels:  # each level candidate at the chosen gains
        assert c["overrides"][: len(chosen_gains["overrides"])] == chosen_gains["overrides"]
    latched = [c["label"].split()[1] == "release_c=inf" for c in levels]
    assert latched == sorted(latched, reverse=True)  # latched ones first
    assert "chosen: " in text
    printed(text, doc)


def test_raw_rate_noise(run: Run) -> None:
    """The linear prediction of the velocity-noise levels passed: the hybrid's SMC against
    LQR, and the search's best damped gain, never below the SMC's it starts from."""
    rc, text, doc = run("raw_rate_noise", "raw_rate_noise", "--tiny")
    assert rc == 0
    assert figures(doc) == [
        "acrobot levels passed of 21: hybrid's SMC vs LQR",
        "acrobot levels passed of 21: best damped static gain vs hybrid's SMC",
    ]
    smc, best = doc["rows"][0], doc["rows"][1]
    assert 0 < smc["ours"] <= 21 and 0 < smc["baseline"] <= 21
    assert best["baseline"] == smc["ours"] and best["ours"] >= best["baseline"]
    assert len(doc["raw"]["levels"]) == 21 and len(doc["raw"]["best_gain"]) == 4
    printed(text, doc)
