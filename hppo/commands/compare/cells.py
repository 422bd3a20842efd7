"""The ``hppo evaluate`` config of each cell of compare's tables.

A cell is one (plant, controller, scenario), built as a user would type it:
the tables' scenarios, and the cells only the claims ledger needs
(:data:`~hppo.config.paper.CLAIM_CELLS`, e.g. SMC alone from hanging).
"""

from __future__ import annotations

from collections.abc import Sequence

from omegaconf import DictConfig

from hppo.commands.compare.models import hybrid_overrides
from hppo.config import paper
from hppo.config.compose import compose


def swings_up(name: str) -> bool:
    """Whether compare evaluates controller ``name`` from hanging (``swingup_balance``).

    As its registry entry says (:func:`hppo.config.registry.option_entry`).
    """
    import hppo.config.controllers  # noqa: F401  (registers the built-in controllers)
    from hppo.config.registry import option_entry

    return option_entry(name, "compare.controllers").swings_up


def controller_labels(names: Sequence[str]) -> dict[str, str]:
    """Each controller's name in tables and figures.

    The paper's labels (:data:`~hppo.config.paper.LABELS`), else its registry entry's.
    """
    from hppo.config.registry import CONTROLLERS

    return {n: paper.LABELS.get(n) or (CONTROLLERS[n].label if n in CONTROLLERS else n)
            for n in names}  # fmt: skip


def claim_cells(plant: str, name: str) -> list[str]:
    """The claim-only cells (:data:`~hppo.config.paper.CLAIM_CELLS`) of one (plant, controller).

    Those a claim of :data:`~hppo.config.paper.CLAIMS` on ``plant`` names for ``name``.
    """
    return [s for s in paper.CLAIM_CELLS
            if any(c.plant == plant and c.scenario == s and name in (c.controller, c.versus)
                   for c in paper.CLAIMS)]  # fmt: skip


def cell_config(cfg: DictConfig, plant: str, name: str, scenario: str,
                extra: list[str] | None = None) -> DictConfig:  # fmt: skip
    """The ``hppo evaluate`` config of one (plant, controller, scenario) of the tables.

    ``extra``: further overrides, applied last (e.g. ``disturbance.scale=3``).  A
    claim-only ``scenario`` (:data:`~hppo.config.paper.CLAIM_CELLS`) is undisturbed, on its
    task with its overrides.
    """
    pp = cfg.compare[plant]
    proto = pp.main
    task = "swingup_balance" if swings_up(name) else "balance"
    disturbance, claim_ov = scenario, tuple[str, ...]()
    if scenario in paper.CLAIM_CELLS:
        task, claim_ov, _ = paper.CLAIM_CELLS[scenario]
        disturbance = "none"
    ov = [f"plant={plant}", f"plant.preset={proto.preset}", f"task={task}",
          f"task.action={proto.action}", f"disturbance={disturbance}",
          f"estimator={cfg.estimator}"]  # fmt: skip
    ov.append(f"controller={name}")
    if task == "balance":
        ov.append(f"task.start_spread={pp.balance_spread}")
    if scenario == "impulse" and pp.impulse_magnitude is not None:
        ov.append(f"disturbance.magnitude={pp.impulse_magnitude}")
    if name == "hybrid":
        ov += hybrid_overrides(cfg)
    return compose("evaluate", ov + list(claim_ov) + list(extra or []))
