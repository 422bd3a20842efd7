"""``hppo tune``: an Optuna study of a command's runs, each trial run in this process.

``hppo tune hparams_search=<preset> [hparams_search.<key>=...] [key=value ...]`` reads the
search (:class:`~hppo.config.search_schemas.SearchConfig`: the command, the overrides every
trial shares, the searched keys, the direction, the budget, the study's name, storage,
sampler and pruner); the CLI hands every other ``key=value`` to the command (``overrides``).
Each trial composes the command's config with those and its own values, runs the command's
task in ``<run>/<trial number>/`` and scores it with the command's ``objective``
(:mod:`hppo.commands.tune_trials`); a ``train`` trial reports every evaluation during
training, and the pruner may stop it there.  The run folder gets::

    study.db      the study (Optuna's RDB storage; hparams_search.storage=... elsewhere)
    trials.csv    one row per trial of the study: number, state, value, its values, ...
    best.yaml     the best trial: its value, its values as overrides, the command again
    <number>/     each trial's run (``hppo report <run>`` aggregates them)

The study persists: a storage that holds it already (``load_if_exists``) continues it,
and ``resume=<an earlier tune run>`` continues that run's study with its settings.
``n_trials`` is the size of the study (its finished trials count), so a continued study
runs the trials it still lacks: raise ``hparams_search.n_trials`` to run more.
"""

from __future__ import annotations

import json
import logging
import shlex
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig, OmegaConf

from hppo.commands.tune_trials import TRIAL_FILES, Outcome, run_trial
from hppo.config.base import ConfigError
from hppo.config.search import check_search, command_config, from_choice, param_override, plain
from hppo.reports.tables import write_csv
from hppo.runs.folders import refuse_overwrite

log = logging.getLogger(__name__)

#: what ``hppo tune`` writes into its run folder (besides the trials' folders)
TUNE_OUTPUTS = ("trials.csv", "best.yaml", "study.db")
#: what may be given with ``resume=``: the rest is the resumed run's
SAFE_ON_RESUME = ("resume", "progress", "hparams_search.n_trials")


def sqlite_url(path: Path) -> str:
    """The Optuna storage URL of an SQLite file (absolute: it works from any folder)."""
    return f"sqlite:///{Path(path).expanduser().resolve()}"


def _resumed(cfg: DictConfig, run_dir: Path) -> DictConfig:
    """The config of the tune run ``cfg.resume`` names, with the settings given anew.

    Inside ``hppo tune`` only :data:`SAFE_ON_RESUME` may be given; called from Python,
    ``cfg``'s ``n_trials`` and ``progress`` are taken.  The study stays where it is (the
    resumed run's storage); this run's ``.hydra/config.yaml`` records the config it runs.
    """
    from hydra.core.hydra_config import HydraConfig
    from hydra.core.override_parser.overrides_parser import OverridesParser

    from hppo.config.commands import TuneConfig

    src = Path(str(cfg.resume)).expanduser()
    saved = src / ".hydra" / "config.yaml"
    old = OmegaConf.load(saved) if saved.is_file() else None
    if not isinstance(old, DictConfig) or "hparams_search" not in old:
        raise ConfigError(f"resume={str(cfg.resume)!r}: no tune run there (no "
                          ".hydra/config.yaml); give an earlier hppo tune's folder")  # fmt: skip
    given = set(SAFE_ON_RESUME)  # from Python: cfg's
    if HydraConfig.initialized():
        typed = OverridesParser.create().parse_overrides(list(HydraConfig.get().overrides.task))
        bad = [str(o.input_line) for o in typed if not o.is_hydra_override()
               and str(o.key_or_group) not in SAFE_ON_RESUME]  # fmt: skip
        bad = [b for o in bad for b in _unpacked(o)]
        if bad:
            raise ConfigError(f"resume={cfg.resume} continues that study as it was: drop "
                              f"{', '.join(bad)} (only hparams_search.n_trials and progress "
                              "may be given), or start a new study without resume=")  # fmt: skip
        given = {str(o.key_or_group) for o in typed}
    out = OmegaConf.merge(OmegaConf.structured(TuneConfig), old)
    assert isinstance(out, DictConfig)
    if "hparams_search.n_trials" in given:
        out.hparams_search.n_trials = int(cfg.hparams_search.n_trials)
    if "progress" in given:
        out.progress = bool(cfg.progress)
    out.hparams_search.storage = old.hparams_search.storage or sqlite_url(src / "study.db")
    out.resume = str(src)
    here = run_dir / ".hydra" / "config.yaml"
    if here.is_file():  # Hydra wrote the default preset there: record what runs
        here.write_text(OmegaConf.to_yaml(out))
    return out


