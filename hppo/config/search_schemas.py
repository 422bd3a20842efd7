"""The schema of the ``hparams_search`` group: an Optuna study over a command's runs.

``hppo tune hparams_search=<preset>`` (:mod:`hppo.commands.tune`) reads a preset of
``conf/hparams_search/`` as a :class:`SearchConfig`: the command each trial runs and the
overrides every trial shares, the search space (:class:`SearchParam` per key), the
direction, the budget, the study's name and storage, its sampler and its pruner.  The
objective is the command's own ``objective`` (:class:`~hppo.config.schemas.ObjectiveConfig`),
set by the preset's overrides.  A field that mirrors an Optuna constructor's argument is
``None`` = "Optuna's default"; the checks of a search are :mod:`hppo.config.search`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING

#: the commands a search can tune: their task returns the result its objective reads
TUNABLE: tuple[str, ...] = ("evaluate", "train")
DIRECTIONS: tuple[str, ...] = ("minimize", "maximize")
SAMPLERS: tuple[str, ...] = ("tpe", "random")
PRUNERS: tuple[str, ...] = ("median", "none")


@dataclass
class SearchParam:
    """One searched key of the command's config: a range of numbers, or choices.

    A range (``low``, ``high``) is searched as floats, or as whole numbers with
    ``integer``; ``choices`` lists the values instead (numbers, words, lists such as
    ``[64,64]``).
    """

    low: Optional[float] = None  #: the range's lower bound (inclusive)
    high: Optional[float] = None  #: the range's upper bound (inclusive)
    log: bool = False  #: draw the range on a log scale (low > 0)
    step: Optional[float] = None  #: a grid over the range; null: any value in it
    integer: bool = False  #: whole numbers from the range
    choices: Optional[list[Any]] = None  #: the values to choose from, instead of a range


@dataclass
class SamplerConfig:
    """How trials pick their values (Optuna's sampler); null = Optuna's default."""

    name: str = "tpe"  #: tpe | random
    seed: Optional[int] = None  #: null: another draw every run
    n_startup_trials: Optional[int] = None  #: tpe: random trials before it models the results


@dataclass
class PrunerConfig:
    """When a training trial stops early (Optuna's pruner); null = Optuna's default.

    ``hppo train`` reports each evaluation during training (at its step count); a
    trial whose evaluation is worse than the median of the earlier trials' at the same
    step stops there (``median``).  ``none``: every trial runs to its end.
    """

    name: str = "median"  #: median | none
    n_startup_trials: Optional[int] = None  #: trials that finish before any is pruned
    n_warmup_steps: Optional[int] = None  #: env steps a trial trains before it can be pruned


@dataclass
class SearchConfig:
    """An ``hparams_search`` preset (``conf/hparams_search/<name>.yaml``)."""

    command: str = MISSING  #: the command each trial runs: evaluate | train
    #: its config in every trial (group=option, key=value), before the searched keys
    overrides: list[str] = MISSING
    params: dict[str, SearchParam] = MISSING  #: the searched keys and their spaces
    direction: str = MISSING  #: minimize | maximize the command's objective
    #: the trials the study is to hold (its finished ones count: resume runs the rest)
    n_trials: int = 20
    study_name: Optional[str] = None  #: null: the command's name
    #: an Optuna storage URL (sqlite:///<file>, shared by other runs); null: study.db in
    #: the run folder
    storage: Optional[str] = None
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    pruner: PrunerConfig = field(default_factory=PrunerConfig)
    #: the trials a new study runs first, before its sampler draws (known-good settings to
    #: start from, e.g. RL-Zoo's): each maps searched keys to values; a key left out is drawn
    enqueue: list[dict[str, Any]] = field(default_factory=list)
