"""The files of ``hppo compare``: tables, figures, GIFs and ``report.md``.

Every rendering is :mod:`hppo.reports`'; this module says what goes where
and writes the report's text about what ran from the objects' own
``describe()`` (never typed by hand).
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from hppo.commands.compare.cells import controller_labels, swings_up
from hppo.commands.compare.learning import (
    curve_protocol,
    eval_convergence_text,
    learning_curves_figure,
)
from hppo.commands.compare.ledger import claims_section
from hppo.commands.compare.models import Models
from hppo.commands.compare.noise import noise_figure
from hppo.config import paper
from hppo.evaluation.convergence import describe_rule, paper_converge_rule, run_convergence
from hppo.evaluation.metrics import (
    HOLD_ANGLE,
    HOLD_VERTICALITY,
    RECOVERY_TOLERANCE,
    SETTLE_TIME,
    SWINGUP_ANGLE,
    VERTICAL_BAR,
    VERTICAL_STEPS,
)
from hppo.evaluation.simulate import EvalResult
from hppo.reports.animation import write_gif
from hppo.reports.figures import plot_first_episodes
from hppo.reports.paper_tables import build_table
from hppo.reports.stats import METHOD_NAMES
from hppo.reports.tables import describe_text, latex_table, markdown_table, write_csv, write_text


def _success_bar(tasks: dict[str, Any]) -> str:
    parts = []
    for name, spec in sorted(tasks.items(), reverse=True):
        if name == "swingup_balance":
            parts.append(f"swingup_balance: every angle error < {spec.success_angle:g} deg over "
                         f"the last {spec.hold_window:g} s of {spec.episode_time:g} s")  # fmt: skip
        elif name == "balance":
            parts.append(f"balance: no fall for {spec.episode_time:g} s")
    return f"episodes meeting the task's bar ({'; '.join(parts)}), {METHOD_NAMES['wilson']} CI"


def convergence_rules(plant: str, models: Models, protocol: dict[str, Any]) -> dict[str, Any]:
    """The convergence rules the training runs applied, from a run's summary.

    ``rule``: the toolkit's (``converge_metric``), ``paper``: the paper's
    (``paper_converge_metric``, None where it does not apply), ``protocol``:
    the training protocol of the convergence row.
    """
    name = curve_protocol(plant)
    for (pl, _, pr, _), folder in sorted(models.items(), key=str):
        if (pl, pr) == (plant, name):
            conv = run_convergence(folder)
            return {"rule": conv["converge_metric"], "paper": conv["paper_converge_metric"],
                    "protocol": protocol[name], "main": protocol["main"]}  # fmt: skip
    return {"rule": {"column": "return", "bar": np.nan, "window": 0, "op": ">="}, "paper": None,
            "protocol": protocol[name], "main": protocol["main"]}  # fmt: skip


_MEDIAN = "median over seeds, a seed that never gets there counting as infinite"


def _convergence_text(rules: dict[str, Any]) -> str:
    rule, p = rules["rule"], rules["protocol"]
    what = (" (each training episode's is_success: the training task's own bar)"
            if rule["column"] == "success" else "")  # fmt: skip
    which = "(b) the training success rate" if rule["column"] == "success" else (
        "(a) the paper's rule on its Gym task")  # fmt: skip
    return (f"{which}: training episodes until the {describe_rule(rule)}{what} ({p['task']} "
            f"task, {p['preset']} preset, {p['action']} actions); {_MEDIAN}")  # fmt: skip


def _paper_convergence_text(rules: dict[str, Any]) -> str:
    paper, p = rules["paper"], rules["protocol"]
    if paper is None:
        swingup = paper_converge_rule("swingup")
        assert swingup is not None
        return (f"the paper's definition ({describe_rule(swingup.as_dict())}) is for the "
                f"swing-up tasks: n/a for the {p['task']} task this row trained on")  # fmt: skip
    return (f"(a) the paper's definition: training episodes until the {describe_rule(paper)} "
            f"({p['task']} task, {p['preset']} preset, {p['action']} actions); an episode's "
            "maximum verticality passes the bar once the pendulum swings near upright, which "
            f"exploration alone can do, so it need not measure learning; {_MEDIAN}")  # fmt: skip


def _facts(ran: dict[str, Any], rules: dict[str, Any]) -> dict[str, Any]:
    """What the row definitions quote, from the objects that ran."""
    imp = ran["scenarios"].get("impulse")
    return {
        "convergence": _convergence_text(rules),
        "paper_convergence": _paper_convergence_text(rules),
        "eval_convergence": eval_convergence_text(rules["main"]),
        "success": _success_bar(ran["tasks"]),
        "impulse": describe_text(imp) if imp else "no push",
        "dt": f"{ran['plant'].dt:g}",
        "recovery_tolerance": f"{RECOVERY_TOLERANCE:g}",
        "swingup_angle": f"{SWINGUP_ANGLE:g}",
        "hold_verticality": f"{HOLD_VERTICALITY:g}",
        "hold_angle": f"{HOLD_ANGLE:g}",
        "settle_time": f"{SETTLE_TIME:g}",
        "vertical_bar": f"{VERTICAL_BAR:g}",
        "vertical_steps": f"{VERTICAL_STEPS}",
        "vertical_time": f"{VERTICAL_STEPS * ran['plant'].dt:g}",
    }


LEARNER_COLOURS = {"ppo": "tab:blue", "hybrid": "tab:red"}


def representative(r: EvalResult) -> tuple[int, str]:
    """The episode that shows a cell as it is, and a label saying which and why.

    The cell's majority outcome (held if at least half the episodes succeeded),
    and among the episodes with that outcome the one whose mean absolute first
    angle error is the median: a typical episode, not the luckiest.
    """
    ok = np.asarray(r.success, dtype=bool)
    held = ok.mean() >= 0.5
    pool = np.flatnonzero(ok == held)
    err = np.nanmean(np.abs(np.where(r.valid, r.angle_errors[:, :, 0], np.nan)), axis=1)
    k = int(pool[np.argsort(err[pool], kind="stable")[(len(pool) - 1) // 2]])
    outcome = "held" if held else "failed"
    return k, f"episode {k} (seed {int(r.seeds[k])}), {outcome} like {len(pool)} of {r.n}"


def _typical(records: dict[str, EvalResult], plant: str, scenario: str,
             controllers: Sequence[str]) -> tuple[pd.DataFrame, dict[str, str]]:  # fmt: skip
    """Each controller's :func:`representative` episode under ``scenario``.

    The frame (t, first angle, verticality) and the label of each.
    """
    frames, which = [], {}
    for name in controllers:
        r = records.get(f"{plant}/{name}/{scenario}")
        if r is not None:
            k, which[name] = representative(r)
            frames.append(pd.DataFrame({"controller": name, "t": r.t,
                                        "angle_error_deg": np.rad2deg(r.angle_errors[k, :, 0]),
                                        "verticality": r.verticality[k]}))  # fmt: skip
    return pd.concat(frames, ignore_index=True), which


def _figures(out: Path, plant: str, records: dict[str, EvalResult], models: Models,
             ran: dict[str, Any], rules: dict[str, Any], gif_seconds: float,
             controllers: Sequence[str], labels: dict[str, str]) -> list[str]:  # fmt: skip
    written = []
    path = learning_curves_figure(out, plant, models, rules["main"], labels, LEARNER_COLOURS,
                                  max(1, int(rules["rule"]["window"])))  # fmt: skip
    if path is not None:
        written.append(path)
    angle = "theta1" if plant == "acrobot" else "theta"
    start = {c: "from hanging" if swings_up(c) else "from near upright"
             for c in controllers}  # fmt: skip
    none, which = _typical(records, plant, "none", controllers)
    written.append(plot_first_episodes(
        none, "angle_error_deg", out / f"{plant}_trajectories.png", labels=labels,
        starts={c: f" ({start[c]}; {w})" for c, w in which.items()}, size=(9, 4.0),
        ylabel=f"{angle} - upright [deg]",
        title=f"{plant}: a typical episode of each controller, no disturbance"))  # fmt: skip
    imp = ran["scenarios"].get("impulse")
    if imp is not None:
        t0, t1 = imp["start"], imp["start"] + imp["duration"]
        pushed, which_p = _typical(records, plant, "impulse", controllers)
        written.append(plot_first_episodes(
            pushed, "angle_error_deg", out / f"{plant}_push_response.png", labels=labels,
            starts={c: f" ({w})" for c, w in which_p.items()}, size=(9, 3.8),
            t_range=(t0 - 0.5, t1 + 1.9), ylim=(-15.0, 15.0),
            span=(t0, t1, f"push ({t0:g}-{t1:g} s)"), ylabel=f"{angle} - upright [deg]",
            title=f"{plant}: response to the push at t = {t0:g} s (typical episode; axis +-15 deg)",
        ))  # fmt: skip
    if plant == "acrobot":
        written.append(plot_first_episodes(
            none, "verticality", out / "acrobot_verticality.png", labels=labels,
            starts={c: f" ({w})" for c, w in which.items()}, size=(9, 3.6),
            ylim=(-1.05, 1.05), ylabel="verticality [1]",
            hline=(HOLD_VERTICALITY, f"{HOLD_VERTICALITY:g} (paper's switch)"),
            title="acrobot: verticality (typical episode, no disturbance)"))  # fmt: skip
    r = records.get(f"{plant}/hybrid/none")
    if r is not None and r.states.shape[0] and gif_seconds > 0:
        k, label = representative(r)
        if k < r.states.shape[0]:
            frames = _frames(ran["plant"], r, gif_seconds, episode=k)
            gif = write_gif(frames, out / f"{plant}_hybrid_swingup.gif")
            if gif is not None:
                written.append(gif)
                ran["gif"] = f"the hybrid's {label}"  # what the report says the GIF shows
    return [Path(p).name for p in written]


def _frames(plant: Any, r: EvalResult, seconds: float, fps: float = 25.0,
            episode: int = 0) -> list[np.ndarray]:  # fmt: skip
    """Rendered frames of recorded ``episode``, ``fps`` per second, ``seconds`` long."""
    from hppo.envs.rendering import render_frame

    every = max(1, round(1.0 / fps / r.dt))
    frames = []
    for k in range(0, min(r.states.shape[1], round(seconds / r.dt)), every):
        x = r.states[episode, k]
        if not np.all(np.isfinite(x)):
            break
        frames.append(render_frame(plant, x, float(np.nan_to_num(r.u[episode, k])), k * r.dt))
    return frames


def _what_ran(plant: str, ran: dict[str, Any], protocol: dict[str, Any],
              controllers: Sequence[str], labels: dict[str, str]) -> str:  # fmt: skip
    train = ", ".join(f"{k}: {protocol[k]}" for k in ("convergence", "main") if protocol.get(k))
    lines = [f"\nTraining protocol: {train}.", "", "What ran (each object's `describe()`):", ""]
    for name, spec in sorted(ran["tasks"].items()):
        who = ", ".join(labels[c] for c in controllers
                        if swings_up(c) == (name != "balance"))  # fmt: skip
        lines.append(f"- task {name} ({who}): start spread ±{spec.start_spread:g} on every "
                     f"state channel around the task's start, {spec.episode_time:g} s")  # fmt: skip
    lines += [f"- scenario {describe_text(d)}" for d in ran["scenarios"].values()]
    lines += [f"- controller {labels[c]}: {describe_text(d)}"
              for c, d in ran["controllers"].items()]  # fmt: skip
    return "\n".join(lines) + "\n"


#: how a training run ended, from its ``train_summary.json``
ENDINGS = {"stop_when": "reached the bar", "plateau": "plateaued", "max_seconds": "time limit"}


def budget_table(models: Models) -> pd.DataFrame:
    """Every training run: its budget, the steps it trained and how it ended.

    The budget is ``total_steps``; the ending one of :data:`ENDINGS`, else ``budget``
    (spent) or ``interrupted``.
    """
    rows = []
    for (plant, learner, proto, seed), folder in sorted(models.items(), key=str):
        summary = json.loads((folder / "train_summary.json").read_text())
        meta = json.loads((folder / "model_meta.json").read_text())
        stopped = summary.get("stopped_early") or {}
        ended = ("interrupted" if summary.get("interrupted")
                 else ENDINGS.get(str(stopped.get("reason")), "budget"))  # fmt: skip
        score = summary.get("stop_score") or {}
        rows.append({"plant": plant, "protocol": proto, "controller": learner, "seed": seed,
                     "budget": int(meta["config"]["total_steps"]),
                     "steps": int(summary["num_timesteps"]), "ended": ended,
                     "confirmed": score.get("value", np.nan),
                     "confirmed_episodes": score.get("episodes", np.nan),
                     "confirmed_metric": score.get("metric", "")})  # fmt: skip
    return pd.DataFrame(rows, columns=["plant", "protocol", "controller", "seed", "budget",
                                       "steps", "ended", "confirmed", "confirmed_episodes",
                                       "confirmed_metric"])  # fmt: skip


def _budget_text(budgets: pd.DataFrame, plant: str) -> str:
    """The training budgets of a plant's learners, as report lines."""
    lines = ["\nTraining budgets (agent steps; the same upper bound for every learner of a "
             "protocol):", ""]  # fmt: skip
    for (proto, learner), g in budgets[budgets.plant == plant].groupby(
            ["protocol", "controller"], sort=False):  # fmt: skip
        ends = ", ".join(f"{v} {k}" for k, v in g["ended"].value_counts().items())
        # "N plateaued" is in ends already
        plateau = "did not plateau in every run" if (g["ended"] == "budget").any() else ""
        lines.append(f"- {proto} / {controller_labels([str(learner)])[str(learner)]}: budget "
                     f"{g['budget'].max():,}, trained {int(g['steps'].median()):,} steps "
                     f"(median; {g['steps'].min():,}-{g['steps'].max():,}) over {len(g)} "
                     f"seed(s); {ends}" + (f"; {plateau}" if plateau else "")
                     + _confirmed_text(g))  # fmt: skip
    return "\n".join(lines) + "\n"


