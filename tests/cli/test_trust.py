"""Runs that survive signals and preemption, resume as they were, and never overwrite a run.

Real subprocesses of ``hppo``, real signals, real folders.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

HPPO = [sys.executable, "-m", "hppo.cli.main"]
#: a short cart-pole balance PPO run: 2048-step rollouts (16 envs x 128)
TRAIN = ["plant=cartpole", "task=balance", "disturbance=none", "estimator=none",
         "controller=ppo", "eval_every=0", "eval_episodes=0", "progress=false"]  # fmt: skip


def _default_sigint() -> None:
    # a background job's children start with SIGINT ignored: give the child the default
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _hppo(cwd: Path, *args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*HPPO, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout)  # fmt: skip


def _start(cwd: Path, *args: str) -> subprocess.Popen[str]:
    return subprocess.Popen([*HPPO, *args], cwd=cwd, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)  # fmt: skip


def _wait_for(path: Path, size: int = 200, timeout: float = 180) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and (not path.is_file() or path.stat().st_size < size):
        time.sleep(0.1)
    assert path.is_file(), f"{path} never appeared"


def _finish(proc: subprocess.Popen[str], timeout: float = 300) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def _summary(run: Path) -> dict:  # type: ignore[type-arg]
    return json.loads((run / "train_summary.json").read_text())  # type: ignore[no-any-return]


def _one_line_error(res: subprocess.CompletedProcess[str], *words: str) -> None:
    assert res.returncode == 2, res.stderr[-2000:]
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    for w in words:
        assert w in res.stderr, res.stderr


def _in_process(capsys: pytest.CaptureFixture[str], *args: str) -> subprocess.CompletedProcess[str]:
    """``hppo <args>`` in this process (the refusals come before any work: no subprocess)."""
    from hppo.cli.main import main

    code = main(list(args))
    out, err = capsys.readouterr()
    return subprocess.CompletedProcess(list(args), code, out, err)


def _snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.read_bytes())
            for p in sorted(folder.rglob("*")) if p.is_file()}  # fmt: skip


@pytest.mark.slow
def test_sigterm_at_a_random_moment_then_resume_alone_reaches_the_same_total(
    tmp_path: Path,
) -> None:
    """SIGTERM mid-training, then ``hppo train resume=<run>`` with nothing else typed."""
    # (a budget the compiled loop still needs seconds for: the signal lands mid-training)
    budget = ["total_steps=300000", *TRAIN]
    full = _hppo(tmp_path, "train", *budget, "hydra.run.dir=full")
    assert full.returncode == 0, full.stderr[-2000:]
    uninterrupted = _summary(tmp_path / "full")["num_timesteps"]

    proc = _start(tmp_path, "train", *budget, "hydra.run.dir=cut")
    _wait_for(tmp_path / "cut" / "learning_curve.csv")  # training runs
    time.sleep(float(np.random.default_rng(13).uniform(0.0, 2.0)))  # a random moment
    proc.send_signal(signal.SIGTERM)
    out, err = _finish(proc)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    cut = _summary(tmp_path / "cut")
    assert cut["interrupted_by"] == "SIGTERM" and cut["num_timesteps"] < uninterrupted
    assert Path(cut["checkpoint"]).is_dir() and "resume=" in out

    resumed = _hppo(tmp_path, "train", f"resume={tmp_path / 'cut'}", "hydra.run.dir=more")
    assert resumed.returncode == 0, resumed.stderr[-2000:]
    more = _summary(tmp_path / "more")
    assert more["num_timesteps"] == uninterrupted and not more["interrupted"]
    meta = json.loads((tmp_path / "more" / "model_meta.json").read_text())
    # the run's own settings, not train's defaults (acrobot, hybrid, robust)
    assert meta["plant"] == "cartpole" and meta["controller"] == "ppo"
    assert meta["config"]["disturbance"]["name"] == "none"
    assert meta["resumed_from"] == cut["checkpoint"]


def test_resume_refuses_overrides_that_change_the_run(
    trained_cli_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    res = _in_process(capsys, "train", f"resume={trained_cli_run}", "plant=acrobot", "seed=3",
                      "ppo.n_epochs=3", "total_steps=9000",
                      f"hydra.run.dir={tmp_path / 'new'}")  # fmt: skip
    _one_line_error(res, "plant=acrobot (the run: cartpole)", "seed=3 (the run: 0)",
                    "ppo.n_epochs=3")  # fmt: skip
    assert "total_steps" not in res.stderr.split("but")[1].split(":")[0]  # a safe one
    assert not (tmp_path / "new").exists()


def test_nothing_is_written_into_a_folder_that_holds_a_run(
    trained_cli_run: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    before = _snapshot(trained_cli_run)
    for cmd in (["evaluate", "episodes=2", f"hydra.run.dir={trained_cli_run}"],
                ["train", *TRAIN, f"hydra.run.dir={trained_cli_run}"],
                ["evaluate", "-m", "episodes=2,3", f"hydra.sweep.dir={trained_cli_run}"],
                ["linearize", f"hydra.run.dir={trained_cli_run}"]):  # fmt: skip
        _one_line_error(_in_process(capsys, *cmd), "already holds a run")
    assert _snapshot(trained_cli_run) == before  # not a byte, not a timestamp


def test_an_output_folder_that_cannot_be_written_is_named(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "a_file").write_text("x")
    _one_line_error(_in_process(capsys, "evaluate", f"hydra.run.dir={tmp_path}/a_file/run"),
                    "a_file", "is a file")  # fmt: skip
    _one_line_error(_in_process(capsys, "evaluate", "hydra.run.dir=/proc/hppo_run"),
                    "cannot be written")  # fmt: skip
    assert not Path("/proc/hppo_run").exists()


@pytest.fixture(scope="module")
def trained_cli_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short run trained by ``hppo train`` (its own folder)."""
    cwd = tmp_path_factory.mktemp("cli_run")
    res = _hppo(cwd, "train", "total_steps=2048", *TRAIN, "hydra.run.dir=run")
    assert res.returncode == 0, res.stderr[-2000:]
    return cwd / "run"


