"""The ``hppo evaluate`` config of each cell of compare's tables: one (plant,
controller, scenario), built as a user would type it."""

from __future__ import annotations

from omegaconf import DictConfig

from hppo.commands.compare.models import hybrid_overrides
from hppo.config import paper
from hppo.config.compose import compose


def cell_config(cfg: DictConfig, plant: str, name: str, scenario: str,
                extra: list[str] | None = None) -> DictConfig:  # fmt: skip
    """The ``hppo evaluate`` config of one (plant, controller, scenario) of the tables.

    ``extra``: further overrides, applied last (e.g. ``disturbance.scale=3``).
    """
    pp = cfg.compare[plant]
    proto = pp.main
    task = "swingup_balance" if name in paper.SWINGING else "balance"
    ov = [f"plant={plant}", f"plant.preset={proto.preset}", f"task={task}",
          f"task.action={proto.action}", f"disturbance={scenario}",
          f"estimator={cfg.estimator}"]  # fmt: skip
    ov.append("controller=smc_paper" if name == "smc_paper" else f"controller={name}")
    if task == "balance":
        ov.append(f"task.start_spread={pp.balance_spread}")
    if scenario == "impulse" and pp.impulse_magnitude is not None:
        ov.append(f"disturbance.magnitude={pp.impulse_magnitude}")
    if name == "hybrid":
        ov += hybrid_overrides(cfg)
    return compose("evaluate", ov + list(extra or []))
