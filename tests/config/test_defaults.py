"""Every default lives once: a schema field that mirrors a constructor's argument must
not restate a different default (``None`` = "the constructor's default"), and the yaml
files of ``conf/`` compose, they do not restate a schema's default."""

from __future__ import annotations

import dataclasses
import inspect
from collections.abc import Callable
from pathlib import Path
from typing import Any

import hppo.conf
import optuna
import pytest
import yaml
from omegaconf import MISSING, OmegaConf

from hppo.config import disturbance_schemas, schemas, search_schemas
from hppo.config.commands import COMMAND_SCHEMAS, ProtocolConfig, group_schemas, register_configs
from hppo.controllers.lqr import LQRController
from hppo.controllers.sliding_mode import SlidingModeController
from hppo.controllers.switching import LevelSetSwitch, VerticalitySwitch
from hppo.disturbances import DISTURBANCES
from hppo.envs.tasks import TaskSpec
from hppo.estimation import ESTIMATORS
from hppo.evaluation.protocol import Protocol
from hppo.rl.ppo import PPOSettings

#: schema -> the constructors whose arguments its fields mirror
MIRRORS: list[tuple[type, tuple[Callable[..., Any], ...]]] = [
    (schemas.TaskConfig, (TaskSpec,)),
    (disturbance_schemas.ImpulseConfig, (DISTURBANCES["impulse"],)),
    (disturbance_schemas.SensorNoiseConfig, (DISTURBANCES["sensor_noise"],)),
    (disturbance_schemas.RandomInitConfig, (DISTURBANCES["random_init"],)),
    (disturbance_schemas.ParamMismatchConfig, (DISTURBANCES["param_mismatch"],)),
    (disturbance_schemas.ActuatorConfig, (DISTURBANCES["actuator"],)),
    (disturbance_schemas.TorqueNoiseConfig, (DISTURBANCES["torque_noise"],)),
    (disturbance_schemas.TorqueResponseConfig, (DISTURBANCES["torque_response"],)),
    (disturbance_schemas.MeasurementDelayConfig, (DISTURBANCES["measurement_delay"],)),
    (disturbance_schemas.PulsesConfig, (DISTURBANCES["pulses"],)),
    (disturbance_schemas.TrueParamsConfig, (DISTURBANCES["true_params"],)),
    (ProtocolConfig, (Protocol,)),
    (schemas.KalmanConfig, (ESTIMATORS["kalman"],)),
    (schemas.LQRConfig, (LQRController,)),
    (schemas.SMCConfig, (SlidingModeController,)),
    (schemas.BalancerConfig, (SlidingModeController, LQRController)),
    (schemas.SwitchConfig, (VerticalitySwitch, LevelSetSwitch)),
    (schemas.PPOConfig, (PPOSettings,)),
    (search_schemas.SamplerConfig, (optuna.samplers.TPESampler, optuna.samplers.RandomSampler)),
    (search_schemas.PrunerConfig, (optuna.pruners.MedianPruner,)),
]


def _defaults(fn: Callable[..., Any]) -> dict[str, Any]:
    if dataclasses.is_dataclass(fn):
        return {f.name: f.default if f.default is not dataclasses.MISSING else f.default_factory()  # type: ignore[misc]
                for f in dataclasses.fields(fn)
                if f.default is not dataclasses.MISSING
                or f.default_factory is not dataclasses.MISSING}  # fmt: skip
    params = inspect.signature(fn).parameters.values()
    return {p.name: p.default for p in params if p.default is not inspect.Parameter.empty}


def _same(a: Any, b: Any) -> bool:
    if isinstance(a, list | tuple) and isinstance(b, list | tuple):
        return list(a) == list(b)
    return bool(a == b)


@pytest.mark.parametrize(
    ("schema", "constructors"), MIRRORS, ids=lambda v: getattr(v, "__name__", "")
)
def test_schema_defaults_are_the_constructors(schema: type, constructors: tuple[Any, ...]) -> None:
    mirrored = 0
    for f in dataclasses.fields(schema):
        given = f.default if f.default is not dataclasses.MISSING else None
        if f.default_factory is not dataclasses.MISSING:
            given = f.default_factory()
        for fn in constructors:
            d = _defaults(fn)
            if f.name not in d:
                continue
            mirrored += 1
            assert given is None or given is MISSING or _same(given, d[f.name]), (
                f"{schema.__name__}.{f.name} = {given!r} restates {fn.__name__}'s default "
                f"{d[f.name]!r} differently; make it None"
            )
    assert mirrored, f"{schema.__name__} mirrors no argument of {constructors}: wrong pairing"


