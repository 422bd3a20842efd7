"""What every builder of the config layer shares.

:class:`ConfigError` and the helpers that read a section (as a plain dict, the fields set)
and name it in an error.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig, OmegaConf


class ConfigError(ValueError):
    """A config value is wrong; the message names the field and what is allowed."""


def plain(node: Any) -> dict[str, Any]:
    """A config section (DictConfig or mapping) as a plain dict, interpolations resolved."""
    if isinstance(node, DictConfig):
        out = OmegaConf.to_container(node, resolve=True)
        assert isinstance(out, dict)
        return {str(k): v for k, v in out.items()}
    return dict(node)


def given(d: dict[str, Any], drop: tuple[str, ...] = ("name",)) -> dict[str, Any]:
    """The fields that are set (not None), without ``drop``."""
    return {k: v for k, v in d.items() if v is not None and k not in drop}


def wrap(section: str, fn: Any, *args: Any, **kw: Any) -> Any:
    """``fn(*args, **kw)``, its TypeError or ValueError as a ConfigError naming ``section``."""
    try:
        return fn(*args, **kw)
    except TypeError as e:  # an unexpected keyword: name it
        raise ConfigError(f"{section}: {e}") from None
    except ValueError as e:
        raise ConfigError(f"{section}: {e}") from None
