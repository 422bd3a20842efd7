"""``hppo robustness``: one controller scored on RealAIGym's robustness protocol.

The protocol is :mod:`hppo.evaluation.protocol`, its scores (the board's rule, whether
the figure is the board's, the RealAI performance score) :mod:`hppo.evaluation.realai`;
its runs, scores, report and figures are written to the run folder.
"""

from __future__ import annotations

import functools
import math
import time
from pathlib import Path
from typing import Any

from hppo.evaluation.protocol import PROTOCOL_PLANTS, Protocol, protocol_task, run_protocol
from hppo.evaluation.realai import (
    PERFORMANCE_NORMS,
    VALIDATION_PERFORMANCE,
    board_differences,
    performance_ceiling,
    plant_differences,
    run_performance,
    scores,
    units,
)
from hppo.plants.base import Plant

#: the files of a robustness run (never overwritten)
OUTPUT_FILES: tuple[str, ...] = ("runs.csv", "units.csv", "scores.csv", "performance.csv",
                                 "scores.md")  # fmt: skip
PLOT_FILES: tuple[str, ...] = ("scores.png", "levels.png")


def _estimator_line(estimator: Any, designed: dict[str, dict[str, Any]]) -> str:
    """What reached the controller: the raw measurements, or the one estimator designed.

    ``designed``: the estimator as each category bound and designed it (one entry when
    every category's design is the same, as the protocol's are).
    """
    from hppo.commands.evaluate import _describe
    from hppo.reports.tables import describe_text

    if not designed:
        return (f"estimator: {_describe(estimator)}: the controller sees the raw measurements, "
                "as on the board")  # fmt: skip
    groups: dict[str, list[str]] = {}
    for category, d in designed.items():
        groups.setdefault(describe_text(d), []).append(category)
    if len(groups) == 1:
        (desc,) = groups
        line = f"estimator, designed once and part of the controller: {desc}"
        measured = next(iter(designed.values())).get("measured")
        if measured == "positions":
            line += " (it reads the angles only: the velocity noise does not reach it)"
        return line
    parts = [f"{', '.join(cats)}: {desc}" for desc, cats in groups.items()]
    return "estimator, as designed for each category: " + "; ".join(parts)


def verdict_line(score: float, differences: list[str], estimator: dict[str, Any]) -> str:
    """The first line printed: the score, and whether it is the board's figure (and why not)."""
    if differences:
        return (f"robustness score {score:.3f}: not the board's figure ("
                + "; ".join(differences) + ")")  # fmt: skip
    how = ("with an estimator declared part of the controller" if estimator
           else "on the raw measurements")  # fmt: skip
    return f"robustness score {score:.3f}: the board's figure (RealAIGym robustness v2, {how})"


def performance_line(perf: dict[str, float], comparable: bool, ceiling: float | None = None) -> str:
    """The performance score's line: score, success and the criteria.

    ``perf`` with ``runs`` (the validation split's, :data:`VALIDATION_PERFORMANCE`): the mean
    over those runs, and never the board's figure.  ``ceiling``: the most any swing-up can
    score at the run's torque smoothness (:func:`~hppo.evaluation.realai.performance_ceiling`).
    """
    dims = {"swingup_time": "s", "energy": "J", "torque_cost": "N^2 m^2 s",
            "torque_smoothness": "N m", "velocity_cost": "rad^2/s"}  # fmt: skip
    crit = ", ".join(f"{k.replace('_', ' ')} {perf[k]:.3g} {dims[k]}" for k in PERFORMANCE_NORMS)
    if ceiling is not None:
        crit += f"; at this torque smoothness any swing-up scores at most {ceiling:.3f}"
    if "runs" in perf:
        runs = f"{int(perf['runs'])} runs of 10 s from hanging +- {perf['spread']:g}"
        return (f"performance score {perf['score']:.3f} (validation, for choosing: the mean over "
                f"{runs} on each channel, {perf['success']:.0%} swung up; the swung-up runs' "
                f"mean {crit})")  # fmt: skip
    tag = "the board's figure" if comparable else "not the board's plant"
    return (f"performance score {perf['score']:.3f} ({tag}; RealAI score v2, one 10 s run from "
            f"hanging, {'swung up' if perf['success'] else 'not swung up'}: {crit})")  # fmt: skip