def test_the_issue_drifts_are_gone() -> None:
    """param_mismatch runs with the friction the schema documents; actuator does something."""
    pm = DISTURBANCES["param_mismatch"]()
    act = DISTURBANCES["actuator"]()
    assert pm.describe()["friction"] > 0
    assert act.describe()["saturation"] < 1 and act.describe()["noise_std"] > 0


# ---------------------------------------------------- the yaml files only compose

#: values a group option sets over a schema default that is not null: what makes the option
#: that option (``{file: {key: why}}``)
OPTION_CHOICES: dict[str, dict[str, str]] = {
    "controller/smc_paper.yaml": {"variant": "the paper's law is what smc_paper chooses"},
    "disturbance/robust.yaml": {"preset_parts": "robust is combined with the preset's parts"},
    "hparams_search/smc_gains.yaml": {"n_trials": "an evaluation is cheap: twice the trials"},
    "hparams_search/ppo_alone.yaml": {
        "n_trials": "11 searched keys: a few more trials than the default",
        "enqueue": "this search starts from RL-Zoo's settings: its starting points are its own",
    },
}
CONF = Path(hppo.conf.__path__[0])
YAMLS = sorted(str(p.relative_to(CONF)) for p in CONF.rglob("*.yaml"))


def _schema(doc: dict[str, Any], group: str | None) -> type | None:
    """The schema a yaml file's defaults list names (``schema_<name>``), else None."""
    for entry in doc.get("defaults") or []:
        if isinstance(entry, str) and entry.startswith("schema_"):
            name = entry.removeprefix("schema_")
            return COMMAND_SCHEMAS[name] if group is None else group_schemas()[group][name]
    return None


def _chosen_groups(doc: dict[str, Any]) -> set[str]:
    return {str(k).split("@")[0].lstrip("/") for e in doc.get("defaults") or []
            if isinstance(e, dict) for k in e}  # fmt: skip


def _interpolation(value: Any) -> bool:
    return isinstance(value, str) and "${" in value


def _leaves(values: dict[str, Any], defaults: Any, where: str = "") -> list[tuple[str, Any, Any]]:
    """``(dotted key, value, schema default)`` of each value a yaml file sets; into nested
    configs while the schema has one there."""
    out = []
    for key, value in values.items():
        default = getattr(defaults, key, MISSING)
        if dataclasses.is_dataclass(default) and isinstance(value, dict):
            out += _leaves(value, default, f"{where}{key}.")
        else:
            out.append((f"{where}{key}", value, default))
    return out


def restated_defaults(path: str, doc: dict[str, Any]) -> list[str]:
    """What a yaml file of ``conf/`` sets that is a default's business, not composition's.

    A command's primary config only composes: a defaults list, hydra settings,
    interpolations and values of the group options it chooses; any other value belongs in
    its schema (:data:`hppo.config.commands.COMMAND_SCHEMAS`).  A group option may set a
    field whose schema default is null (a choice: ``smc_paper``'s law, a preset's name),
    but not restate a default that is set with another value, unless that value is what
    makes the option (:data:`OPTION_CHOICES`).  An experiment or search preset
    (``@package _global_``) sets values over the command's by design: not checked.
    """
    group = None if "/" not in path else path.rsplit("/", 1)[0]
    if group in ("hydra/launcher",):
        return []
    schema = _schema(doc, group)
    values = {k: v for k, v in doc.items() if k not in ("defaults", "hydra")}
    if group is None:
        if schema is None:  # base.yaml: hydra settings only
            return [f"{k}: {v!r} (not composition)" for k, v in values.items()]
        groups = _chosen_groups(doc)
        ours = {k: v for k, v in values.items() if k not in groups}  # robustness: plant.preset
        return [f"{key}: {value!r} {'restates' if _same(value, default) else 'differs from'} "
                f"{schema.__name__}.{key} = {default!r}: a default lives in the schema"
                for key, value, default in _leaves(ours, schema())
                if not _interpolation(value)]  # fmt: skip
    if schema is None:  # a global preset (experiment=..., hparams_search=...)
        return []
    allowed = OPTION_CHOICES.get(path, {})
    return [f"{key}: {value!r} (the schema's default: {default!r})"
            for key, value, default in _leaves(values, schema())
            if key not in allowed and default is not None and default != MISSING
            and not _interpolation(value) and not _same(value, default)]  # fmt: skip


@pytest.mark.parametrize("path", YAMLS)
def test_no_yaml_restates_a_schema_default(path: str) -> None:
    doc = yaml.safe_load((CONF / path).read_text()) or {}
    problems = restated_defaults(path, doc)
    assert not problems, f"conf/{path}: " + "; ".join(problems)