def _unpacked(override: str) -> list[str]:
    """The command's settings the CLI packed into ``overrides=[...]``, else ``[override]``."""
    if not override.startswith("overrides="):
        return [override]
    from hydra.core.override_parser.overrides_parser import OverridesParser

    value = OverridesParser.create().parse_override(override).value()
    return [str(v) for v in value] if isinstance(value, list) else [override]


def _sampler(cfg: Any, offset: int) -> Any:
    """The study's sampler; its seed moved on by the trials the study holds (no repeats)."""
    import optuna

    seed = None if cfg.seed is None else int(cfg.seed) + offset
    if cfg.name == "random":
        return optuna.samplers.RandomSampler(seed=seed)
    extra: dict[str, Any] = {}
    if cfg.n_startup_trials is not None:
        extra["n_startup_trials"] = int(cfg.n_startup_trials)
    return optuna.samplers.TPESampler(seed=seed, **extra)


def _pruner(cfg: Any) -> Any:
    import optuna

    if cfg.name == "none":
        return optuna.pruners.NopPruner()
    given = {k: int(cfg[k]) for k in ("n_startup_trials", "n_warmup_steps") if cfg[k] is not None}
    return optuna.pruners.MedianPruner(**given)


def open_study(search: Any, storage: str) -> Any:
    """The search's study in ``storage``, created or, if it is there, loaded."""
    import optuna
    from optuna.study import StudyDirection

    name = str(search.study_name or search.command)
    try:
        study = optuna.create_study(storage=storage, study_name=name, load_if_exists=True,
                                    direction=StudyDirection[str(search.direction).upper()],
                                    pruner=_pruner(search.pruner))  # fmt: skip
    except Exception as e:  # a URL SQLAlchemy cannot open, a file it cannot write, ...
        why = " ".join(str(e).split())[:300]
        raise ConfigError(f"hparams_search.storage={storage!r}: the study cannot be opened "
                          f"({type(e).__name__}: {why})") from None  # fmt: skip
    if study.direction.name.lower() != str(search.direction):
        raise ConfigError(f"the study {name!r} in {storage} is to {study.direction.name.lower()}"
                          f", the search says {search.direction}: give another "
                          "hparams_search.study_name or storage")  # fmt: skip
    return study


def _finished(study: Any) -> int:
    from optuna.trial import TrialState

    return sum(t.state in (TrialState.COMPLETE, TrialState.PRUNED) for t in study.trials)


def _tell(study: Any, trial: Any, outcome: Outcome) -> None:
    from optuna.trial import TrialState

    if outcome.state == "interrupted":
        trial.set_user_attr("error", f"interrupted ({outcome.interrupted_by})")
    elif outcome.error is not None:
        trial.set_user_attr("error", outcome.error)
    if outcome.state in ("complete", "failed"):  # failed: its run was refused, scored the penalty
        study.tell(trial, outcome.value)
    elif outcome.state == "pruned":
        study.tell(trial, state=TrialState.PRUNED)
    else:  # interrupted, or stopped by an error (fail)
        study.tell(trial, state=TrialState.FAIL)


def _stored(param: Any, value: Any) -> Any:
    """A value as Optuna stores it for ``param``'s space (a choice as its JSON text)."""
    return json.dumps(plain(value)) if param.get("choices") is not None else plain(value)


def _value(text: Any, key: str, search: Any) -> Any:
    p = search.params.get(key)
    return from_choice(text) if p is not None and p.get("choices") is not None else text


def write_outputs(study: Any, search: Any, shared: list[str], run_dir: Path) -> dict[str, Any]:
    """``trials.csv`` and ``best.yaml`` (when a trial completed); returns the best, or {}."""
    import pandas as pd
    from optuna.trial import TrialState

    keys = [str(k) for k in search.params]
    rows = [{"number": t.number, "state": t.state.name.lower(), "value": t.value,
             **{k: _value(t.params[k], k, search) if k in t.params else None for k in keys},
             "error": t.user_attrs.get("error", ""),
             "run_dir": t.user_attrs.get("run_dir", "")} for t in study.trials]  # fmt: skip
    write_csv(pd.DataFrame(rows), run_dir / "trials.csv", overwrite=True)
    if not any(t.state == TrialState.COMPLETE for t in study.trials):
        return {}
    best = study.best_trial
    params = {k: _value(v, k, search) for k, v in best.params.items()}
    overrides = [param_override(k, v) for k, v in params.items()]
    out = {
        "study": study.study_name, "direction": str(search.direction),
        "trial": best.number, "value": float(best.value), "params": params,
        "overrides": overrides,
        "command": " ".join(["hppo", str(search.command), *map(shlex.quote, shared),
                             *map(shlex.quote, overrides)]),
        "run_dir": best.user_attrs.get("run_dir", ""),
        "trials": {s: sum(t.state.name.lower() == s for t in study.trials)
                   for s in ("complete", "pruned", "fail")},
    }  # fmt: skip
    (run_dir / "best.yaml").write_text(yaml.safe_dump(out, sort_keys=False))
    return out


