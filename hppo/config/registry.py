"""The registry: a name → its class and its config schema, for every swappable part.

As Stable-Baselines3's ``policy_aliases`` and Gymnasium's registry, one line makes a
controller a choice of every command (``controller=<name>``) and of ``hppo compare``'s
``controllers``, and a plant, disturbance or estimator the option ``plant=<name>``,
``disturbance=<name>`` or ``estimator=<name>``::

    register_controller("pd", PDController)
    register_disturbance("gust", Gust)

The schema is derived from the class's constructor when none is given: one field per
keyword after ``plant``, each ``None`` (= the constructor's default, the project's rule
for schemas), typed as annotated; Hydra then checks a misspelt key or a wrong type when
the config is composed.  Without a ``conf/controller/<name>.yaml`` the option is stored
in Hydra's ConfigStore as ``controller/<name>`` (:func:`store_options`).

A plant, disturbance or estimator is built by its layer's factory
(:func:`hppo.plants.make_plant`, :func:`hppo.disturbances.make_disturbance`,
:func:`hppo.estimation.make_estimator`) from that layer's name → class map, which
registering here fills: the lower layers know no config, this one holds the schemas.  A
schema is derived from the constructor when none is given (each keyword a field,
``None``); a plant's must be given (its parameters are a dataclass, not keywords).

The built-ins are registered by :mod:`hppo.config.controllers` (lqr, smc, energy, ppo,
hybrid) and :mod:`hppo.config.options` (the plants, disturbances and estimators), which
:func:`hppo.config.commands.group_schemas` imports.  ``hppo --help`` lists the options that
have a ``.yaml`` file (it reads no Python, to answer at once).
"""

from __future__ import annotations

import dataclasses
import importlib.resources
import inspect
import typing
from collections.abc import Callable, Mapping
from typing import Any, Optional

from hppo.config.base import given
from hppo.config.schemas import ControllerConfig

#: builds a controller from the plant and its plain config section (``name`` included)
Build = Callable[[Any, dict[str, Any]], Any]


@dataclasses.dataclass(frozen=True)
class ControllerEntry:
    """One registered controller.

    Attributes
    ----------
    name : str
        Its ``controller=<name>``.
    schema : type
        Its config dataclass (a :class:`~hppo.config.schemas.ControllerConfig`).
    build : callable or None
        ``build(plant, section) -> Controller``; None for a learned controller (built
        from a trained model by :func:`hppo.config.builders.load_controller`).
    swings_up : bool
        It starts from hanging (``swingup_balance``); else it balances only and compare
        evaluates it on ``balance`` from near upright.
    learned : bool
        It needs a trained model (``model=<run>``): ``hppo compare`` trains it.
    label : str
        Its name in tables and figures (the paper's controllers take theirs from
        :data:`hppo.config.paper.LABELS`).
    actions : tuple of str
        The action spaces it can drive (``task.action``): "continuous", "discrete".
    """

    name: str
    schema: type
    build: Build | None
    swings_up: bool
    learned: bool = False
    label: str = ""
    actions: tuple[str, ...] = ("continuous",)


#: name -> entry, in registration order (the order of ``hppo compare``'s columns)
CONTROLLERS: dict[str, ControllerEntry] = {}


def _annotation(cls: type, param: inspect.Parameter) -> Any:
    """``Optional[<annotation>]`` of a constructor keyword (Any when it has none)."""
    try:
        hints = typing.get_type_hints(cls.__init__)  # type: ignore[misc]
    except Exception:  # an annotation that does not resolve here: leave the type to the class
        hints = {}
    hint = hints.get(param.name, Any)
    return Optional[hint] if hint is not Any else Any


def schema_of(name: str, cls: type, base: type = ControllerConfig, skip: int = 2) -> type:
    """A config dataclass for ``cls``'s constructor keywords.

    One field per keyword after the first ``skip`` parameters (``self, plant`` for a
    controller, ``self`` for a disturbance or an estimator), each defaulting to None (the
    constructor's default), on top of ``base``'s ``name``.
    """
    fields: list[tuple[str, Any, Any]] = [("name", str, dataclasses.field(default=name))]
    for p in list(inspect.signature(cls.__init__).parameters.values())[skip:]:  # type: ignore[misc]
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        fields.append((p.name, _annotation(cls, p), dataclasses.field(default=None)))
    title = "".join(part.title() for part in name.split("_"))
    return dataclasses.make_dataclass(f"{title}Config", fields, bases=(base,))


def _construct(cls: type) -> Build:
    def build(plant: Any, section: dict[str, Any]) -> Any:
        return cls(plant, **given(section))

    return build


