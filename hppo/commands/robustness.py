"""``hppo robustness``: one controller scored on RealAIGym's robustness protocol.

The protocol is :mod:`hppo.evaluation.protocol`; its runs, scores, report and figures are
written to the run folder.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Any

from hppo.evaluation.protocol import PROTOCOL_PLANTS, Protocol, protocol_task, run_protocol, scores
from hppo.plants.base import Plant

#: the files of a robustness run (never overwritten)
OUTPUT_FILES: tuple[str, ...] = ("runs.csv", "scores.csv", "scores.md")
PLOT_FILES: tuple[str, ...] = ("scores.png", "levels.png")


def _estimator_line(estimator: Any, designed: dict[str, dict[str, Any]]) -> str:
    """What reached the controller: the measurements, or the estimator of each category.

    The estimator as each category bound and designed it (categories with the same design
    share one entry).
    """
    from hppo.commands.evaluate import _describe
    from hppo.reports.tables import describe_text

    if not designed:
        return f"estimator: {_describe(estimator)} (the controller gets the measurements)"
    groups: dict[str, list[str]] = {}
    for category, d in designed.items():
        groups.setdefault(describe_text(d), []).append(category)
    parts = [f"{', '.join(cats)}: {desc}" for desc, cats in groups.items()]
    return "estimator, as designed for each category: " + "; ".join(parts)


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
        f"final true state within ({tol}) of upright (angles wrapped); seeds {seed} + row",
        f"categories (runs): {cats}; {protocol.levels} levels each",
        f"wall time: {seconds:.1f} s",
        "this is hppo's re-implementation of RealAIGym's acrobot robustness protocol (v2) on "
        "hppo's simulator, not their code, their simulator or their hardware",
    ]


def run_robustness(cfg: Any, run_dir: Path, command: str | None = None) -> dict[str, Any]:
    """The ``hppo robustness`` task: the protocol's runs and their tables, into ``run_dir``.

    The runs, then ``runs.csv`` (one row per run), ``scores.csv`` and ``scores.md`` (per
    category and overall) and, with ``plots``, ``scores.png`` and ``levels.png``.  Returns
    the scores by category and ``score`` (overall).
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
            f"the robustness protocol (RealAIGym's) is defined for the acrobot, not the "
            f"{cfg.plant.name}: use plant=acrobot (its preset realaigym by default, or "
            "plant.preset=paper | spong1994 | gymnasium)"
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
    ids = {"controller": label, "plant": plant.name, "preset": str(plant.preset),
           "estimator": estimator.name}  # fmt: skip
    for j, (k, v) in enumerate(ids.items()):
        runs.insert(j, k, v)
    table = score_table(scores(runs))
    table.insert(0, "controller", label)
    run_dir.mkdir(parents=True, exist_ok=True)
    write_csv(runs, run_dir / "runs.csv")
    write_csv(table, run_dir / "scores.csv")
    cmd = command if command is not None else command_line()
    title = (f"Robustness (RealAIGym protocol): {label} · {plant.name} ({plant.preset}) · "
             f"estimator {estimator.name}")  # fmt: skip
    settings = _settings(plant, controller, estimator, protocol, seed, len(runs), seconds,
                         runs.attrs.get("estimators"))  # fmt: skip
    write_text(run_dir / "scores.md", scores_markdown(title, cmd, settings, table))
    if plots:
        plot_scores(table, run_dir / "scores.png", title)
        plot_levels(runs, run_dir / "levels.png", title)
    print(title)
    print(f"{len(runs)} runs in {seconds:.1f} s; command: {cmd}")
    for r in table.to_dict("records"):
        print(f"  {r['category']!s:<16} {float(r['score']):.3f}  "
              f"({int(r['successes'])}/{int(r['runs'])})")  # fmt: skip
    print(f"written to {run_dir}")
    out: dict[str, Any] = {"run_dir": str(run_dir), "seconds": seconds}
    out.update({str(c): float(v) for c, v in zip(table["category"], table["score"])})
    out["score"] = out.pop("overall")
    return out
