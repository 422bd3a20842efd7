"""``python -m hppo.warmup``: its runs are valid commands, and a warm cache is skipped."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hydra import compose, initialize_config_module

from hppo import _numba_cache, warmup
from hppo.cli.checks import check, task_config
from hppo.cli.main import share_config_store
from hppo.config.commands import register_configs


@pytest.mark.slow
def test_every_warmup_run_is_a_valid_command_line() -> None:
    """Each run's config composes, and passes its command's first checks (a renamed option
    or a tiny size a command refuses fails here, not in scripts/setup.sh)."""
    share_config_store()  # as the command line composes (a copy of Hydra's store is slow)
    register_configs()
    runs = warmup.plan()
    kept = {r.keep for r in runs if r.keep}
    assert {r.command for r in runs} == {"train", "evaluate", "linearize", "robustness", "env",
                                         "vec", "python"}  # fmt: skip
    assert {r.model for r in runs if r.model} <= kept
    assert len({r.name for r in runs}) == len(runs)
    for r in runs:
        if r.command in ("env", "vec", "python"):
            continue
        model = [] if r.model is None else ["model=/nonexistent"]
        with initialize_config_module("hppo.conf", version_base="1.3"):
            cfg = compose(r.command, overrides=[*r.overrides, *model], return_hydra_config=True)
        if r.model is None:
            assert check(r.command, task_config(cfg)) is None, r.name


def test_the_python_path_runs_are_runs_of_the_python_path(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each plant's: it runs, period by period through Python (not the compiled period)."""
    from hppo.envs import rollout

    register_configs()
    calls: list[bool | None] = []
    run_episodes = rollout.run_episodes

    def spy(*a: object, **kw: object) -> object:
        calls.append(kw.get("compiled"))  # type: ignore[arg-type]
        return run_episodes(*a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(rollout, "run_episodes", spy)
    runs = [r for r in warmup.plan() if r.command == "python"]
    assert sorted(r.overrides[0] for r in runs) == warmup.options("plant")
    for r in runs:
        warmup.execute(r, tmp_path, {})
    assert calls == [False] * len(runs)


def test_a_stamped_cache_is_not_warmed_again(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(_numba_cache, "cache_dir", lambda root=None: tmp_path)
    monkeypatch.setattr(warmup, "plan", lambda: [])
    line = warmup.warm()
    assert line.startswith("hppo warm-up: 0 tiny runs") and str(tmp_path) in line
    assert json.loads((tmp_path / warmup.STAMP).read_text()) == warmup._stamp()
    assert "already warm" in warmup.warm()
    stamp = json.loads((tmp_path / warmup.STAMP).read_text())
    stamp["sources"]["plants/kernels.py"][0] += 1  # a source touched: numba recompiles it
    (tmp_path / warmup.STAMP).write_text(json.dumps(stamp))
    assert "already warm" not in warmup.warm()
    assert "already warm" not in warmup.warm(force=True)