def _pids(needle: str) -> list[int]:
    """Processes whose command line contains ``needle``."""
    out = []
    for p in Path("/proc").iterdir():
        if p.name.isdigit():
            try:
                if needle in (p / "cmdline").read_bytes().replace(b"\0", b" ").decode():
                    out.append(int(p.name))
            except OSError:
                continue
    return out


@pytest.mark.slow
def test_a_preempted_submitit_job_is_requeued_and_continues(tmp_path: Path) -> None:
    """submitit's preemption signal (USR2) to the job: checkpoint, requeue, resume in place."""
    pytest.importorskip("submitit")
    sweep = tmp_path / "sweep"
    proc = _start(tmp_path, "train", "-m", "hydra/launcher=submitit_local", "total_steps=30000",
                  *TRAIN, f"hydra.sweep.dir={sweep}")  # fmt: skip
    try:
        _wait_for(sweep / "0" / "learning_curve.csv")
        jobs = _pids(f"submitit.core._submit {sweep}")
        assert len(jobs) == 1, jobs
        os.kill(jobs[0], signal.SIGUSR2)  # what SLURM sends submitit on preemption
    finally:
        _, err = _finish(proc)
    assert proc.returncode == 0, err[-2000:]
    run = sweep / "0"
    summary = _summary(run)
    meta = json.loads((run / "model_meta.json").read_text())
    assert str(meta["resumed_from"]).startswith(str(run / "checkpoints"))
    assert summary["num_timesteps"] == -(-30000 // 2048) * 2048  # the uninterrupted total
    logs = "".join(p.read_text() for p in (sweep / ".submitit").rglob("*_log.*"))
    assert "interrupted (SIGUSR2)" in logs and "Requeued job" in logs


@pytest.mark.slow
def test_compare_interrupted_keeps_checkpoints_and_the_same_command_continues(
    tmp_path: Path,
) -> None:
    main = "compare.cartpole.main"
    tiny = ["compare", "plant=cartpole", "seeds=1", "episodes=2", "workers=2", "scenarios=[none]",
            "compare.cartpole.convergence.total_steps=512", "compare.cartpole.convergence.n_envs=4",
            f"{main}.total_steps=40000", f"{main}.ppo_total_steps=40000",
            "gif=false", "noise_episodes=0"]  # fmt: skip
    proc = _start(tmp_path, *tiny)
    cache = tmp_path / "outputs" / "models" / "cartpole"
    deadline = time.monotonic() + 180
    while time.monotonic() < deadline and not any(
        p.stat().st_size > 2000 for p in cache.glob("*-main-*.partial/learning_curve.csv")
    ):
        time.sleep(0.1)
    proc.send_signal(signal.SIGTERM)  # as `timeout` does: to compare alone
    out, err = _finish(proc)
    assert proc.returncode == 128 + signal.SIGTERM, err[-2000:]
    assert "the same command continues them" in out
    partial = sorted(cache.glob("*.partial"))
    assert partial and all((p / "checkpoints").is_dir() for p in partial)
    steps = {p: _summary(p)["num_timesteps"] for p in partial}

    again = _hppo(tmp_path, *tiny, timeout=600)
    assert again.returncode == 0, again.stderr[-2000:]
    for p, cut in steps.items():
        done = p.with_name(p.name.removesuffix(".partial"))
        meta = json.loads((done / "model_meta.json").read_text())
        rollout = meta["ppo"]["rollout_batch"]
        assert _summary(done)["num_timesteps"] == -(-40000 // rollout) * rollout > cut
        assert "resumed_from" in meta
