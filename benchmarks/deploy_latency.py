"""Per-step latency of an exported controller in hppo.deploy, one state, vs the in-process chain.

Ours: :meth:`hppo.deploy.DeployedController.step` (estimator update, observation,
switch, ONNX policy or balancer) on one measurement, in closed loop on the plant
from hanging (so the swing-up, the hand-over and the balancer all run), timed per
call with ``time.perf_counter_ns``.  Baseline: the same period of the in-process
chain that ``hppo evaluate`` runs (the Kalman filter's ``update``, the compiled
observation, ``controller.predict`` with torch) on the same measurements.  Figures:
the median and the 99th percentile per step [microseconds]; bars: the deploy
median under 200 us (``--budget-us``), and both under the control period.

Command (from the checkout root)::

    .venv/bin/hppo export model=<train run>/best hydra.run.dir=outputs/export/bench
    .venv/bin/python benchmarks/deploy_latency.py --export outputs/export/bench
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, print_table, write_json


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--export", required=True, help="a folder written by hppo export")
    ap.add_argument("--seconds", type=float, default=10.0, help="closed-loop episode length")
    ap.add_argument("--budget-us", type=float, default=200.0)
    add_out_option(ap)
    args = ap.parse_args(argv)
    from omegaconf import OmegaConf

    import hppo.deploy
    from hppo.commands.export import _model_config
    from hppo.config import builders
    from hppo.config.commands import register_configs
    from hppo.disturbances.sensor import default_sensor_std
    from hppo.envs.core import OBS_BOUND
    from hppo.envs.tasks import TaskSpec
    from hppo.plants import kernels
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    register_configs()
    dep = hppo.deploy.load(args.export)
    model = dep.spec["source"]["model"]
    if model is None:
        raise SystemExit("--export: the folder of an exported trained model (ppo or hybrid)")
    src, action = _model_config(Path(model))
    ecfg = OmegaConf.create({"plant": src.plant, "controller": src.controller,
                             "estimator": src.estimator, "model": model})  # fmt: skip
    plant = builders.build_plant(ecfg.plant)
    ctrl = builders.config_controller(ecfg, plant, TaskSpec(action=action))  # type: ignore[arg-type]
    est = builders.build_estimator(ecfg.estimator)
    if est.name != "none":
        est.bind(plant, 1, default_sensor_std(plant))
    rng = np.random.default_rng(0)
    std = default_sensor_std(plant)
    x = plant.hanging[None, :] + 0.01
    ours, base, u = [], [], 0.0
    for k in range(round(args.seconds / plant.dt)):
        y = x[0] + rng.standard_normal(4) * std
        t0 = time.perf_counter_ns()
        if k == 0:
            est.reset_rows(np.array([0]), y[None])
        else:
            est.update(np.array([0]), y[None], np.array([u]))
        obs = kernels.observe(plant.kernel, np.ascontiguousarray(est.estimate()), OBS_BOUND)
        ctrl.predict(obs, None, np.array([k == 0]), True)
        t1 = time.perf_counter_ns()
        u = dep.step(y)
        t2 = time.perf_counter_ns()
        if k > 0:  # the first call pays for the estimator's start
            base.append((t1 - t0) / 1e3)
            ours.append((t2 - t1) / 1e3)
        x = plant.step(x, np.array([[u]]))
    info = machine()
    med, p99 = float(np.median(ours)), float(np.percentile(ours, 99))
    bmed, bp99 = float(np.median(base)), float(np.percentile(base, 99))
    period = plant.dt * 1e6
    rows = [
        Row("deploy step, median", med, bmed, higher_is_better=False, unit="us"),
        Row("deploy step, 99th percentile", p99, bp99, higher_is_better=False, unit="us"),
        Row("deploy median vs the budget", med, args.budget_us, bar=1.0, higher_is_better=False,
            unit="us"),
        Row("deploy 99th percentile vs the control period", p99, period, bar=1.0,
            higher_is_better=False, unit="us"),
    ]  # fmt: skip
    print(f"{dep.kind} on {plant.name} ({plant.preset}), {len(ours)} steps, final verticality "
          f"{float(plant.verticality(x)[0]):.3f}, mode {dep.mode}")  # fmt: skip
    print_table("hppo.deploy per-step latency (baseline: the in-process chain)", rows, info)
    write_json("deploy_latency", args, rows, info, {"deploy_us": ours, "in_process_us": base})
    return 0 if all(r.verdict != "FAIL" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