def _confirmed_text(g: pd.DataFrame) -> str:
    """The confirmed scores of the runs that stopped at the bar (the figure they report)."""
    c = g["confirmed"].dropna()
    if c.empty:
        return ""
    n = int(g["confirmed_episodes"].dropna().iloc[0])
    metric = g.loc[g["confirmed"].notna(), "confirmed_metric"].iloc[0]
    return (
        f"; the reported score, {metric} confirmed on {n} fresh episodes: "
        f"{c.min():.3f}-{c.max():.3f} (median {c.median():.3f}, {len(c)} run(s))"
    )


def write_compare_outputs(
    run_dir: Path, plants: list[str], episodes: pd.DataFrame, conv: pd.DataFrame,
    records: dict[str, EvalResult], models: Models, ran: dict[str, dict[str, Any]], *,
    command: str, seeds: int, episodes_per_cell: int, experiment: str,
    protocols: dict[str, Any], gif_seconds: float, t0: float,
    noise: dict[str, pd.DataFrame] | None = None, estimator: str = "kalman",
    robustness: dict[str, pd.DataFrame] | None = None,
    controllers: Sequence[str] = paper.CONTROLLERS,
) -> dict[str, pd.DataFrame]:  # fmt: skip
    """Write every file of a compare run into ``run_dir``; returns the tables by plant.

    Each table has a column per controller of ``controllers``, in that order.
    """
    labels = controller_labels(controllers)
    write_csv(episodes, run_dir / "episodes.csv")
    write_csv(conv, run_dir / "convergence.csv")
    budgets = budget_table(models)
    write_csv(budgets, run_dir / "budgets.csv")
    report = ["# hppo compare: the paper's Tables, measured\n", f"Command: `{command}`\n",
              f"Seeds: {seeds} (training and evaluation); {episodes_per_cell} evaluation "
              "episodes per (controller, scenario, seed); "
              f"experiment `{experiment}`.\n"]  # fmt: skip
    tables = {}
    defined: dict[tuple[str, str], str] = {}
    rules = {p: convergence_rules(p, models, protocols[p]) for p in plants}
    for plant in plants:
        n = paper.TABLE_NUMBER[plant]
        na = {(m, c): "n/a (starts upright)" for c in controllers if not swings_up(c)
              for m in ("swingup_time_s", "swingup_mean_abs_u", "swingup_tv_u_per_s")}  # fmt: skip
        if rules[plant]["paper"] is None:  # the paper's rule is for the swing-up tasks
            task = rules[plant]["protocol"]["task"]
            na |= {("paper_convergence_episodes", c): f"n/a ({task} task)"
                   for c in controllers}  # fmt: skip
        table = build_table(plant, paper.ROWS[plant], episodes, conv,
                            controllers=tuple(controllers), labels=labels,
                            claims=paper.PAPER, claimed=paper.CLAIMED,
                            not_applicable=na)  # fmt: skip
        tables[plant] = table
        caption = (f"Table {n} ({plant}, {protocols[plant]['main']['preset']} preset): "
                   f"{seeds} seed(s) x {episodes_per_cell} episodes; success rates with the "
                   f"{METHOD_NAMES['wilson']} 95 % CI, other metrics mean [95 % CI, "
                   f"{METHOD_NAMES['bootstrap']}]; n: the episodes (seeds) a row is over, "
                   "(n=k) a cell over fewer finite values; the paper's claim beside.")  # fmt: skip
        write_csv(table, run_dir / f"table{n}.csv")
        write_text(run_dir / f"table{n}.md", f"{caption}\n\n" + markdown_table(table))
        write_text(run_dir / f"table{n}.tex", latex_table(table, caption))
        facts = _facts(ran[plant], rules[plant])
        defined |= {(plant, m): d for m, _, d in paper.definitions(plant, facts)}
        defs = "\n".join(f"- **{m}** [{u}]: {d}" for m, u, d in paper.definitions(plant, facts))
        report += [f"## Table {n}: {plant}\n", caption + "\n", markdown_table(table),
                   "\nMetrics:\n\n" + defs + "\n",
                   _what_ran(plant, ran[plant], protocols[plant], controllers, labels),
                   _budget_text(budgets, plant)]  # fmt: skip
    report.append(claims_section(run_dir, plants, episodes, conv, ran, defined, labels))
    if robustness:
        from hppo.commands.compare.robustness import robustness_markdown

        write_csv(pd.concat(robustness.values(), ignore_index=True), run_dir / "robustness.csv")
        report += [robustness_markdown(t, labels) for t in robustness.values()]
    for plant in plants:
        names = _figures(run_dir, plant, records, models, ran[plant], rules[plant], gif_seconds,
                         controllers, labels)  # fmt: skip
        if noise and plant in noise:
            names.append(noise_figure(noise[plant], run_dir / f"{plant}_noise.png", estimator).name)
        report.append(f"\n## Figures: {plant}\n")
        if "gif" in ran[plant]:
            report.append(f"The GIF shows {ran[plant]['gif']}.\n")
        report += [f"![{f}]({f})\n" for f in names]
    if noise:
        write_csv(pd.concat(noise.values(), ignore_index=True), run_dir / "noise.csv")
    report.append(f"\nWall time: {time.perf_counter() - t0:.0f} s on {os.cpu_count()} cores.\n")
    write_text(run_dir / "report.md", "\n".join(report))
    return tables
