"""Run folders reserved atomically (hppo.runs.folders.reserve), refused commands' folders
removed, strict JSON."""

from __future__ import annotations

import json
import multiprocessing
import os
from pathlib import Path
from typing import Any

import pytest

from hppo.cli.main import main
from hppo.config.base import ConfigError
from hppo.runs import folders
from hppo.runs.folders import RESERVED, check_output_dir, release, reserve, write_json


def _race(folder: str, barrier: Any, results: Any) -> None:
    barrier.wait()
    try:
        reserve(folder, f"worker {os.getpid()}")
        results.put("won")
    except FileExistsError as e:
        results.put(str(e))


def test_of_concurrent_reservations_of_one_folder_exactly_one_wins(tmp_path: Path) -> None:
    ctx = multiprocessing.get_context("fork")
    n = 6
    barrier, results = ctx.Barrier(n), ctx.Queue()
    folder = tmp_path / "new" / "run"  # neither it nor its parent exists yet
    procs = [ctx.Process(target=_race, args=(str(folder), barrier, results)) for _ in range(n)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(60)
    got = [results.get(timeout=5) for _ in range(n)]
    assert got.count("won") == 1, got
    for lost in (g for g in got if g != "won"):
        assert "is taken by another hppo command (pid " in lost and "\n" not in lost
    record = json.loads((folder / RESERVED).read_text())
    assert record["command"].startswith("worker ")


def _hppo(args: list[str], cwd: Path, capsys: pytest.CaptureFixture[str],
          monkeypatch: pytest.MonkeyPatch) -> tuple[int, list[str]]:  # fmt: skip
    monkeypatch.chdir(cwd)
    capsys.readouterr()
    code = main(args)
    return code, [ln for ln in capsys.readouterr().err.splitlines() if ln.strip()]


def test_a_folder_another_command_holds_is_refused_and_left_as_it_was(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    run = tmp_path / "run"
    run.mkdir()
    # another hppo command, still running (this test's parent process), took the folder
    record = {"pid": os.getppid(), "host": os.uname().nodename, "command": "hppo train",
              "made": [], "existed": []}  # fmt: skip
    (run / RESERVED).write_text(json.dumps(record))
    (run / "policy.pt").write_text("the first run's model\n")
    before = {p.name: p.read_bytes() for p in run.iterdir()}
    code, err = _hppo(["linearize", "region_samples=0", f"hydra.run.dir={run}"], tmp_path,
                      capsys, monkeypatch)  # fmt: skip
    assert code == 2 and len(err) == 1, err
    assert err[0].startswith("hppo linearize: error: hydra.run.dir=")
    assert f"is taken by another hppo command (pid {os.getppid()}" in err[0]
    assert {p.name: p.read_bytes() for p in run.iterdir()} == before
    # a finished command's reservation: the folder holds a run, refused as one
    record["pid"] = os.getpid()
    (run / RESERVED).write_text(json.dumps(record))
    assert "already holds a run (.hppo-reserved" in str(check_output_dir(run))


def test_a_command_refused_by_its_task_leaves_no_folder(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    import hppo.commands.linearize as linearize

    def refuse(cfg: Any, run_dir: Path) -> None:
        assert (run_dir / RESERVED).is_file() and (run_dir / ".hydra").is_dir()
        raise ConfigError("no such thing")

    monkeypatch.setattr(linearize, "run_linearize", refuse)
    (tmp_path / "kept").mkdir()
    run = tmp_path / "kept" / "made" / "run"
    code, err = _hppo(["linearize", f"hydra.run.dir={run}"], tmp_path, capsys, monkeypatch)
    assert (code, err) == (2, ["hppo linearize: error: no such thing"])
    # the folders the command made are gone, the one that was there stays
    assert not (tmp_path / "kept" / "made").exists() and (tmp_path / "kept").is_dir()
    # the timestamped default as well: no outputs/linearize/<time> that looks like a run
    code, _ = _hppo(["linearize"], tmp_path, capsys, monkeypatch)
    assert code == 2 and not (tmp_path / "outputs").exists()


def test_release_removes_only_what_the_command_wrote(tmp_path: Path) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "notes.txt").write_text("the user's\n")
    reserve(run, "hppo evaluate")
    (run / ".hydra").mkdir()
    (run / ".hydra" / "config.yaml").write_text("{}\n")
    (run / "command.txt").write_text("hppo evaluate\n")
    (run / "evaluate.log").write_text("")
    release(run, refused=True)
    assert [p.name for p in run.iterdir()] == ["notes.txt"]
    # not this process's reservation: nothing is touched
    (run / RESERVED).write_text("{}")
    release(run, refused=True)
    assert sorted(p.name for p in run.iterdir()) == [RESERVED, "notes.txt"]
    assert run.resolve() not in folders._RESERVED_HERE


def test_write_json_writes_null_for_nan(tmp_path: Path) -> None:
    import numpy as np

    f = tmp_path / "s.json"
    write_json(f, {"a": float("nan"), "b": [np.float32(np.inf), 1.5], "c": {"d": np.int64(3)}})

    def bare(name: str) -> None:
        raise AssertionError(f"bare {name} in the file")

    assert json.loads(f.read_text(), parse_constant=bare) == {"a": None, "b": [None, 1.5],
                                                              "c": {"d": 3}}  # fmt: skip
