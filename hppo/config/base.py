"""What every builder of the config layer shares.

:class:`ConfigError`, the fields of a section that are set, and errors that name their
section (a section as a dict: :func:`hppo.config.plain.as_dict`).
"""

from __future__ import annotations

from typing import Any


class ConfigError(ValueError):
    """A config value is wrong; the message names the field and what is allowed."""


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
