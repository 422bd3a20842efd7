"""A search's checks, and the config its trials share (:mod:`hppo.config.search_schemas`).

:func:`check_search` refuses a preset that cannot run (an unknown command, direction,
sampler or pruner, a range upside down) with one line naming the key;
:func:`command_config` composes the command's config every trial starts from and checks
that each searched key is one of its settings and that it names an objective;
:func:`param_override` writes a trial's value as the override the command reads.
Both :mod:`hppo.commands.tune` and the CLI's first checks (:mod:`hppo.cli.checks`) call
them, so a bad preset stops before the study starts.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hppo.config.base import ConfigError
from hppo.config.search_schemas import DIRECTIONS, PRUNERS, SAMPLERS, TUNABLE
from hppo.validation import count


def _one_of(key: str, value: Any, allowed: Sequence[str]) -> str:
    if str(value) not in allowed:
        raise ConfigError(f"hparams_search.{key}={value!r}: choose one of {', '.join(allowed)}")
    return str(value)


def _number(key: str, value: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    if not math.isfinite(v):
        raise ConfigError(f"hparams_search.params.{key} must be a finite number, got {value!r}")
    return v


def check_param(key: str, param: Any) -> None:
    """Refuse a search space Optuna cannot draw from (one line naming the key)."""
    where = f"hparams_search.params.{key}"
    if param.get("choices") is not None:
        if param.get("low") is not None or param.get("high") is not None:
            raise ConfigError(f"{where}: give choices or a range (low, high), not both")
        if len(param.choices) == 0:
            raise ConfigError(f"{where}.choices is empty: list the values to choose from")
        return
    if param.get("low") is None or param.get("high") is None:
        raise ConfigError(f"{where}: give a range (low and high) or a list of choices")
    low, high = _number(f"{key}.low", param.low), _number(f"{key}.high", param.high)
    if low > high:
        raise ConfigError(f"{where}: low={low:g} is above high={high:g}")
    if param.get("log") and low <= 0:
        raise ConfigError(f"{where}: a log range needs low > 0, got low={low:g}")
    step = param.get("step")
    if step is not None and (param.get("log") or _number(f"{key}.step", step) <= 0):
        raise ConfigError(f"{where}.step={step!r}: a step must be > 0, on a range without log")
    if param.get("integer") and not (low.is_integer() and high.is_integer()):
        raise ConfigError(f"{where}: an integer range needs whole bounds, got {low:g}, {high:g}")


def check_search(search: Any) -> None:
    """Refuse a search that cannot run: ConfigError, one line naming the key and the fix."""
    _one_of("command", search.command, TUNABLE)
    _one_of("direction", search.direction, DIRECTIONS)
    _one_of("sampler.name", search.sampler.name, SAMPLERS)
    _one_of("pruner.name", search.pruner.name, PRUNERS)
    try:
        count("hparams_search.n_trials", search.n_trials)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    if not search.params:
        raise ConfigError("hparams_search.params is empty: give the keys to search, e.g. "
                          "controller.k: {low: 1, high: 100, log: true}")  # fmt: skip
    for key, param in search.params.items():
        check_param(str(key), param)
    for i, start in enumerate(search.get("enqueue") or []):
        for key, value in start.items():
            check_start(f"hparams_search.enqueue[{i}].{key}", search.params.get(key), value)


def check_start(where: str, param: Any, value: Any) -> None:
    """Refuse a value of an enqueued trial that its key's space does not hold."""
    if param is None:
        raise ConfigError(f"{where}: not a searched key; enqueue values of hparams_search.params")
    if param.get("choices") is not None:
        if json.dumps(plain(value)) not in choice_texts(param.choices):
            raise ConfigError(f"{where}={plain(value)!r} is not one of its choices "
                              f"{choice_texts(param.choices)}")  # fmt: skip
        return
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = math.nan
    if not float(param.low) <= number <= float(param.high):  # NaN too
        raise ConfigError(f"{where}={number:g} is outside its range "
                          f"[{float(param.low):g}, {float(param.high):g}]")  # fmt: skip


def command_config(search: Any, extra: Sequence[str] = ()) -> DictConfig:
    """The command's config every trial starts from: the preset's overrides, then ``extra``.

    Raises ConfigError when it does not compose, when a searched key is not one of its
    settings, or when it names no objective (``objective.metric``).
    """
    from hppo.config.compose import compose

    cfg = compose(str(search.command), [*search.overrides, *extra], by="hppo tune")
    for key in search.params:
        node, _, leaf = str(key).rpartition(".")
        parent = OmegaConf.select(cfg, node, default=None) if node else cfg
        if not isinstance(parent, DictConfig) or leaf not in parent:
            raise ConfigError(f"hparams_search.params: {key!r} is not a setting of the "
                              f"{search.command} config; search one of its keys "
                              f"(`hppo {search.command} --help` lists them)")  # fmt: skip
    if cfg.get("objective") is None or cfg.objective.get("metric") is None:
        raise ConfigError("the search has no objective: add objective.metric=<a key of the "
                          f"{search.command} result> to hparams_search.overrides")  # fmt: skip
    return cfg


def plain(value: Any) -> Any:
    """A config value as plain Python (lists and dicts of numbers and words)."""
    return OmegaConf.to_container(value, resolve=True) if OmegaConf.is_config(value) else value


def param_override(key: str, value: Any) -> str:
    """``key=value`` as Hydra reads it back (lists, words and numbers in JSON).

    >>> param_override("ppo.pi_layers", [64, 64])
    'ppo.pi_layers=[64, 64]'
    >>> param_override("controller.k", 2.5)
    'controller.k=2.5'
    """
    return f"{key}={json.dumps(plain(value))}"


def choice_texts(choices: Any) -> list[str]:
    """A categorical space's choices as the text Optuna stores (JSON; lists are no choice)."""
    return [json.dumps(plain(c)) for c in choices]


def from_choice(text: str) -> Any:
    """A choice's value from its text (:func:`choice_texts`)."""
    return json.loads(text)
