"""The three sets of start seeds a trained model is judged on are kept apart."""

from __future__ import annotations

from typing import Any

import pytest

from hppo.evaluation.seeds import confirm_seed, overlap, table_seed, train_eval_seed


def test_the_three_sets_of_the_default_compare_are_disjoint() -> None:
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    cfg = compose("compare", [])
    for plant in ("cartpole", "acrobot"):
        main = cfg.compare[plant].main
        assert main.stop_confirm >= 100  # on by default, and large enough to trust
        assert overlap(cfg.seeds, cfg.episodes, main.eval_episodes, main.stop_confirm) is None
    # by hand: seed s's training evaluations, confirmations and table cells
    for s in range(int(cfg.seeds)):
        ev = set(range(train_eval_seed(s), train_eval_seed(s) + 25))
        conf = set(range(confirm_seed(train_eval_seed(s)), confirm_seed(train_eval_seed(s)) + 100))
        for t in range(int(cfg.seeds)):
            cells = set(range(table_seed(t), table_seed(t) + int(cfg.episodes)))
            assert not cells & ev and not cells & conf and not ev & conf


def test_compare_refuses_tables_on_the_training_evaluations_starts() -> None:
    from hppo.commands.compare.run import _check_seeds
    from hppo.config.base import ConfigError
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    _check_seeds(compose("compare", []), ["cartpole", "acrobot"])
    with pytest.raises(ConfigError, match="seed 10: the tables start at 10000-10019"):
        _check_seeds(compose("compare", ["seeds=12"]), ["acrobot"])


def test_compare_s_cells_start_at_the_table_seeds(monkeypatch: pytest.MonkeyPatch) -> None:
    import pandas as pd

    from hppo.commands.compare import run
    from hppo.config.commands import register_configs
    from hppo.config.compose import compose

    register_configs()
    seen: list[int] = []

    def simulate(*args: Any, seed: int, episodes: int, **kwargs: Any) -> int:
        seen.append(seed)
        return episodes

    monkeypatch.setattr(run, "simulate", simulate)
    monkeypatch.setattr(
        run, "episode_metrics", lambda n, balanced_from: pd.DataFrame(index=range(n))
    )
    cfg = compose("compare", ["plant=cartpole", "episodes=2", "scenarios=[none]"])
    rows, _, _ = run._evaluate_cells(cfg, "cartpole", "lqr", 2, {})
    assert seen == [table_seed(0), table_seed(1)] == [0, 1000]
    assert [len(r) for r in rows] == [2, 2]
