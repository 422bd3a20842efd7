"""The ``hppo`` command as a user runs it: subprocesses in a scratch folder."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest


def hppo(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    env = {**os.environ, "HYDRA_FULL_ERROR": ""}
    env.pop("HYDRA_FULL_ERROR")
    return subprocess.run(
        [sys.executable, "-m", "hppo.cli.main", *args],
        cwd=cwd, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip


def test_help_lists_commands(tmp_path: Path) -> None:
    r = hppo("--help", cwd=tmp_path)
    assert r.returncode == 0
    for cmd in ("train", "evaluate", "compare", "linearize", "report"):
        assert cmd in r.stdout


def test_linearize_writes_report_and_command(tmp_path: Path) -> None:
    r = hppo("linearize", "plant=acrobot", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert "controllability rank: 4 of 4" in r.stdout
    assert "unstable" in r.stdout  # the paper's acrobot law as printed
    (run,) = (tmp_path / "outputs" / "linearize").iterdir()
    report = json.loads((run / "linearize.json").read_text())
    assert report["controllability_rank"] == 4
    assert report["summary"]["smc_paper_stable"] is False
    assert report["summary"]["smc_designed_stable"] is True
    est = report["estimator"]
    assert est["measured_channels"] == ["theta1", "theta2"] and est["estimator_stable"]
    assert all(q["stable"] and q["separation_holds"] for q in est["lqg"].values())
    assert "LQG with lqr" in r.stdout and "hand-over region e'Pe < " in r.stdout
    assert report["switch_region"]["samples"] == 200
    assert (run / "command.txt").read_text().strip() == "hppo linearize plant=acrobot"
    assert (run / ".hydra" / "config.yaml").exists()


def test_runs_never_overwrite(tmp_path: Path) -> None:
    for _ in range(2):  # a small boundary sample: the folders are what is checked
        assert hppo("linearize", "region_samples=4", cwd=tmp_path).returncode == 0
    assert len(list((tmp_path / "outputs" / "linearize").iterdir())) == 2


@pytest.mark.parametrize(
    ("args", "pattern"),
    [
        (["linearize", "plant=pendulum"], "unknown plant 'pendulum'; choose one of acrobot, cart"),
        (["linearize", "plant.cart_mas=2"], "unknown key 'plant.cart_mas'; did you mean 'cart_m"),
        (["linearize", "plant.pole_mass=-1"], "pole_mass must be finite and > 0"),
        (["linearize", "plant.dt=0"], "dt must be > 0"),
        (["linearize", "plant.input_limit=0"], "input_limit must be > 0"),
        (["linearize", "plant.dt=abc"], "plant.dt='abc': plant.dt must be a number"),
        (["evaluate", "episodes=abc"], "episodes='abc': episodes must be a whole number"),
        (["evaluate", "plots=maybe"], "plots='maybe': plots must be true or false"),
        (["frobnicate"], "unknown command 'frobnicate'; choose one of"),
        (["Train"], "unknown command 'Train'; did you mean 'train'?"),
        (["evalute"], "unknown command 'evalute'; did you mean 'evaluate'?"),
        (["train", "--plant", "acrobot"], "'--plant' is not a flag: settings are key=value; "
                                          "did you mean plant=acrobot?"),
        (["evaluate", "--episodes=3"], "did you mean episodes=3?"),
        (["evaluate", "-m", "task=balance", "controller=lqr,smcc"],
         "-m controller=smcc (a value of the sweep): unknown controller 'smcc'; choose one of"),
        (["train", "+foo=1"], "+foo: hppo train has no key 'foo', so nothing would read it"),
        (["evaluate", "+objective.bar=1"], "+objective.bar: objective has no key 'bar'"),
        (["evaluate", "hydra.run.dir=" + "a" * 300], "hydra.run.dir: a folder name of 300 bytes"),
        (["evaluate", "-m", "task=balance", "episodes=2,abc"],
         "-m episodes=abc (a value of the sweep): "),
        (["report", "nowhere"], "hppo report: error: nowhere is not a folder"),
        (["report", ".", "--window", "0"], "hppo report: error: --window must be >= 1, got 0"),
        (["report"], "hppo report: error: the following arguments are required: sweep"),
        (["report", ".", "--out", "/proc/hppo_x"], "--out /proc/hppo_x cannot be made (No such "
                                                  "file or directory): choose a folder you can"),
        (["report", ".", "--windw", "3"], "unrecognized arguments: --windw 3; did you mean "
                                          "--window?"),
        (["evaluate", "plots=2"], "plots=2: plots must be true or false"),
        (["evaluate", "-m", "seed=0,1", "--cfg", "job"],
         "--cfg and --multirun together: give one of --run, --multirun, --cfg, --info, "
         "--shell-completion (--cfg prints one job's config: drop -m to see it)"),
        (["export", "model=x", "controller.balancer.Q=[1,1,1,1]"],
         "unknown key 'controller.balancer'; a switched controller's: give controller=hybrid or "
         "controller=energy first"),
        (["compare", "experiment=realaigym_performance"],
         "experiment=realaigym_performance sets 'action_repeat', which hppo compare does not "
         "read: the option is for hppo train"),
        (["evaluate", "-m", "seed=range(0,-3)"], "the sweep has no values, so no job would run"),
        (["evaluate", "-m", "task=balance", "controller=lqr", "plant.pole_mass=1,-1"],
         "-m plant.pole_mass=-1 (a value of the sweep): plant: CartPoleParams.pole_mass must"),
        # a key below a section the run's disturbance leaves null: OmegaConf's own line
        # named neither ("Unexpected type for root: NoneType"); {} was a silent no-op
        (["train", "disturbance.pulses.horizon=10"],
         "disturbance.pulses is null in this run's disturbance (disturbance=robust); add it "
         "first, then set its keys: +disturbance@disturbance.pulses=pulses "
         "disturbance.pulses.horizon=10"),
        # added as advised, a misspelt key of it: the key's line, not the advice again
        (["train", "plant=pendubot", "+disturbance@disturbance.pulses=pulses",
          "disturbance.pulses.horizn=10"],
         "unknown key 'disturbance.pulses.horizn'; did you mean 'horizon'?"),
        (["evaluate", "disturbance=robust", "disturbance.pulses={}"],
         "disturbance.pulses={}: disturbance.pulses is null in this run's disturbance "
         "(disturbance=robust); add it with +disturbance@disturbance.pulses=pulses"),
        (["evaluate", "-m", "disturbance=robust", "disturbance.impulse.start=0.5",
          "episodes=1,2"], "+disturbance@disturbance.impulse=impulse"),
        (["compare", "plant.pole_mass=2"], "plant.pole_mass=2: plant is null here, so it has "
         "no 'pole_mass' to set; choose one first: plant=acrobot|cartpole"),
        # Hydra's traceback otherwise (it composes the fixed settings before the choices)
        (["compare", "-m", "plant=acrobot,cartpole", "plant.input_limit=5"],
         "plant.input_limit=5: plant is null until the sweep chooses it"),
        (["evaluate", "-m", "disturbance=robust,combined", "disturbance.impulse.start=0.5"],
         "disturbance.impulse is null in this run's disturbance (disturbance=robust)"),
    ],
)  # fmt: skip
def test_bad_input_is_one_clear_line(tmp_path: Path, args: list[str], pattern: str,
                                     hppo_main: Any,
                                     monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    """In this process (``main``, as the console script calls it); a few in a subprocess too,
    below: what reaches stderr of the real command."""
    monkeypatch.delenv("HYDRA_FULL_ERROR", raising=False)
    code, lines = hppo_main(args, tmp_path)
    _one_clear_line(tmp_path, code, "\n".join(lines), pattern)


SUBPROCESS_CASES = [
    (["frobnicate"], "unknown command 'frobnicate'; choose one of"),
    (["train", "--plant", "acrobot"], "did you mean plant=acrobot?"),
    (["evaluate", "-m", "task=balance", "episodes=2,abc"], "-m episodes=abc (a value of the "),
    (["report", ".", "--window", "0"], "hppo report: error: --window must be >= 1, got 0"),
    (["train", "disturbance.pulses.horizon=10"], "+disturbance@disturbance.pulses=pulses"),
]


@pytest.mark.parametrize(("args", "pattern"), SUBPROCESS_CASES)
def test_bad_input_is_one_clear_line_on_the_real_stderr(tmp_path: Path, args: list[str],
                                                        pattern: str) -> None:  # fmt: skip
    r = hppo(*args, cwd=tmp_path)
    _one_clear_line(tmp_path, r.returncode, r.stderr, pattern)


def _one_clear_line(tmp_path: Path, code: object, err: str, pattern: str) -> None:
    assert code == 2
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert pattern in lines[0]
    assert "Traceback" not in err
    assert not (tmp_path / "outputs").exists() or not any((tmp_path / "outputs").rglob("*.yaml"))


def test_the_null_section_s_advice_composes_and_sets_it() -> None:
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    cfg = compose("train", ["plant=pendubot", "+disturbance@disturbance.pulses=pulses",
                            "disturbance.pulses.horizon=10"])  # fmt: skip
    assert cfg.disturbance.name == "combined" and cfg.disturbance.pulses.horizon == 10
    assert cfg.disturbance.sensor_noise is not None  # the rest of the mix kept


def test_a_sweep_ends_saying_where_its_results_are(tmp_path: Path) -> None:
    r = hppo("evaluate", "-m", "task=balance", "controller=lqr,smc", "episodes=2", "plots=false",
             "hydra.sweep.dir=sweep", cwd=tmp_path)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip().splitlines()[-1] == (
        "2 sweep jobs in sweep; their tables and figures side by side: hppo report sweep"
    )
    assert (tmp_path / "sweep" / "1" / "episodes.csv").is_file()


@pytest.mark.parametrize(
    ("sig", "code"), [("SIGTERM", 143), pytest.param("SIGINT", 130, marks=pytest.mark.slow)]
)
def test_a_signal_during_training_checkpoints_and_says_so(
    tmp_path: Path, sig: str, code: int
) -> None:
    """SIGTERM (SLURM, submitit, `timeout`) is handled like Ctrl-C: checkpoint, summary, exit."""
    import signal
    import time

    run = tmp_path / "run"
    cmd = [sys.executable, "-m", "hppo.cli.main", "train", "plant=cartpole", "task=balance",
           "disturbance=none", "estimator=none", "controller=ppo", "total_steps=10000000",
           "eval_every=0", "eval_episodes=0", "checkpoint_every=0", "progress=false",
           f"hydra.run.dir={run}"]  # fmt: skip

    # a background job's children start with SIGINT ignored (then Python installs no
    # KeyboardInterrupt handler); give the child the default, as a terminal's Ctrl-C finds it
    def default_sigint() -> None:
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=default_sigint)  # fmt: skip
    try:
        curve = run / "learning_curve.csv"
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (not curve.is_file() or curve.stat().st_size < 200):
            time.sleep(0.2)  # wait until training runs (episodes in the curve)
        proc.send_signal(getattr(signal, sig))
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == code, err[-2000:]
    summary = json.loads((run / "train_summary.json").read_text())
    assert summary["interrupted"] and summary["interrupted_by"] == sig
    assert (Path(summary["checkpoint"]) / "policy.pt").is_file() and (run / "policy.pt").is_file()
    assert f"interrupted ({sig})" in out and f"resume={run}" in out
