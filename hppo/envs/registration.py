"""Gymnasium registration of every plant x task x action-space combination.

Ids: ``hppo/<Plant><Task>-v0`` (continuous actions) and
``hppo/<Plant><Task>Discrete-v0``, e.g. ``hppo/AcrobotSwingUpBalance-v0``.
The episode's time limit comes from the task's duration in seconds and the
plant's control period (both config values), so the env truncates itself
(``truncated=True``, never ``terminated``) rather than through a fixed
``max_episode_steps``.
"""

from __future__ import annotations

import gymnasium

from hppo.plants import PLANTS

_TASKS = {"balance": "Balance", "swingup": "SwingUp", "swingup_balance": "SwingUpBalance"}


def env_id(plant: str, task: str, action: str = "continuous") -> str:
    """The registered id, e.g. ``env_id("acrobot", "swingup")`` (``<Plant>``: its class's name)."""
    suffix = "Discrete" if action == "discrete" else ""
    return f"hppo/{PLANTS[plant].__name__}{_TASKS[task]}{suffix}-v0"


ENV_IDS: tuple[str, ...] = tuple(
    env_id(p, t, a) for p in PLANTS for t in _TASKS for a in ("continuous", "discrete")
)


def register_envs() -> None:
    """Register every id of the plants there are now (idempotent)."""
    for p in PLANTS:
        for t in _TASKS:
            for a in ("continuous", "discrete"):
                i = env_id(p, t, a)
                if i in gymnasium.registry:
                    continue
                gymnasium.register(
                    id=i,
                    entry_point="hppo.envs.env:HppoEnv",
                    kwargs={"plant": p, "task": t, "action": a},
                    disable_env_checker=False,
                )
