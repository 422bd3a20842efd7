"""Config -> objects: plants, tasks, disturbances and controllers from a composed config.

The only place that turns a composed config into plants, tasks, disturbances and
controllers (library code takes typed objects).

``evaluate``, ``compare``, ``train`` and ``linearize`` all build their objects
here, so a default lives in one place: a config field that is ``None`` means
"the constructor's default" and is not passed on.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import TYPE_CHECKING, Any

from omegaconf import DictConfig, OmegaConf

from hppo.config.base import ConfigError, given, wrap
from hppo.config.controllers import build_balancer, build_switch
from hppo.config.plain import as_dict
from hppo.controllers.base import Controller
from hppo.disturbances import Disturbance, RandomInit, make_disturbance
from hppo.estimation import Estimator, make_estimator
from hppo.plants import Plant, make_plant
from hppo.task_spec import TaskSpec

if TYPE_CHECKING:
    from hppo.evaluation.protocol import Protocol


def build_plant(cfg: Any) -> Plant[Any]:
    """The plant of a ``plant`` section: its ``preset`` (default ``paper``), the fields set over it.

    Raises
    ------
    ConfigError
        For a bad or unknown field, naming the section.
    """
    d = as_dict(cfg)
    kw = given(d, drop=("name", "preset"))
    if "velocity_limit" in kw:
        kw["velocity_limit"] = tuple(kw["velocity_limit"])
    return wrap("plant", make_plant, d["name"], d.get("preset", "paper"), **kw)  # type: ignore[no-any-return]


def build_task(cfg: Any) -> TaskSpec:
    """The :class:`~hppo.task_spec.TaskSpec` of a ``task`` section: the fields set, else defaults.

    Raises
    ------
    ConfigError
        For an unknown field (listing the valid ones) or a bad value.
    """
    d = given(as_dict(cfg), drop=())
    for k in ("acrobot_weights", "cartpole_weights"):
        if k in d:
            d[k] = tuple(d[k])
    fields = {f.name for f in dataclasses.fields(TaskSpec)}
    unknown = sorted(set(d) - fields)
    if unknown:
        raise ConfigError(f"task: unknown field(s) {unknown}; valid: {sorted(fields)}")
    return wrap("task", TaskSpec, **d)  # type: ignore[no-any-return]


def build_disturbance(cfg: Any, plant: Plant[Any] | None = None) -> Disturbance:
    """The disturbance of a ``disturbance`` section.

    A ``combined`` one with ``preset_parts: true`` (``robust``) also gets ``plant``'s
    preset components (:func:`hppo.disturbances.combined.preset_parts`), so it needs the
    plant.
    """
    from hppo.disturbances.combined import preset_parts

    d = as_dict(cfg)
    name = d.pop("name")
    if name == "combined":
        with_preset = bool(d.pop("preset_parts", False))
        parts = {k: given(v) for k, v in d.items() if v is not None}
        if with_preset:
            if plant is None:
                raise ConfigError("disturbance combined with preset_parts needs the plant")
            from hppo.config.disturbance_schemas import CombinedConfig

            order = [f.name for f in dataclasses.fields(CombinedConfig)
                     if f.name not in ("name", "preset_parts")]  # fmt: skip
            parts = wrap("disturbance", preset_parts, plant, parts, order)
        if not parts:
            raise ConfigError(
                f"disturbance combined: set at least one component ({', '.join(f for f in d)})"
            )
        return wrap("disturbance", make_disturbance, "combined", parts=parts)  # type: ignore[no-any-return]
    return wrap(f"disturbance {name}", make_disturbance, name, **given(d))  # type: ignore[no-any-return]


def build_estimator(cfg: Any) -> Estimator:
    """The estimator of an ``estimator`` section; a config without one gets ``none``."""
    if cfg is None:
        return make_estimator("none")
    d = as_dict(cfg)
    name = d.get("name", "none")
    return wrap(f"estimator {name}", make_estimator, name, **given(d))  # type: ignore[no-any-return]


def build_controller(plant: Plant[Any], cfg: Any, *, action: str = "continuous") -> Controller:
    """A controller that needs no trained model from its config section.

    Built by its registry entry (:mod:`hppo.config.registry`).

    PPO and the hybrid need a trained model: :func:`load_controller`.
    """
    from hppo.config.registry import CONTROLLERS, controller_entry

    d = as_dict(cfg)
    name = d["name"]
    entry = controller_entry(name)
    if action not in entry.actions:
        raise ConfigError(
            f"controller {name!r} outputs a continuous force/torque and cannot drive a "
            f"{action!r} action space; use task.action=continuous, or controller=ppo/hybrid "
            "for discrete actions"
        )
    if entry.build is None:
        built = sorted(n for n, e in CONTROLLERS.items() if e.build is not None)
        raise ConfigError(
            f"controller {name!r} cannot be built here; controllers without a model are "
            f"{built} ({name} needs model=<trained run>)"
        )
    return wrap(f"controller {name}", entry.build, plant, d)  # type: ignore[no-any-return]


def load_controller(
    plant: Plant[Any],
    task_spec: TaskSpec,
    controller_cfg: Any,
    model_path: str | Path,
    *,
    trust_model: bool = False,
    estimator: str | None = None,
) -> Controller:
    """A trained PPO (``name: ppo``) or the hybrid (``name: hybrid``) from a model folder.

    Parameters
    ----------
    plant : Plant
        The controller's plant model.
    task_spec : TaskSpec
        Its ``action`` must be the one the model was trained with.
    controller_cfg : dict or DictConfig
        ``{"name": "ppo"}`` or ``{"name": "hybrid", "balancer": {...}, "switch": {...}}``
        (shapes of ``BalancerConfig`` and ``SwitchConfig``).
    model_path : path
        A model folder (a train run folder, its ``best/``, a checkpoint) or a file in it.
    trust_model : bool
        Also load a legacy folder (SB3 ``model.zip`` / ``vecnormalize.pkl``), which
        runs code stored in its pickles: only for files you trust.
    estimator : str, optional
        The estimator it will read from, checked against the one it was trained with.

    Returns
    -------
    PPOController, or SwitchedController(PPO swing-up, balancer, rule).

    Raises
    ------
    ConfigError
        No model there, one that cannot be loaded safely (damaged, inconsistent, or
        legacy without ``trust_model``), or one that does not fit the plant / action space.
    """
    from hppo.controllers.switched import SwitchedController
    from hppo.rl.model_format import ModelFileError, model_folder, read_meta
    from hppo.rl.policy import ModelMismatch, PPOController, check_fits

    cfg = as_dict(controller_cfg)
    name = cfg.get("name")
    if name not in ("ppo", "hybrid"):
        raise ConfigError(
            f"load_controller: controller.name must be 'ppo' or 'hybrid', got {name!r}"
        )
    try:
        folder = model_folder(model_path)

        def fits(meta: dict[str, Any]) -> list[str]:
            return check_fits(meta, plant, task_spec, str(folder), estimator=estimator,
                              allow_mismatch=bool(cfg.get("allow_mismatch")),
                              controller=str(name))  # fmt: skip

        # checked before loading (torch); without a meta file the loader says what it is
        meta = read_meta(folder)
        allowed = fits(meta) if meta else []
        ppo = PPOController.from_folder(plant, folder, trust_model=trust_model)
        if not meta:  # a legacy model, trusted: what it records
            allowed = fits(ppo.meta)
        if allowed:
            ppo.meta["mismatch"] = allowed
    except (ModelFileError, ModelMismatch) as e:
        raise ConfigError(f"controller {name}: {e}") from None
    if name == "ppo":
        return ppo
    from hppo.config.schemas import BalancerConfig, SwitchConfig

    balancer = build_balancer(plant, cfg.get("balancer") or dataclasses.asdict(BalancerConfig()))
    rule = build_switch(plant, cfg.get("switch") or dataclasses.asdict(SwitchConfig()))
    return SwitchedController(plant, ppo, balancer, rule)


def controller_label(cfg: Any) -> str:
    """``smc_paper`` for the paper's SMC variant, else the controller's name."""
    from hppo.controllers.sliding_mode import DESIGNED

    name = str(cfg.name)
    variant = cfg.get("variant") if hasattr(cfg, "get") else None
    return f"{name}_{variant}" if variant not in (None, DESIGNED) else name


def build_evaluation(
    cfg: DictConfig, *, balancer_from_hanging: bool = False
) -> tuple[Plant[Any], TaskSpec, Disturbance, Any, Estimator]:
    """Plant, task, disturbance, controller and estimator of an ``evaluate`` config, checked.

    Raises :class:`ConfigError` when the controller cannot drive the task
    (e.g. a classical controller on discrete actions) or PPO / the hybrid
    lack a model.  The estimator's settings are checked before the controller is
    designed or loaded (which imports python-control, or torch).  ``balancer_from_hanging``:
    run a balance-only controller from hanging all the same (compare's claims ledger
    measures the paper's "SMC alone from hanging").
    """
    plant = build_plant(cfg.plant)
    spec = build_task(cfg.task)
    disturbance = build_disturbance(cfg.disturbance, plant)
    estimator = build_estimator(cfg.get("estimator"))
    if not balancer_from_hanging:
        refuse_balancer_from_hanging(cfg, spec)
    controller = config_controller(cfg, plant, spec)
    return plant, spec, disturbance, controller, estimator


def estimator_name(cfg: Any) -> str | None:
    """The name of ``cfg``'s estimator (None: the config has no ``estimator`` section)."""
    est = cfg.get("estimator")
    return None if est is None else str(est.name)


def refuse_balancer_from_hanging(cfg: DictConfig, spec: TaskSpec) -> None:
    """A ConfigError if ``cfg``'s controller only balances and the task ``spec`` starts hanging.

    It would run, and fail every episode: a silent 0 % (the evaluation's and the
    robustness protocol's check; an export of a balancer is fine).
    """
    from hppo.config.registry import controller_entry

    name = str(cfg.controller.name)
    if spec.name != "balance" and not controller_entry(name).swings_up:
        balance = "run it with task=balance (from near upright), or " if "task" in cfg else ""
        raise ConfigError(
            f"controller {name} only balances: from hanging ({spec.name}) it cannot succeed; "
            f"{balance}swing up with controller=energy or a trained controller=hybrid"
        )


def config_controller(cfg: DictConfig, plant: Plant[Any], spec: TaskSpec) -> Any:
    """The controller of a command's config for ``plant`` and the task ``spec``.

    From ``controller``, ``model`` and ``trust_model``: classical, or loaded from the
    trained model.
    """
    from hppo.config.registry import controller_entry

    name = str(cfg.controller.name)
    if controller_entry(name).learned:
        model = cfg.get("model") or cfg.controller.get("model")
        if model is None:
            raise ConfigError(
                f"controller {name} needs a trained model: model=<run folder, its best/ or a "
                "checkpoint>"
            )
        controller = load_controller(plant, spec, cfg.controller, Path(str(model)),
                                     trust_model=bool(cfg.get("trust_model")),
                                     estimator=estimator_name(cfg))  # fmt: skip
    else:
        controller = build_controller(plant, cfg.controller, action=spec.action)
    kinds = getattr(controller, "action_kinds", None)
    if kinds is not None and spec.action not in kinds:
        raise ConfigError(
            f"controller {name!r} drives {list(kinds)} action spaces, not task.action="
            f"{spec.action!r}"
        )
    return controller


def build_protocol(cfg: Any) -> Protocol:
    """:class:`Protocol` from a ``protocol`` config section (null: the published value)."""
    from hppo.evaluation.protocol import Protocol

    d = as_dict(cfg)
    name = d.pop("name", "realaigym")
    if name != "realaigym":
        raise ConfigError(f"protocol.name: unknown protocol {name!r}; choose realaigym")
    given: dict[str, Any] = {str(k): tuple(v) if isinstance(v, list) else v
                             for k, v in d.items() if v is not None}  # fmt: skip
    try:
        return Protocol(**given)
    except (TypeError, ValueError) as e:
        raise ConfigError(str(e)) from None


def build_ppo_settings(cfg: DictConfig) -> Any:
    """The PPO settings of a ``train`` config's ``ppo`` section.

    A :class:`hppo.rl.settings.PPOSettings`: ``preset`` first, the fields set override it.
    """
    from hppo.rl.settings import PPOSettings

    node = OmegaConf.select(cfg, "ppo", default=None)
    d = {} if node is None else as_dict(node)
    preset = d.pop("preset", None) or None  # None: PPOSettings' default preset
    try:
        return PPOSettings.from_preset(preset, **d)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def eval_scenario(name: str) -> Disturbance:
    """An evaluation scenario of ``hppo train`` by name, with its defaults (``disturbance=<name>``).

    Raises ConfigError (``eval_scenarios: ...``) for a name that is not a disturbance.
    """
    try:
        return make_disturbance(str(name))
    except (TypeError, ValueError) as e:
        raise ConfigError(f"eval_scenarios: {e}") from None


def check_scenarios(names: Any) -> None:
    """Every name of ``eval_scenarios`` is a scenario, also when no evaluation runs."""
    for name in names or ():
        eval_scenario(str(name))


def check_shaping(bonus: Any, lookahead: Any) -> None:
    """``shaping_bonus`` in [0, 1e6] and ``shaping_lookahead`` in (0, 1000] s where given.

    Checked whether or not the run reads them (PPO alone does not), so no nonsense passes.
    """
    from hppo.validation import positive

    if bonus is not None and positive("shaping_bonus", bonus, allow_zero=True) > 1e6:
        raise ConfigError(f"shaping_bonus must be at most 1e6, got {bonus!r}")
    if lookahead is not None and positive("shaping_lookahead", lookahead, "s") > 1e3:
        raise ConfigError(f"shaping_lookahead must be at most 1000 s, got {lookahead!r}")


def check_balance_starts(spec: TaskSpec, disturbance: Disturbance) -> None:
    """Refuse a random start that would put most balance episodes past their angle limit."""
    parts = getattr(disturbance, "parts", [disturbance])
    spread = max((p.spreads[0] for p in parts if isinstance(p, RandomInit)), default=0.0)
    if spec.name == "balance" and math.degrees(spread) >= spec.angle_limit:
        raise ConfigError(
            f"disturbance {disturbance.name!r} starts balance episodes up to "
            f"{math.degrees(spread):.0f} deg off upright, past task.angle_limit="
            f"{spec.angle_limit:g} deg (the default disturbance=robust is for the swing-up "
            "tasks); use disturbance=none, or a smaller random_init.angle"
        )


def check_compare(cfg: DictConfig) -> None:
    """A ``compare`` config's sizes, scenarios and stop metrics, before anything is built."""
    from pathlib import Path

    from hppo.config import paper
    from hppo.rl.stopping import check_metric  # torch-free
    from hppo.validation import count, positive

    if cfg.get("plant") and str(cfg.plant.name) not in cfg.compare:
        raise ConfigError(f"hppo compare reproduces the paper's tables, of {sorted(cfg.compare)}, "
                          f"not of the {cfg.plant.name}: use hppo evaluate, train or robustness "
                          f"plant={cfg.plant.name}")  # fmt: skip
    for key, least in (("seeds", 1), ("episodes", 1), ("noise_episodes", 0), ("workers", 1)):
        count(key, cfg[key], least)
    for scale in cfg.noise_scales or ():
        positive("noise_scales: each scale", scale)
    # also with gif=false: no nonsense passes; an animation of an episode, at most 10 minutes
    if positive("gif_seconds", cfg.gif_seconds, "s") > 600:
        raise ConfigError(f"gif_seconds must be at most 600 s, got {cfg.gif_seconds!r}")
    cache = Path(str(cfg.model_cache)).expanduser()
    blocker = next((p for p in (cache, *cache.parents) if p.exists()), None)
    if blocker is not None and not blocker.is_dir():
        raise ConfigError(f"model_cache={str(cfg.model_cache)!r}: {blocker} is a file, not a "
                          "folder; give a folder for the trained models (default "
                          "outputs/models)")  # fmt: skip
    bad = [s for s in cfg.scenarios if s not in paper.SCENARIOS]
    if bad or "none" not in cfg.scenarios:
        raise ConfigError(
            f"compare.scenarios must include none and be among {', '.join(paper.SCENARIOS)}; "
            f"got {list(cfg.scenarios)}"
        )
    for plant, protocols in cfg.compare.items():
        for name in ("main", "convergence"):  # the learner protocols
            proto = protocols.get(name)
            if proto is None:
                continue
            check_metric(proto.stop_metric, f"compare.{plant}.{name}.stop_metric")
            for key, least in (("total_steps", 1), ("n_envs", 1), ("action_repeat", 1),
                               ("eval_every", 0), ("eval_episodes", 0)):  # fmt: skip
                if proto.get(key) is not None:  # before any training starts
                    count(f"compare.{plant}.{name}.{key}", proto[key], least)