def run_tune(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Run the study ``cfg.hparams_search`` describes until it holds ``n_trials`` trials.

    Reads ``hparams_search`` (:class:`~hppo.config.search_schemas.SearchConfig`),
    ``overrides`` (the command's settings after the preset's), ``resume`` and
    ``progress`` (:class:`~hppo.config.commands.TuneConfig`).  Returns the study's name
    and storage, its trial count, the best trial (``best``: what ``best.yaml`` holds) and
    ``interrupted_by`` when Ctrl-C or SIGTERM stopped a training trial (the trial is
    recorded as failed; the study continues with ``resume=<this run>``).
    """
    run_dir = Path(run_dir)
    refuse_overwrite(run_dir, TUNE_OUTPUTS, "tune")
    if cfg.get("resume"):
        cfg = _resumed(cfg, run_dir)
    search = cfg.hparams_search
    check_search(search)
    shared = [*map(str, search.overrides), *map(str, cfg.overrides)]
    base = command_config(search, [str(o) for o in cfg.overrides])
    import optuna
    from tqdm.auto import tqdm

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    run_dir.mkdir(parents=True, exist_ok=True)
    storage = str(search.storage or sqlite_url(run_dir / "study.db"))
    study = open_study(search, storage)
    study.sampler = _sampler(search.sampler, len(study.trials))
    if not study.trials:  # a new study: the preset's starting points first
        for start in search.get("enqueue") or []:
            study.enqueue_trial({str(k): _stored(search.params[k], v) for k, v in start.items()})
    n, done = int(search.n_trials), _finished(study)
    best: dict[str, Any] = {}
    stopped: str | None = None
    with tqdm(total=max(n, done), initial=done, desc=f"tune {study.study_name}", unit="trial",
              disable=not cfg.progress) as bar:  # fmt: skip
        for _ in range(max(0, n - done)):
            trial = study.ask()
            trial_dir = run_dir / str(trial.number)
            trial.set_user_attr("run_dir", str(trial_dir))
            try:
                refuse_overwrite(trial_dir, TRIAL_FILES, "tune")
                outcome = run_trial(str(search.command), shared, search.params, base, trial,
                                    trial_dir)  # fmt: skip
            except BaseException as e:  # Ctrl-C, a bad objective, a bug: recorded, then raised
                why = " ".join(str(e).split()) or type(e).__name__
                _tell(study, trial, Outcome("fail", None, [], error=why))
                write_outputs(study, search, shared, run_dir)
                raise
            _tell(study, trial, outcome)
            if outcome.error is not None:
                log.warning("trial %d failed, scored %s: %s", trial.number, outcome.value,
                            outcome.error)  # fmt: skip
            best = write_outputs(study, search, shared, run_dir)
            bar.update(1)
            if best:
                bar.set_postfix(best=f"{best['value']:.4g}")
            if outcome.state == "interrupted":
                stopped = outcome.interrupted_by
                break
    best = write_outputs(study, search, shared, run_dir)
    _print_outcome(study, best, run_dir, stopped)
    errors = [t.user_attrs.get("error") for t in study.trials]
    if errors and all(errors):  # a setting every trial shares is wrong, not their values
        raise ConfigError(f"every trial of the study failed, the first: {errors[0]} "
                          f"(trials.csv in {run_dir} lists each)")  # fmt: skip
    return {"run_dir": str(run_dir), "study": study.study_name, "storage": storage,
            "trials": len(study.trials), "best": best, "interrupted_by": stopped}  # fmt: skip


def _print_outcome(study: Any, best: dict[str, Any], run_dir: Path, stopped: str | None) -> None:
    """What ``hppo tune`` prints at its end."""
    states = ", ".join(f"{v} {k}" for k, v in (best.get("trials") or {}).items() if v)
    if stopped is not None:
        print(f"hppo tune: interrupted ({stopped}); continue the study with resume={run_dir}")
    if best:
        print(f"best of {len(study.trials)} trials ({states}): trial {best['trial']}, "
              f"value {best['value']:.6g} with {' '.join(best['overrides'])}")  # fmt: skip
    else:
        print(f"hppo tune: no trial of the {len(study.trials)} completed (all pruned or "
              "failed; their reasons are in trials.csv)")  # fmt: skip
    print(f"trials.csv{' and best.yaml' if best else ''} written to {run_dir}")


__all__ = ["TUNE_OUTPUTS", "open_study", "run_tune", "sqlite_url", "write_outputs"]