def register_controller(
    name: str,
    cls: type | None = None,
    *,
    schema: type | None = None,
    build: Build | None = None,
    swings_up: bool = False,
    learned: bool = False,
    label: str | None = None,
    actions: tuple[str, ...] | None = None,
) -> ControllerEntry:
    """Make ``controller=<name>`` a choice of every command.

    Parameters
    ----------
    name : str
        The option's name.
    cls : type, optional
        A :class:`~hppo.controllers.base.Controller` subclass built as ``cls(plant,
        **set fields)``; its schema is derived from the constructor unless ``schema``.
    schema : type, optional
        The config dataclass (default: :func:`schema_of` ``cls``).
    build : callable, optional
        ``build(plant, section)`` instead of ``cls(plant, ...)``.
    swings_up, learned, label, actions
        See :class:`ControllerEntry` (``actions`` default: ``cls.action_kinds``, else
        continuous).

    Raises
    ------
    ValueError
        The name is taken, or neither ``cls`` nor ``build`` nor ``learned`` says how to
        build it.
    """
    if name in CONTROLLERS:
        raise ValueError(f"controller {name!r} is registered already")
    if build is None and cls is not None:
        build = _construct(cls)
    if build is None and not learned:
        raise ValueError(f"register_controller({name!r}): give its class or a build function")
    if schema is None:
        if cls is None:
            raise ValueError(f"register_controller({name!r}): give its class or its schema")
        schema = schema_of(name, cls)
    if actions is None:
        actions = tuple(getattr(cls, "action_kinds", ("continuous",)))
    entry = ControllerEntry(name, schema, build, swings_up, learned, label or name, actions)
    CONTROLLERS[name] = entry
    return entry


def unregister_controller(name: str) -> None:
    """Remove a registered controller (tests register toy ones)."""
    CONTROLLERS.pop(name, None)


def controller_entry(name: str, section: str = "controller") -> ControllerEntry:
    """The entry of ``name``; a one-line ConfigError naming the choices otherwise."""
    from hppo.config.base import ConfigError

    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ConfigError(
            f"{section}: unknown controller {name!r}; choose one of {sorted(CONTROLLERS)}"
        ) from None


def option_entry(option: str, section: str = "controller") -> ControllerEntry:
    """The entry the ``controller=<option>`` builds.

    Its own, or, for a yaml option on another's schema (``smc_paper``: ``schema_smc``, the
    paper's variant), that one's; a one-line ConfigError naming the choices otherwise.
    """
    import yaml

    if option in CONTROLLERS:
        return CONTROLLERS[option]
    path = importlib.resources.files("hppo.conf") / "controller" / f"{option}.yaml"
    if path.is_file():
        defaults = (yaml.safe_load(path.read_text(encoding="utf-8")) or {}).get("defaults", [])
        for d in defaults:
            if isinstance(d, str) and d.startswith("schema_") and d[7:] in CONTROLLERS:
                return CONTROLLERS[d[7:]]
    return controller_entry(option, section)


def controller_schemas() -> Mapping[str, type]:
    """Name -> config schema of every registered controller (Hydra's ``schema_<name>``)."""
    return {name: e.schema for name, e in CONTROLLERS.items()}


# ------------------------------------------------------ plants, disturbances, estimators


@dataclasses.dataclass(frozen=True)
class OptionEntry:
    """One registered plant, disturbance or estimator.

    Attributes
    ----------
    group : str
        ``plant``, ``disturbance`` or ``estimator``.
    name : str
        Its ``<group>=<name>``.
    cls : type
        The class its layer's factory builds.
    schema : type
        Its config dataclass.
    """

    group: str
    name: str
    cls: type
    schema: type


#: group -> name -> entry, in registration order
OPTIONS: dict[str, dict[str, OptionEntry]] = {"plant": {}, "disturbance": {}, "estimator": {}}


def _classes(group: str) -> dict[str, Any]:
    """The name -> class map of ``group``'s layer, the one its factory builds from."""
    if group == "plant":
        from hppo.plants import PLANTS

        return PLANTS  # type: ignore[return-value]
    if group == "disturbance":
        from hppo.disturbances import DISTURBANCES

        return DISTURBANCES  # type: ignore[return-value]
    from hppo.estimation import ESTIMATORS

    return ESTIMATORS  # type: ignore[return-value]


def _register(group: str, name: str, cls: type, schema: type | None, base: type) -> OptionEntry:
    if group not in OPTIONS:
        raise ValueError(f"no registry for the group {group!r}; one of {sorted(OPTIONS)}")
    classes = _classes(group)
    if name in OPTIONS[group] or classes.get(name, cls) is not cls:
        raise ValueError(f"{group} {name!r} is registered already")
    if schema is None:
        schema = schema_of(name, cls, base=base, skip=1)
    if not (isinstance(schema, type) and issubclass(schema, base)):
        raise ValueError(f"register_{group}({name!r}): its schema must subclass {base.__name__}")
    classes[name] = cls
    entry = OptionEntry(group, name, cls, schema)
    OPTIONS[group][name] = entry
    return entry


