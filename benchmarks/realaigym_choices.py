"""The realaigym acrobot's tuned values, re-chosen on the robustness protocol's validation split.

Every candidate is scored on :class:`~hppo.evaluation.protocol.Protocol` with
``split="validation"`` (levels drawn at random in the published ranges, other seeds: never
the test's draws) by :func:`hppo.evaluation.protocol.run_protocol` and the board's rule
(:func:`hppo.evaluation.realai.scores`), with the RealAI performance score
(:func:`hppo.evaluation.realai.run_performance`) beside it.  Candidates are ``hppo
robustness`` overrides on the composed config, so what is scored is what the command runs.

- ``--controller energy`` (energy swing-up + designed SMC): first the swing-up's gains, the
  incumbent (:data:`hppo.controllers.acrobot_energy.ACROBOT_PRESET_DEFAULTS`) and
  ``--gains`` random candidates around it (each gain scaled by a log-uniform factor within
  ``1 +- --spread``; ``pump_fraction`` moved by up to ``--spread / 4``, ``xk_kd_margin``'s
  excess over 1 scaled), at the incumbent switch levels; then a grid of the level-set
  switch levels ``(c, release_c)`` (``--levels``) at the best gains.
- ``--controller hybrid --model RUN``: the grid of ``(c, release_c)`` on that trained model
  (``controller.switch.c`` / ``release_c`` overrides; ``--estimator`` as it was trained).

The choice: the incumbent, unless the best validation overall score (the board's: mean of
the six categories; ties to the earlier candidate: latched levels before fall-backs, each
in the order given) leads it by more than ``--margin`` standard errors of their paired
difference (:func:`hppo.reports.robustness.paired_difference`, unit by unit on the same
levels and seeds): a lead the validation's noise could make is not a choice.
``--scale k`` runs a validation ``k`` times the test's size (``k`` x 21 levels, ``k`` x 50
pulse profiles), which divides that error by about ``sqrt(k)``.  The table prints every
candidate's categories, overall, its paired difference from the incumbent and
performance; the JSON rows: per stage the chosen candidate's overall against the
incumbent's (no bar).
``--tiny``: a protocol of 2 levels, 1 repeat, 1 perturbation run of 0.1 s and two
candidates per stage: it checks that the script works and measures nothing.

Command (from the checkout root)::

    .venv/bin/python benchmarks/realaigym_choices.py --controller energy
    .venv/bin/python benchmarks/realaigym_choices.py --controller hybrid --model <run>/best \\
        --estimator kalman
    .venv/bin/python benchmarks/realaigym_choices.py --tiny   # smoke
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import Row, add_out_option, machine, print_table, write_json

#: --tiny's protocol (Protocol fields), as robustness_speed.py's
TINY = {"levels": 2, "repeats": 1, "perturbation_runs": 1, "duration": 0.1,
        "pulses_per_joint": 1, "pulse_gap": 0.02}  # fmt: skip
#: the default grids of switch levels ``(c, release_c)`` (inf: latched), per controller
LEVELS: dict[str, list[str]] = {
    "energy": ["3,inf", "2,inf", "4,inf", "6,inf", "3,6", "3,12", "6,12"],
    "hybrid": ["8,inf", "16,inf", "24,inf", "8,100", "16,50", "16,100", "16,200", "24,100"],
}
#: the energy swing-up's gains searched, and how each is perturbed
SCALED = ("kp", "kd", "alpha", "energy_gain", "xk_kp", "xk_kv")
CATEGORY_COLUMNS = ("model", "velocity_noise", "torque_noise", "torque_response", "delay",
                    "perturbation")  # fmt: skip


@dataclasses.dataclass
class Candidate:
    """One candidate: its label, its ``hppo robustness`` overrides, and what it scored."""

    label: str
    overrides: list[str]
    scores: dict[str, float] = dataclasses.field(default_factory=dict)
    performance: float = math.nan
    seconds: float = math.nan
    #: overall minus the incumbent's, unit by unit, and that difference's standard error
    paired: tuple[float, float] = (math.nan, math.nan)
    #: the units the board's rule counted (:func:`hppo.evaluation.realai.units`)
    units: Any = dataclasses.field(default=None, repr=False)


def levels_overrides(text: str) -> tuple[str, list[str]]:
    """``"c,release_c"`` -> (label, the switch overrides); ``release_c`` inf latches."""
    c, release = (float(v) for v in text.split(","))
    rel = "inf" if math.isinf(release) else f"{release:g}"
    return (f"c={c:g} release_c={rel}",
            [f"controller.switch.c={c:g}", f"controller.switch.release_c={rel}"])  # fmt: skip


def gain_candidates(n: int, spread: float, seed: int) -> list[tuple[str, dict[str, float]]]:
    """The incumbent realaigym gains and ``n`` random ones around them."""
    import numpy as np

    from hppo.controllers.acrobot_energy import ACROBOT_DEFAULTS, ACROBOT_PRESET_DEFAULTS

    base = {**ACROBOT_DEFAULTS, **ACROBOT_PRESET_DEFAULTS[("acrobot", "realaigym")]}
    keys = [*SCALED, "xk_kd_margin", "pump_fraction"]
    inc = {k: float(base[k]) for k in keys}
    out = [("gains (incumbent)", inc)]
    rng = np.random.default_rng(seed)
    lo = math.log(1.0 + spread)
    for i in range(n):
        g = {k: inc[k] * math.exp(rng.uniform(-lo, lo)) for k in SCALED}
        g["xk_kd_margin"] = 1.0 + (inc["xk_kd_margin"] - 1.0) * math.exp(rng.uniform(-lo, lo))
        move = rng.uniform(-spread, spread) / 4
        g["pump_fraction"] = float(np.clip(inc["pump_fraction"] + move, 0.05, 0.95))
        out.append((f"gains #{i + 1}", {k: float(f"{v:.4g}") for k, v in g.items()}))
    return out


def score(cand: Candidate, base: list[str], protocol: Any, seed: int) -> Candidate:
    """Run the validation protocol and the performance run of one candidate."""
    from hppo.config import builders
    from hppo.config.compose import compose
    from hppo.evaluation.protocol import protocol_task, run_protocol
    from hppo.evaluation.realai import run_performance, scores, units

    cfg = compose("robustness", [*base, *cand.overrides], by="realaigym_choices")
    plant = builders.build_plant(cfg.plant)
    ctrl = builders.config_controller(cfg, plant, protocol_task(protocol))
    t0 = time.perf_counter()

    def factory() -> Any:
        return builders.build_estimator(cfg.estimator)

    runs = run_protocol(plant, ctrl, protocol, seed=seed, estimator_factory=factory)
    table = scores(runs)
    cand.scores = {str(c): float(s) for c, s in zip(table["category"], table["score"])}
    cand.units = units(runs)
    perf = run_performance(plant, ctrl, factory(), duration=protocol.duration)
    cand.performance = float(perf["score"])
    cand.seconds = time.perf_counter() - t0
    cats = " ".join(f"{cand.scores.get(c, math.nan):.3f}" for c in CATEGORY_COLUMNS)
    print(f"  {cand.label:<32} overall {cand.scores['overall']:.3f}  [{cats}]  performance "
          f"{cand.performance:.3f}  ({cand.seconds:.0f} s)", flush=True)  # fmt: skip
    return cand


def level_candidates(controller: str, texts: list[str]) -> list[Candidate]:
    """The grid's candidates, latched ones first (ties go to them), the incumbent marked.

    The incumbent: the table's levels for the controller on ``realaigym``
    (:func:`hppo.controllers.switching.default_levels`), added when the grid lacks it.
    """
    from hppo.controllers.switching import default_levels
    from hppo.plants import make_plant

    inc = default_levels(make_plant("acrobot", "realaigym"),
                         "energy" if controller == "energy" else None)  # fmt: skip
    pairs = [tuple(float(v) for v in t.split(",")) for t in texts]
    if inc not in pairs:
        pairs.append(inc)
    pairs.sort(key=lambda p: not math.isinf(p[1]))  # stable: latched first, in the given order
    out = []
    for c, release in pairs:
        label, ov = levels_overrides(f"{c},{release}")
        out.append(Candidate(label + (" (incumbent)" if (c, release) == inc else ""), ov))
    return out


def choose(cands: list[Candidate], margin: float) -> Candidate:
    """The incumbent, unless the best leads it by more than ``margin`` paired errors.

    The best: the highest overall score, ties to the earliest (latched first).  Sets each
    candidate's ``paired`` (its overall minus the incumbent's, and the standard error).
    """
    from hppo.reports.robustness import paired_difference

    inc = next((c for c in cands if "incumbent" in c.label), cands[0])
    for c in cands:
        d = paired_difference(inc.units, c.units)
        assert d is not None, "the candidates ran on the same protocol and seed"
        diff, se = d.loc[d["category"] == "overall", ["difference", "se"]].to_numpy()[0]
        c.paired = (float(diff), float(se))
    top = max(c.scores["overall"] for c in cands)
    best = next(c for c in cands if c.scores["overall"] >= top - 1e-12)
    diff, se = best.paired
    return best if diff > margin * se else inc  # margin * se >= 0: a lead, not a tie


def print_candidates(title: str, cands: list[Candidate], chosen: Candidate) -> None:
    """The stage's table: every candidate's categories, overall and performance."""
    head = f"{'candidate':<32} " + " ".join(f"{c[:8]:>8}" for c in CATEGORY_COLUMNS)
    print(f"\n{title}\n{head} {'overall':>8} {'- incumbent (SE)':>17} {'perform.':>8}")
    for c in cands:
        cells = " ".join(f"{c.scores.get(k, math.nan):>8.3f}" for k in CATEGORY_COLUMNS)
        mark = "  <- chosen" if c is chosen else ""
        vs = f"{c.paired[0]:+.3f} ({c.paired[1]:.3f})"
        print(f"{c.label:<32} {cells} {c.scores['overall']:>8.3f} {vs:>17} "
              f"{c.performance:>8.3f}{mark}")  # fmt: skip
    print(f"chosen: {chosen.label}: {' '.join(chosen.overrides) or '(the defaults)'}")


def stage(name: str, cands: list[Candidate], base: list[str], protocol: Any, seed: int,
          rows: list[Row], raw: dict[str, Any], margin: float) -> Candidate:  # fmt: skip
    """Score ``cands``, print the table, add the stage's row (against the incumbent's)."""
    print(f"\n{name}: {len(cands)} candidates on the validation split", flush=True)
    for c in cands:
        score(c, base, protocol, seed)
    chosen = choose(cands, margin)
    print_candidates(f"{name} (validation split; categories' scores by the board's rule)",
                     cands, chosen)  # fmt: skip
    inc = next((c for c in cands if "incumbent" in c.label), cands[0])
    rows.append(Row(f"{name}: chosen ({chosen.label}) vs incumbent, validation overall",
                    chosen.scores["overall"], inc.scores["overall"], unit="score",
                    note=f"chosen overrides: {' '.join(chosen.overrides)}"))  # fmt: skip
    raw[name] = {"candidates": [{k: v for k, v in dataclasses.asdict(c).items() if k != "units"}
                                for c in cands],
                 "chosen": chosen.label, "margin": margin}  # fmt: skip
    return chosen


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--controller", choices=("energy", "hybrid"), default="energy")
    ap.add_argument("--model", default=None, help="the trained hybrid (--controller hybrid)")
    ap.add_argument("--estimator", default="none", help="none (raw, the board's) | kalman")
    ap.add_argument("--gains", type=int, default=8, help="random gain candidates (energy)")
    ap.add_argument("--spread", type=float, default=0.3, help="relative spread of the gains")
    ap.add_argument("--levels", nargs="+", default=None,
                    help="switch levels 'c,release_c' (inf: latched)")  # fmt: skip
    ap.add_argument("--seed", type=int, default=0, help="the protocol's seed")
    ap.add_argument("--search-seed", type=int, default=0, help="the random gains' seed")
    ap.add_argument("--margin", type=float, default=2.0,
                    help="paired errors the best must lead the incumbent by")  # fmt: skip
    ap.add_argument("--scale", type=int, default=1,
                    help="the validation's size in the test's (levels, profiles)")  # fmt: skip
    ap.add_argument("--tiny", action="store_true", help="smoke size: measures nothing")
    add_out_option(ap)
    args = ap.parse_args(argv)
    if args.controller == "hybrid" and not args.model:
        ap.error("--controller hybrid needs --model <train run or its best/>")
    from hppo.evaluation.protocol import Protocol
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    if args.scale < 1 or args.margin < 0:
        ap.error(f"--scale must be >= 1 and --margin >= 0, got {args.scale}, {args.margin}")
    test = Protocol()
    size = {"levels": test.levels * args.scale,
            "perturbation_runs": test.perturbation_runs * args.scale}  # fmt: skip
    protocol = Protocol(split="validation", **(TINY if args.tiny else size))  # type: ignore[arg-type]
    base = [f"controller={args.controller}", f"estimator={args.estimator}", "performance=false"]
    base += [f"model={args.model}"] if args.model else []
    levels = args.levels or LEVELS[args.controller]
    if args.tiny:
        levels, args.gains = levels[:2], 1
    info = machine()
    rows: list[Row] = []
    raw: dict[str, Any] = {"protocol": dataclasses.asdict(protocol)}
    gains_ov: list[str] = []
    if args.controller == "energy":
        drawn = gain_candidates(args.gains, args.spread, args.search_seed)
        cands = [Candidate(label, [f"++controller.gains.{k}={v:g}" for k, v in g.items()])
                 for label, g in drawn]  # fmt: skip
        cands[0].overrides = []  # the incumbent: the table's defaults as they are
        gains_ov = stage("energy gains", cands, base, protocol, args.seed, rows, raw,
                         args.margin).overrides  # fmt: skip
    cands = level_candidates(args.controller, levels)
    for c in cands:
        c.overrides = gains_ov + c.overrides
    stage(f"{args.controller} switch levels", cands, base, protocol, args.seed, rows, raw,
          args.margin)  # fmt: skip
    print_table(f"realaigym_choices: {args.controller}, estimator {args.estimator}, "
                "validation split", rows, info)  # fmt: skip
    write_json("realaigym_choices", args, rows, info, raw)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