def test_the_check_finds_a_restated_default() -> None:
    """The drift the check exists for: a command's yaml with its own budget, an option that
    restates a set default differently; and what it lets through."""
    train = {"defaults": ["base", "schema_train", {"plant": "acrobot"}, "_self_"]}
    assert restated_defaults("train.yaml", {**train, "total_steps": 100_000}) == [
        "total_steps: 100000 differs from TrainConfig.total_steps = None: a default lives "
        "in the schema"
    ]
    assert restated_defaults("train.yaml", {**train, "seed": 0})  # the same value: still
    ok = {**train, "plant": {"preset": "realaigym"}, "seed": "${oc.env:SEED}"}
    assert restated_defaults("train.yaml", ok) == []
    smc = {"defaults": ["schema_smc", "_self_"]}
    assert restated_defaults("controller/smc.yaml", {**smc, "eta": 3.0}) == []  # null: a choice
    assert restated_defaults("controller/smc.yaml", {**smc, "variant": "paper"}) == [
        "variant: 'paper' (the schema's default: 'designed')"
    ]
    energy = {"defaults": ["schema_energy", "_self_"], "switch": {"kind": "verticality"}}
    assert restated_defaults("controller/energy.yaml", energy) == [
        "switch.kind: 'verticality' (the schema's default: 'levelset')"
    ]


@pytest.mark.parametrize("command", sorted(COMMAND_SCHEMAS))
def test_a_composed_command_is_its_schema_and_its_groups(command: str) -> None:
    """Composed as typed, every value outside the chosen groups is the schema's default
    (or an interpolation the primary config makes): nothing else sets one."""
    from hydra import compose, initialize_config_module

    register_configs()
    with initialize_config_module("hppo.conf", version_base="1.3"):
        cfg = compose(command, return_hydra_config=True)
    groups = {str(g) for g in cfg.hydra.runtime.choices if not str(g).startswith("hydra")}
    ours = OmegaConf.to_container(cfg, resolve=False)
    theirs = OmegaConf.to_container(OmegaConf.structured(COMMAND_SCHEMAS[command]))
    assert isinstance(ours, dict) and isinstance(theirs, dict)

    def walk(a: Any, b: Any, where: str) -> list[str]:
        if isinstance(a, dict) and isinstance(b, dict):
            return [p for k in a for p in walk(a[k], b.get(k, MISSING), f"{where}{k}.")]
        return [] if _interpolation(a) or _same(a, b) else [f"{where[:-1]}: {a!r} vs {b!r}"]

    diff = [p for k in ours if k != "hydra" and k not in groups
            for p in walk(ours[k], theirs.get(k, MISSING), f"{k}.")]  # fmt: skip
    assert not diff, diff


def test_train_budget_and_stop_rule_follow_the_plant_and_preset() -> None:
    from omegaconf import OmegaConf

    from hppo.config.commands import AUTO, STOP_AT, TOTAL_STEPS, TrainConfig, preset_training
    from hppo.plants import make_plant
    from hppo.rl.stopping import STOP_METRIC

    schema = OmegaConf.structured(TrainConfig)
    assert schema.total_steps is None and schema.stop_metric == AUTO

    def resolved(plant: Any, **given: Any) -> tuple[Any, Any, Any]:
        cfg = OmegaConf.merge(schema, given)
        out = preset_training(cfg, plant)
        assert cfg.total_steps == given.get("total_steps")  # the config given is not changed
        return out.total_steps, out.stop_metric, out.stop_at

    rg, paper = make_plant("acrobot", "realaigym"), make_plant("acrobot", "paper")
    pendubot = make_plant("pendubot")  # its default preset: realaigym
    assert resolved(paper) == (TOTAL_STEPS, STOP_METRIC, STOP_AT)
    assert resolved(rg) == (500_000, None, None)  # its budget, no stop rule
    assert resolved(pendubot) == (1_000_000, None, None)  # its budget, no stop rule
    assert resolved(pendubot, stop_at=0.9) == (1_000_000, STOP_METRIC, 0.9)
    # what is typed wins: a budget, a bar (with the usual metric), a metric, no rule
    assert resolved(rg, total_steps=123) == (123, None, None)
    assert resolved(rg, stop_at=0.9) == (500_000, STOP_METRIC, 0.9)
    assert resolved(paper, stop_at=None) == (TOTAL_STEPS, None, None)
    assert resolved(rg, stop_metric="eval/min_success_rate") == (
        500_000, "eval/min_success_rate", STOP_AT)  # fmt: skip
    assert resolved(paper, stop_metric=None, stop_at=None) == (TOTAL_STEPS, None, None)
