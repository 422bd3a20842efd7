"""A config as plain Python: the one place a config section (a ``DictConfig``) becomes a dict.

Everything above this layer that needs a config's values as a dict (to hash it, to record
it, to pass its fields on) calls :func:`as_dict`; below it nothing reads a config.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from omegaconf import OmegaConf


def as_dict(cfg: Any, *, resolve: bool = True) -> dict[str, Any]:
    """``cfg`` (a config section, or a mapping) as a dict with str keys.

    Nested sections become dicts and lists; ``resolve``: interpolations (``${...}``)
    replaced by their values.

    >>> as_dict(OmegaConf.create({"a": 1, "b": "${a}", "c": {"d": [2]}}))
    {'a': 1, 'b': 1, 'c': {'d': [2]}}
    >>> as_dict(OmegaConf.create({"b": "${a}"}), resolve=False)
    {'b': '${a}'}
    """
    out = OmegaConf.to_container(cfg, resolve=resolve) if OmegaConf.is_config(cfg) else cfg
    if not isinstance(out, Mapping):
        raise TypeError(f"a config section is a mapping, not {type(out).__name__}")
    return {str(k): v for k, v in out.items()}
