"""Gymnasium adapters over the plants: tasks, the single env, the batched vector env."""

from hppo.envs.core import EpisodeBatch
from hppo.envs.env import HppoEnv
from hppo.envs.registration import ENV_IDS, env_id, register_envs
from hppo.envs.tasks import END_REASONS, TASKS, Task, TaskSpec
from hppo.envs.vector import BatchedVecEnv

register_envs()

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