def _settings(plant: Plant[Any], controller: Any, estimator: Any, protocol: Protocol,
              seed: int, runs: int, seconds: float,
              designed: dict[str, dict[str, Any]] | None = None) -> list[str]:  # fmt: skip
    """The bullets of ``scores.md``, from the objects that ran."""
    from hppo.commands.evaluate import _describe

    cats = ", ".join(f"{c} ({protocol.runs(c)})" for c in protocol.categories)
    tol = ", ".join(f"{t:g}" for t in protocol.tolerance)
    return [
        f"plant: {plant.name}, preset `{plant.preset}`, dt = {plant.dt:g} s, "
        f"{plant.integrator} x {plant.substeps}, |u| <= {plant.input_limit:g} {plant.input_unit}",
        f"plant parameters: {plant.describe()['params']}",
        f"controller: {_describe(controller)}",
        _estimator_line(estimator, designed or {}),
        f"runs: {runs} of {protocol.duration:g} s from {list(protocol.start)}; success: the "
        f"final true state within ({tol}) of upright (angles wrapped)",
        f"split: {protocol.split} (row seeds {protocol.seed(seed)} + row"
        + (
            "; the published levels)"
            if protocol.split == "test"
            else "; levels drawn at random, one per stratum of the published ranges: for "
            "choosing, not reporting)"
        ),
        f"categories (runs): {cats}; {protocol.levels} levels each",
        f"wall time: {seconds:.1f} s",
        "this is hppo's re-implementation of RealAIGym's robustness protocol (v2) and scores "
        "on hppo's simulator, not their code, their simulator or their hardware",
    ]


