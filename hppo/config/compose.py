"""Composing a command's config in code, as ``hppo <command> k=v ...`` would, fast.

:func:`compose` works inside a Hydra app (``hppo compare``) or outside one; it keeps
Hydra's composition of each choice of config groups (:func:`_compose`), so the hundreds
of configs compare builds, which differ mostly in values, cost one composition each.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig

#: whether this process has stored the schemas in Hydra's ConfigStore (:func:`_register_once`)
_REGISTERED = False


def _register_once() -> None:
    """Store the schemas the yamls name in Hydra's ConfigStore, once per process.

    A registration takes 0.13-0.30 s here, and compare's evaluation workers compose every
    cell outside a Hydra app.
    """
    global _REGISTERED
    if not _REGISTERED:
        from hppo.config.commands import register_configs

        register_configs()
        _REGISTERED = True


def compose(config_name: str, overrides: list[str], *, by: str = "compare") -> DictConfig:
    """A command's config composed with ``overrides`` (inside a Hydra app or not).

    ``by``: who composes it, as the error (a ConfigError) says.
    """
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    from hppo.config.base import ConfigError

    try:
        if GlobalHydra.instance().is_initialized():  # inside `hppo compare` (a Hydra app)
            return _compose(config_name, overrides)
        _register_once()
        with initialize_config_module("hppo.conf", version_base="1.3"):
            return _compose(config_name, overrides)
    except (HydraException, OmegaConfBaseException, OSError) as e:  # OSError: a name too long
        why = " ".join(str(e).split()).split(" Config search path")[0]
        raise ConfigError(f"the {config_name} config {by} composes: {why}") from None


#: Hydra's composition of a config name with its group overrides, by the config sources:
#: what :func:`_compose` reuses
_BASES: dict[tuple[Any, ...], DictConfig] = {}


def _compose(config_name: str, overrides: list[str]) -> DictConfig:
    """Hydra's ``compose``, with the work of its group overrides done once per process.

    Hydra composes the defaults list (the config groups chosen) and then applies the
    remaining, value, overrides to the result (``ConfigLoaderImpl._apply_overrides_to_config``).
    Compare composes a few hundred configs that differ from each other mostly in values (a
    seed, a budget, a noise scale), at ~0.4 s a composition here; so the composition of
    the group overrides is kept, and each config is a copy of it with the value overrides
    applied by Hydra's same function.  Overrides that add (``+``), delete (``~``), choose
    a package (``@``) or set ``hydra.*`` go to the composition with the groups.
    """
    import copy

    from hydra import compose as hydra_compose
    from hydra._internal.config_loader_impl import ConfigLoaderImpl
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    loader = GlobalHydra.instance().config_loader()
    assert isinstance(loader, ConfigLoaderImpl)
    parsed = OverridesParser.create().parse_overrides(overrides)

    groups, values = [], []
    for o in parsed:
        group = o.package is not None or loader.repository.group_exists(o.key_or_group)
        if o.is_add() or o.is_delete() or o.is_hydra_override() or group:
            groups.append(str(o.input_line))
        else:
            values.append(o)
    sources = tuple((s.provider, s.path) for s in loader.get_sources())
    key = (config_name, tuple(groups), sources)
    if key not in _BASES:
        _BASES[key] = hydra_compose(config_name, overrides=groups)
    cfg = copy.deepcopy(_BASES[key])
    ConfigLoaderImpl._apply_overrides_to_config(values, cfg)
    return cfg
