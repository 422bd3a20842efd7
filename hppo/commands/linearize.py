"""``hppo linearize``: the python-control checks behind the SMC gains and the switch."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import yaml
from omegaconf import DictConfig

from hppo.config.base import ConfigError
from hppo.config.builders import (
    build_estimator,
    build_plant,
)
from hppo.config.controllers import build_balancer, build_switch
from hppo.config.plain import as_dict
from hppo.controllers.sliding_mode import DESIGNED
from hppo.disturbances.sensor import default_sensor_std
from hppo.estimation import KalmanFilter
from hppo.estimation.analysis import estimator_report
from hppo.reports.linearize import render_text
from hppo.runs.folders import command_line, refuse_overwrite
from hppo.runs.resources import evaluation_needs, require_memory
from hppo.validation import count


def _set_fields(node: Any) -> dict[str, Any]:
    return {k: v for k, v in as_dict(node).items() if k != "name" and v is not None}


def _region(cfg: DictConfig, plant: Any, smc: dict[str, Any], kf: Any) -> dict[str, Any]:
    """The sampled hand-over check (:mod:`hppo.evaluation.handover`), or why it is skipped."""
    from hppo.controllers.switching import LevelSetSwitch
    from hppo.evaluation.handover import boundary_hold_rates

    n = int(cfg.region_samples)
    rule = build_switch(plant, _set_fields(cfg.switch))
    if n <= 0 or not isinstance(rule, LevelSetSwitch):
        return {"skipped": "region_samples=0" if n <= 0 else "the switch is not a level set"}
    balancer = build_balancer(plant, {"name": "smc", "variant": DESIGNED, **smc})
    return {"balancer": "smc (designed)", **boundary_hold_rates(plant, balancer, rule, kf, n=n)}


def _check_samples(cfg: DictConfig, plant: Any) -> None:
    """``region_samples``: a whole number >= 0 whose episodes fit in memory."""
    n = count("region_samples", cfg.region_samples, 0)
    from hppo.evaluation.handover import hold_task  # the simulation's modules: numba

    needs = evaluation_needs(plant, hold_task(), n, 0, size="region_samples", metrics=False,
                             fix="or region_samples=0 to skip the check")  # fmt: skip
    require_memory(needs)


#: the files of a linearize run (never overwritten)
OUTPUT_FILES: tuple[str, ...] = ("linearize.yaml", "linearize.json")


def run_linearize(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Print and save the linear analysis (``linearize.yaml``, ``linearize.json``).

    A folder that holds them already is refused before the analysis.
    """
    command = command_line()
    refuse_overwrite(run_dir, OUTPUT_FILES, "linearize")
    from hppo.controllers.analysis import linearize_report

    plant = build_plant(cfg.plant)
    _check_samples(cfg, plant)
    lqr = _set_fields(cfg.lqr)
    smc = _set_fields(cfg.smc)
    smc.pop("variant", None)  # the report designs the surface; the paper law is analysed too
    try:
        report = linearize_report(
            plant, lqr=lqr, smc=smc, eta_over_phi=tuple(float(v) for v in cfg.eta_over_phi)
        )
    except (TypeError, ValueError) as e:
        raise ConfigError(f"linearize: {e}") from None
    kf = build_estimator(cfg.estimator)
    if not isinstance(kf, KalmanFilter):
        raise ConfigError("linearize: estimator must be a kalman filter")
    kf.design(plant, default_sensor_std(plant))
    laws = {"lqr": [report["lqr"]["K"]],
            "smc_designed": report["smc_designed"]["boundary_layer_gain"]}  # fmt: skip
    report["estimator"] = estimator_report(plant, kf, laws)
    report["switch_region"] = _region(cfg, plant, smc, kf)
    report = {"command": command, **report}
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "linearize.yaml").write_text(yaml.safe_dump(report, sort_keys=False))
    (run_dir / "linearize.json").write_text(json.dumps(report, indent=2) + "\n")
    print(render_text(report))
    print(f"\nsaved: {run_dir / 'linearize.yaml'}")
    return report