def run_robustness(cfg: Any, run_dir: Path, command: str | None = None) -> dict[str, Any]:
    """The ``hppo robustness`` task: the protocol's runs and their tables, into ``run_dir``.

    The runs, then ``runs.csv`` (one row per run), ``units.csv`` (the units the board's
    rule counts, :func:`~hppo.evaluation.realai.units`: what ``hppo report`` pairs across a
    sweep's jobs), ``scores.csv`` and ``scores.md`` (per category and overall, by the
    board's rule), ``performance.csv`` (the RealAI performance
    score, unless ``performance=false``) and, with ``plots``, ``scores.png`` and
    ``levels.png``.  Returns the scores by category, ``score`` (overall),
    ``board_comparable`` and ``performance``.
    """
    from hppo.config import builders
    from hppo.config.base import ConfigError
    from hppo.reports.robustness import plot_levels, plot_scores, score_table, scores_markdown
    from hppo.reports.tables import write_csv, write_text
    from hppo.rl.ppo import one_torch_thread
    from hppo.runs.folders import command_line, refuse_overwrite

    one_torch_thread()
    run_dir = Path(run_dir)
    plots = bool(cfg.get("plots", True))
    refuse_overwrite(run_dir, (*OUTPUT_FILES, *(PLOT_FILES if plots else ())), "robustness")
    protocol = builders.build_protocol(cfg.protocol)
    if str(cfg.plant.name) not in PROTOCOL_PLANTS:
        raise ConfigError(
            f"the robustness protocol (RealAIGym's) is defined for the "
            f"{' and the '.join(PROTOCOL_PLANTS)}, not the {cfg.plant.name}: use "
            f"plant={PROTOCOL_PLANTS[0]} (its preset realaigym is the board's robot)"
        )
    plant = builders.build_plant(cfg.plant)
    builders.refuse_balancer_from_hanging(cfg, protocol_task(protocol))
    controller = builders.config_controller(cfg, plant, protocol_task(protocol))
    seed = int(cfg.seed)
    label = builders.controller_label(cfg.controller)
    estimator = builders.build_estimator(cfg.get("estimator"))
    total = sum(protocol_task(protocol).max_steps(plant.dt) for _ in protocol.categories)
    from tqdm.auto import tqdm

    t0 = time.perf_counter()
    with tqdm(total=total, desc=f"robustness {label}", unit="period", mininterval=0.5,
              disable=not bool(cfg.get("progress", True))) as bar:  # fmt: skip
        factory = functools.partial(builders.build_estimator, cfg.get("estimator"))
        runs = run_protocol(plant, controller, protocol, seed=seed, progress=bar.update,
                            estimator_factory=factory)  # fmt: skip
    seconds = time.perf_counter() - t0
    designed = runs.attrs.get("estimators") or {}
    perf = None
    if cfg.get("performance", True):
        choose = VALIDATION_PERFORMANCE if protocol.split == "validation" else {}
        perf = run_performance(plant, controller, factory(), seed=protocol.seed(seed), **choose)
    ids = {"controller": label, "plant": plant.name, "preset": str(plant.preset),
           "estimator": estimator.name, "split": protocol.split}  # fmt: skip
    for j, (k, v) in enumerate(ids.items()):
        runs.insert(j, k, v)
    differences = board_differences(protocol, plant, designed)
    table = score_table(scores(runs))
    table.insert(0, "controller", label)
    table["estimator"], table["split"] = estimator.name, protocol.split
    table["board_comparable"] = not differences
    run_dir.mkdir(parents=True, exist_ok=True)
    write_csv(runs, run_dir / "runs.csv")
    write_csv(units(runs), run_dir / "units.csv")
    write_csv(table, run_dir / "scores.csv")
    plant_differs = bool(plant_differences(plant))
    if perf is not None:
        import pandas as pd

        write_csv(pd.DataFrame([{"controller": label, "plant": plant.name,
                                 "preset": str(plant.preset), "estimator": estimator.name,
                                 "split": protocol.split, **perf,
                                 "board_comparable": not plant_differs
                                 and protocol.split == "test"}]),
                  run_dir / "performance.csv")  # fmt: skip
    cmd = command if command is not None else command_line()
    title = (f"Robustness (RealAIGym protocol): {label} · {plant.name} ({plant.preset}) · "
             f"estimator {estimator.name} · {protocol.split} split")  # fmt: skip
    verdict = verdict_line(float(table["score"].iloc[-1]), differences, designed)
    lines = [verdict]
    if perf is not None:
        smooth = perf["torque_smoothness"]
        ceiling = performance_ceiling(plant, smooth) if math.isfinite(smooth) else None
        lines.append(performance_line(perf, not plant_differs, ceiling))
    settings = _settings(plant, controller, estimator, protocol, seed, len(runs), seconds,
                         designed)  # fmt: skip
    write_text(run_dir / "scores.md", scores_markdown(title, cmd, settings, table, lines))
    if plots:
        plot_scores(table, run_dir / "scores.png", title)
        plot_levels(runs, run_dir / "levels.png", title)
    for line in lines:
        print(line)
    print(title)
    print(f"{len(runs)} runs in {seconds:.1f} s; command: {cmd}")
    for r in table.to_dict("records"):
        cat = str(r["category"])
        counts = "" if cat == "overall" else f"  ({int(r['passed'])}/{int(r['units'])} {r['unit']})"
        print(f"  {cat:<16} {float(r['score']):.3f}  fraction of runs {float(r['fraction']):.3f}"
              f"{counts}")  # fmt: skip
    print(f"written to {run_dir}")
    out: dict[str, Any] = {"run_dir": str(run_dir), "seconds": seconds,
                           "board_comparable": not differences}  # fmt: skip
    out.update({str(c): float(v) for c, v in zip(table["category"], table["score"])})
    out["score"] = out.pop("overall")
    if perf is not None:
        out["performance"] = perf["score"]
    return out
