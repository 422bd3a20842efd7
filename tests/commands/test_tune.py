"""``hppo tune``'s parts: the search's checks, a trial's values, pruning, the study on disk."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import optuna
import pandas as pd
import pytest
from hydra.core.override_parser.overrides_parser import OverridesParser
from omegaconf import OmegaConf

from hppo.commands.tune import open_study, sqlite_url
from hppo.commands.tune_trials import Reporter, suggest
from hppo.config.base import ConfigError
from hppo.config.search import check_search, command_config
from hppo.config.search_schemas import SearchConfig

optuna.logging.set_verbosity(optuna.logging.WARNING)


def search(**given: Any) -> Any:
    base = {"command": "evaluate", "overrides": ["controller=smc",
                                                 "objective.metric=rms_angle_error_deg"],
            "direction": "minimize",
            "params": {"controller.k": {"low": 1.0, "high": 100.0, "log": True}}}  # fmt: skip
    return OmegaConf.merge(OmegaConf.structured(SearchConfig), {**base, **given})


@pytest.mark.parametrize(
    ("params", "says"),
    [
        ({"controller.k": {"low": 0.0, "high": 1.0, "log": True}}, "a log range needs low > 0"),
        ({"controller.k": {"low": 2.0, "high": 1.0}}, "low=2 is above high=1"),
        ({"controller.k": {"low": 1.0}}, "give a range (low and high) or a list of choices"),
        ({"controller.k": {"choices": []}}, "controller.k.choices is empty"),
        ({"controller.k": {"choices": [1], "low": 1.0}}, "choices or a range"),
        ({"controller.k": {"low": 0.5, "high": 3.0, "integer": True}}, "needs whole bounds"),
        ({"controller.k": {"low": 1.0, "high": 3.0, "step": -1.0}}, "a step must be > 0"),
        ({}, "hparams_search.params is empty"),
    ],
)  # fmt: skip
def test_a_space_optuna_cannot_draw_from_is_refused(params: dict[str, Any], says: str) -> None:
    with pytest.raises(ConfigError, match="hparams_search") as e:
        check_search(search(params=params))
    assert says in str(e.value) and "\n" not in str(e.value)


def test_the_shared_config_has_every_searched_key_and_an_objective() -> None:
    base = command_config(search(), ["episodes=3"])
    assert base.controller.name == "smc" and base.episodes == 3
    bad = search(params={"controller.kk": {"low": 1.0, "high": 2.0}})
    with pytest.raises(ConfigError, match=r"'controller\.kk' is not a setting of the evaluate"):
        command_config(bad)
    with pytest.raises(ConfigError, match="the search has no objective"):
        command_config(search(overrides=["controller=smc"]))


def test_each_trial_draws_its_values_as_overrides_the_command_reads() -> None:
    params = OmegaConf.create({
        "ppo.learning_rate": {"low": 1e-5, "high": 1e-3, "log": True},
        "ppo.pi_layers": {"choices": [[32, 32], [64, 64]]},
        "experiment.n_envs": {"low": 2, "high": 8, "step": 2, "integer": True},
        "controller.eta": {"low": 0.0, "high": 1.0, "step": 0.25},
    })  # fmt: skip
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1))
    seen = set()
    for _ in range(8):
        parsed = OverridesParser.create().parse_overrides(suggest(study.ask(), params))
        got = {o.key_or_group: o.value() for o in parsed}
        assert 1e-5 <= got["ppo.learning_rate"] <= 1e-3
        assert got["ppo.pi_layers"] in ([32, 32], [64, 64])  # a list, as Hydra reads it
        assert got["experiment.n_envs"] in (2, 4, 6, 8)
        assert got["controller.eta"] in (0.0, 0.25, 0.5, 0.75, 1.0)
        seen.add(str(got["ppo.pi_layers"]))
    assert len(seen) == 2


def test_a_trial_worse_than_the_median_at_an_evaluation_is_pruned() -> None:
    """The reporter scores each evaluation as the objective would and asks the pruner."""
    metric = "last_eval.eval/mean_return"
    objective = OmegaConf.create({"objective": {"metric": metric, "penalty": -1e9,
                                                "success_weight": 0.0}})  # fmt: skip
    study = optuna.create_study(direction="maximize",
                                pruner=optuna.pruners.MedianPruner(n_startup_trials=1))  # fmt: skip
    first = study.ask()
    report = Reporter(first, objective)
    assert report(1000, {"eval/mean_return": 10.0}) is False  # nothing to compare with yet
    study.tell(first, 10.0)
    good = study.ask()
    assert Reporter(good, objective)(1000, {"eval/mean_return": 12.0}) is False
    study.tell(good, 12.0)
    bad = study.ask()
    assert Reporter(bad, objective)(1000, {"eval/mean_return": -5.0}) is True
    assert bad.study.trials[-1].intermediate_values == {1000: -5.0}
    # a NaN scores the penalty, below any median: pruned too
    assert Reporter(study.ask(), objective)(1000, {"eval/mean_return": float("nan")}) is True
    miss = Reporter(study.ask(), OmegaConf.create({"objective": {
        "metric": "last_eval.eval/nope", "penalty": 0.0, "success_weight": 0.0}}))  # fmt: skip
    assert miss(1000, {"eval/mean_return": 1.0}) is False and "no 'eval/nope'" in str(miss.error)


def test_the_study_on_disk_is_loaded_again(tmp_path: Path) -> None:
    url = sqlite_url(tmp_path / "study.db")
    study = open_study(search(), url)
    study.tell(study.ask(), 1.0)
    again = open_study(search(), url)
    assert len(again.trials) == 1 and again.study_name == "evaluate"
    with pytest.raises(ConfigError, match="is to minimize, the search says maximize"):
        open_study(search(direction="maximize"), url)


def _tune_cfg(n_trials: int, enqueue: list[dict[str, Any]]) -> Any:
    """``hppo tune hparams_search=smc_gains`` at a tiny size, with these starting points."""
    from hppo.config.compose import compose

    cfg = compose("tune", ["hparams_search=smc_gains", f"hparams_search.n_trials={n_trials}",
                           "progress=false"])  # fmt: skip
    cfg.overrides = ["episodes=2", "task.duration=1", "progress=false"]
    cfg.hparams_search.enqueue = enqueue
    return cfg


def test_enqueued_trials_run_first_and_bad_starts_are_refused(tmp_path: Path) -> None:
    """A new study runs the preset's starting points before the sampler draws; a start
    outside its key's space is a one-line ConfigError before any trial runs."""
    from hppo.commands.tune import run_tune

    starts = [{"controller.k": 3.0, "controller.phi": 0.05}, {"controller.k": 7.5}]
    cfg = _tune_cfg(n_trials=3, enqueue=starts)
    run_tune(cfg, tmp_path / "run")
    trials = pd.read_csv(tmp_path / "run" / "trials.csv")
    assert trials["controller.k"].tolist()[:2] == [3.0, 7.5]
    assert trials["controller.phi"].iloc[0] == 0.05
    bad = _tune_cfg(n_trials=1, enqueue=[{"controller.k": 1e6}])
    with pytest.raises(ConfigError, match=r"enqueue\[0\]\.controller\.k=1e\+06 is outside"):
        run_tune(bad, tmp_path / "bad")
    assert not (tmp_path / "bad" / "trials.csv").exists()


def test_a_best_eval_objective_reports_the_best_evaluation_so_far() -> None:
    """best_eval.<metric>: each report is the best so far (what best/ keeps), in the
    study's direction, so a trial is not pruned for a dip after a good evaluation."""
    cfg = OmegaConf.create({"objective": {"metric": "best_eval.eval/mean_return",
                                          "penalty": -1e9, "success_weight": 0.0}})  # fmt: skip
    for direction, expect in (("maximize", [5.0, 5.0, 7.0]), ("minimize", [5.0, 2.0, 2.0])):
        trial = optuna.create_study(direction=direction).ask()
        report = Reporter(trial, cfg)
        for steps, value in zip((1, 2, 3), (5.0, 2.0, 7.0), strict=True):
            report(steps, {"eval/mean_return": value})
        assert list(trial.study.trials[-1].intermediate_values.values()) == expect
