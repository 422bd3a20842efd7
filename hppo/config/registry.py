"""The controller registry: a name → its class, its config schema and how it is built.

As Stable-Baselines3's ``policy_aliases`` and Gymnasium's registry, one line makes a
controller a choice of every command (``controller=<name>``), of ``hppo compare``'s
``controllers`` and of the ``--help`` pages::

    register_controller("pd", PDController)

The schema is derived from the class's constructor when none is given: one field per
keyword after ``plant``, each ``None`` (= the constructor's default, the project's rule
for schemas), typed as annotated; Hydra then checks a misspelt key or a wrong type when
the config is composed.  Without a ``conf/controller/<name>.yaml`` the option is stored
in Hydra's ConfigStore as ``controller/<name>`` (:func:`store_options`).

The built-ins (lqr, smc, energy, ppo, hybrid) are registered by
:mod:`hppo.config.controllers`, which :mod:`hppo.config.builders` imports.

Plants, disturbances and estimators have their registries beside their classes
(:data:`hppo.plants.PLANTS`, :data:`hppo.disturbances.DISTURBANCES`,
:data:`hppo.estimation.ESTIMATORS`); a controller needs this layer's config schema,
so its registry lives here.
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


def schema_of(name: str, cls: type) -> type:
    """A config dataclass for ``cls``'s constructor keywords after ``plant``.

    Each field defaults to None (the constructor's default).
    """
    fields: list[tuple[str, Any, Any]] = [("name", str, dataclasses.field(default=name))]
    for p in list(inspect.signature(cls.__init__).parameters.values())[2:]:  # type: ignore[misc]  # self, plant
        if p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD):
            continue
        fields.append((p.name, _annotation(cls, p), dataclasses.field(default=None)))
    title = "".join(part.title() for part in name.split("_"))
    return dataclasses.make_dataclass(f"{title}Config", fields, bases=(ControllerConfig,))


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


def controller_schemas() -> Mapping[str, type]:
    """Name -> config schema of every registered controller (Hydra's ``schema_<name>``)."""
    return {name: e.schema for name, e in CONTROLLERS.items()}


def store_options() -> None:
    """Store ``controller/<name>`` in Hydra's ConfigStore for the controllers without a yaml.

    For each registered controller that has no ``conf/controller/<name>.yaml`` (the yaml
    files document the built-ins).
    """
    from hydra.core.config_store import ConfigStore

    folder = importlib.resources.files("hppo.conf") / "controller"
    cs = ConfigStore.instance()
    for name, e in CONTROLLERS.items():
        if not (folder / f"{name}.yaml").is_file():
            cs.store(group="controller", name=name, node=e.schema)
