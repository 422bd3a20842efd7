"""The acrobot's hand-over and balance under encoder noise, through the Kalman filter.

What ``hppo compare``'s noise figure measures for the acrobot's switched controllers
(:func:`hppo.commands.compare.noise.noise_sweep`): at each ``--scales`` multiple of the
12-bit encoder's noise (``disturbance=sensor_noise disturbance.scale=S
estimator=kalman``), ``--episodes`` episodes of ``task=swingup_balance`` from evaluation
seed ``--eval-seed``, for the hybrid (PPO swing-up + designed SMC, the model of
``--model``, else one trained here: ``hppo train plant=acrobot seed=--seed``) and for
energy + SMC.  Success is the task's bar: every angle error below 2 deg over the last
10 s.

Beside each success rate, what explains it (issue 23, item 6):

- the hand-overs: the switches per episode (1: handed over once, never released);
- the *late elbow RMS error*: the root mean square of the true elbow angle error over the
  success window, pooled over the episodes, against the linear prediction of the designed
  SMC's boundary-layer law through the filter at that noise
  (:func:`hppo.estimation.analysis.noise_response`);
- that prediction against the LQG floor (:func:`hppo.estimation.analysis.noise_floor`):
  the least elbow std any controller of the linearised acrobot reaches under that noise.

Measured (2026-12-23, 20 episodes a point).  Validation (a hybrid trained with seed 10,
evaluation seed 1000): hybrid and energy + SMC 100 / 20 / 0 / 0 % at 1 / 3 / 10 / 30x, one
hand-over per episode at every scale, never released, the same switch time (2.3 s); the
late elbow RMS error 0.27 / 0.77 / 2.56 / 8.36 deg against the linear prediction 0.27 /
0.78 / 2.57 / 8.48 and the floor 0.22 / 0.67 / 2.24 / 6.72 deg.  Compare's seeds (training
seed 0, evaluation seed 0, nothing chosen on either): hybrid 100 / 5 / 0 / 0 %, energy +
SMC 100 / 10 / 0 / 0 %, the elbow's the same (the hybrid's 3.42 deg at 10x: 1.4 switches per
episode, some hand-overs lost and caught again).  At 3x the elbow's excursions reach the
2 deg bar within 10 s, at 10x every episode's do: the switch, PPO and the filter are not
what fails, and holding the elbow within 2 deg at 10x is out of reach of any balancer here.

Command (from the checkout root)::

    .venv/bin/python benchmarks/noise_handover.py --model outputs/train/<run>
    .venv/bin/python benchmarks/noise_handover.py            # trains a hybrid first
    .venv/bin/python benchmarks/noise_handover.py --tiny     # smoke: works, measures nothing
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, print_table, write_json

#: the controllers measured: the hybrid and the classical swing-up with the same balancer
CONTROLLERS = ("hybrid", "energy")
#: the training steps of a --tiny run's hybrid (it measures nothing)
TINY_STEPS = 64


def train_hybrid(seed: int, overrides: list[str], folder: Path, steps: int | None) -> Path:
    """``hppo train plant=acrobot seed=<seed>`` (its defaults: the hybrid) into ``folder``."""
    from hppo.commands.train import run_train
    from hppo.config.compose import compose

    ov = ["plant=acrobot", "controller=hybrid", f"seed={seed}", "progress=false",
          "checkpoint_every=0", *overrides]  # fmt: skip
    if steps is not None:
        ov += [f"total_steps={steps}", "experiment.n_envs=4", f"ppo.rollout_batch={steps}",
               f"ppo.batch_size={steps}", "eval_every=0", "eval_episodes=0"]  # fmt: skip
    run_train(compose("train", ov, by="noise_handover"), folder)
    return folder


def evaluate(controller: str, model: Path, scale: float, episodes: int,
             seed: int) -> dict[str, Any]:  # fmt: skip
    """One point: ``episodes`` episodes of ``controller`` at ``scale`` x encoder noise."""
    from hppo.config import builders
    from hppo.config.compose import compose
    from hppo.evaluation.simulate import simulate

    ov = ["plant=acrobot", "task=swingup_balance", f"controller={controller}",
          "disturbance=sensor_noise", f"disturbance.scale={scale}", "estimator=kalman"]  # fmt: skip
    cfg = compose("evaluate", ov, by="noise_handover")
    cfg.model = str(model) if controller == "hybrid" else None
    plant, spec, dist, ctrl, est = builders.build_evaluation(cfg)
    res = simulate(plant, spec, dist, ctrl, episodes=episodes, seed=seed, record=0, estimator=est)
    hold_from = spec.episode_time - spec.hold_window
    late = res.valid & (res.t[None, :] >= hold_from)
    elbow = np.rad2deg(res.angle_errors[..., 1][late])
    n_sw = getattr(ctrl, "n_switches", np.zeros(episodes))
    return {
        "success": float(np.mean(res.success)),
        "late_elbow_rms_deg": float(np.sqrt(np.mean(elbow**2))) if elbow.size else float("nan"),
        "switches": float(np.mean(n_sw)),
        "balancer": ctrl.balancer,
        "estimator": est,
        "plant": plant,
        "sensor_std": dist.measurement_std(),
    }


def linear(point: dict[str, Any]) -> tuple[float, float]:
    """The designed SMC's predicted elbow std and the LQG floor [deg] at a point's noise."""
    from hppo.estimation.analysis import noise_floor, noise_response

    plant, kf, std = point["plant"], point["estimator"], point["sensor_std"]
    G = point["balancer"].boundary_layer_gain()
    pred = noise_response(plant, kf, G, std)["state_std"][plant.angle_index[1]]
    return float(np.rad2deg(pred)), float(np.rad2deg(noise_floor(plant, std)[1]))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default=None, help="a hybrid's run folder (default: train one)")
    ap.add_argument("--seed", type=int, default=0, help="the training seed of a hybrid trained")
    ap.add_argument("--scales", type=float, nargs="+", default=[1.0, 3.0, 10.0, 30.0])
    ap.add_argument("--episodes", type=int, default=20)
    ap.add_argument("--eval-seed", type=int, default=0)
    ap.add_argument("--override", action="append", default=[], help="extra hppo train override")
    ap.add_argument("--tiny", action="store_true",
                    help=f"smoke size: a hybrid trained {TINY_STEPS} steps, 2 episodes, scales "
                    "1 and 10: checks that the script works, measures nothing")  # fmt: skip
    add_out_option(ap)
    args = ap.parse_args(argv)
    if args.tiny:
        args.episodes, args.scales = 2, [1.0, 10.0]
    tmp = None
    model = Path(args.model) if args.model else None
    if model is None:
        tmp = Path(tempfile.mkdtemp(prefix="hppo_noise_"))
        model = train_hybrid(args.seed, args.override, tmp / "run",
                             TINY_STEPS if args.tiny else None)  # fmt: skip
    try:
        points = {(c, s): evaluate(c, model, s, args.episodes, args.eval_seed)
                  for s in args.scales for c in CONTROLLERS}  # fmt: skip
    finally:
        if tmp is not None:
            shutil.rmtree(tmp, ignore_errors=True)
    rows: list[Row] = []
    raw: dict[str, Any] = {"model": None if tmp else str(model), "points": []}
    for s in args.scales:
        h, e = points[("hybrid", s)], points[("energy", s)]
        pred, floor = linear(h)
        print(f"{s:g}x: success hybrid {h['success']:.0%}, energy + SMC {e['success']:.0%}; "
              f"switches per episode {h['switches']:.2f}, {e['switches']:.2f}; late elbow RMS "
              f"{h['late_elbow_rms_deg']:.2f}, {e['late_elbow_rms_deg']:.2f} deg (linear "
              f"{pred:.2f}, floor {floor:.2f})", flush=True)  # fmt: skip
        rows += [
            Row(f"{s:g}x encoder noise: hybrid success vs energy + SMC", h["success"],
                e["success"], unit="fraction"),
            Row(f"{s:g}x: hybrid late elbow RMS error vs the linear prediction",
                h["late_elbow_rms_deg"], pred, unit="deg",
                note="designed SMC's boundary-layer law through the Kalman filter"),
            Row(f"{s:g}x: linear elbow std, designed SMC vs the LQG floor", pred, floor,
                higher_is_better=False, unit="deg"),
        ]  # fmt: skip
        raw["points"] += [{"scale": s, "controller": c, "linear_elbow_std_deg": pred,
                           "floor_elbow_std_deg": floor,
                           **{k: points[(c, s)][k] for k in
                              ("success", "late_elbow_rms_deg", "switches")}}
                          for c in CONTROLLERS]  # fmt: skip
    print_table(f"noise_handover: acrobot swing-up and balance through the Kalman filter, "
                f"{args.episodes} episodes per point, evaluation seed {args.eval_seed}",
                rows, machine())  # fmt: skip
    write_json("noise_handover", args, rows, machine(), raw)
    return 0


if __name__ == "__main__":
    sys.exit(main())