def register_plant(name: str, cls: type, schema: type) -> OptionEntry:
    """Make ``plant=<name>`` a choice of every command.

    Parameters
    ----------
    name : str
        The option's name (the plant's ``name``).
    cls : type
        A :class:`~hppo.plants.Plant` subclass, built by ``cls.from_preset(preset, ...)``.
    schema : type
        Its config dataclass, a :class:`~hppo.config.schemas.PlantConfig` with one field per
        parameter and setting, each None (the preset's value).

    Raises
    ------
    ValueError
        The name is taken, or the schema is not a PlantConfig.
    """
    from hppo.config.schemas import PlantConfig

    return _register("plant", name, cls, schema, PlantConfig)


def register_disturbance(name: str, cls: type, schema: type | None = None) -> OptionEntry:
    """Make ``disturbance=<name>`` a choice of every command.

    Parameters
    ----------
    name : str
        The option's name.
    cls : type
        A :class:`~hppo.disturbances.Disturbance` subclass, built as ``cls(**set fields)``.
    schema : type, optional
        Its config dataclass (default: derived from the constructor, :func:`schema_of`).

    Raises
    ------
    ValueError
        The name is taken, or the schema is not a DisturbanceConfig.
    """
    from hppo.config.disturbance_schemas import DisturbanceConfig

    return _register("disturbance", name, cls, schema, DisturbanceConfig)


def register_estimator(name: str, cls: type, schema: type | None = None) -> OptionEntry:
    """Make ``estimator=<name>`` a choice of every command.

    Parameters
    ----------
    name : str
        The option's name.
    cls : type
        An :class:`~hppo.estimation.Estimator` subclass, built as ``cls(**set fields)``.
    schema : type, optional
        Its config dataclass (default: derived from the constructor, :func:`schema_of`).

    Raises
    ------
    ValueError
        The name is taken, or the schema is not an EstimatorConfig.
    """
    from hppo.config.schemas import EstimatorConfig

    return _register("estimator", name, cls, schema, EstimatorConfig)


def unregister(group: str, name: str) -> None:
    """Remove a registered plant, disturbance or estimator (tests register toy ones)."""
    if OPTIONS.get(group, {}).pop(name, None) is not None:
        _classes(group).pop(name, None)


def option_schemas() -> dict[str, dict[str, type]]:
    """Group -> name -> config schema of every registered option, controllers included."""
    out = {group: {name: e.schema for name, e in entries.items()}
           for group, entries in OPTIONS.items()}  # fmt: skip
    out["controller"] = dict(controller_schemas())
    return out


#: (group, name) -> (the schema, the ConfigStore entry made from it): :func:`store_once`
_STORED: dict[tuple[str | None, str], tuple[Any, Any]] = {}


def store_once(group: str | None, name: str, node: Any) -> None:
    """Store ``node`` as ``group/name`` in Hydra's ConfigStore, unless it is there already.

    "Already" is: the entry there is still the one made from this very ``node`` (an entry
    replaced, or another store, is stored again).  Hydra builds a structured config from
    the schema at each store, about 0.1 s for all of them: a second ``hppo`` command in
    one process (the tests, ``hppo compare``'s compositions) stores only what changed.
    Hydra copies an entry at each load, so one made once stays as it was made.
    """
    from hydra.core.config_store import ConfigStore

    cs = ConfigStore.instance()
    made = _STORED.get((group, name))
    if made is not None and made[0] is node and made[1] is _entry(cs.repo, group, name):
        return
    cs.store(group=group, name=name, node=node)
    _STORED[(group, name)] = (node, _entry(cs.repo, group, name))


def _entry(repo: dict[str, Any], group: str | None, name: str) -> Any:
    """The ConfigStore's entry ``group/name`` (its ``repo``: folders of ``<name>.yaml``)."""
    folder: Any = repo
    for part in [] if group is None else group.split("/"):
        folder = folder.get(part) if isinstance(folder, dict) else None
    return folder.get(f"{name}.yaml") if isinstance(folder, dict) else None


def store_options() -> None:
    """Store ``<group>/<name>`` in Hydra's ConfigStore for each registered option without a yaml.

    The yaml files (``conf/<group>/<name>.yaml``) document the built-ins; an option
    registered without one is composed from its schema alone.
    """
    conf = importlib.resources.files("hppo.conf")
    for group, schemas in option_schemas().items():
        for name, schema in schemas.items():
            if not (conf / group / f"{name}.yaml").is_file():
                store_once(group, name, schema)
