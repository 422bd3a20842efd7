"""Gymnasium adapters over the plants: tasks, the single env, the batched vector env.

The names below are imported on first use (PEP 562), so ``import hppo.envs.tasks``
does not import the vector env and Stable-Baselines3; importing the package still
registers the Gymnasium ids.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from hppo.envs.registration import ENV_IDS, env_id, register_envs

if TYPE_CHECKING:
    from hppo.envs.core import EpisodeBatch
    from hppo.envs.env import HppoEnv
    from hppo.envs.tasks import END_REASONS, TASKS, Task, TaskSpec
    from hppo.envs.vector import BatchedVecEnv

register_envs()

#: where each lazily imported name lives
_LAZY = {
    "EpisodeBatch": "hppo.envs.core",
    "HppoEnv": "hppo.envs.env",
    "END_REASONS": "hppo.envs.tasks",
    "TASKS": "hppo.envs.tasks",
    "Task": "hppo.envs.tasks",
    "TaskSpec": "hppo.envs.tasks",
    "BatchedVecEnv": "hppo.envs.vector",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "END_REASONS",
    "ENV_IDS",
    "TASKS",
    "BatchedVecEnv",
    "EpisodeBatch",
    "HppoEnv",
    "Task",
    "TaskSpec",
    "env_id",
    "register_envs",
]
