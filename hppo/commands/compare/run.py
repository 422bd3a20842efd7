"""``hppo compare``: the paper's Tables 1 and 2, measured, with figures and a report.

For each plant it trains standalone PPO and the hybrid over ``seeds`` seeds
(:mod:`hppo.commands.compare.models`), then evaluates every controller of
:data:`hppo.config.paper.CONTROLLERS` under each scenario — every cell
built from an ``hppo evaluate`` config by the same builders and run by the
same :func:`~hppo.evaluation.simulate.simulate` as ``hppo evaluate`` — and
writes:

- ``episodes.csv``: one row per (plant, controller, scenario, seed, episode);
- ``convergence.csv``: convergence per (plant, learner, seed) by three rules, each
  labelled: the paper's, the training success rate and the evaluations'
  (:mod:`hppo.commands.compare.learning`, :mod:`hppo.evaluation.convergence`);
- ``table1.*`` (cart–pole) and ``table2.*`` (acrobot) as CSV, Markdown and
  LaTeX, each cell with its 95 % CI and the paper's claim beside it;
- figures (learning curves, a typical episode of each controller from
  hanging and under the push, the acrobot's verticality, success against the
  sensor-noise level with and without the estimator, by the task's bar and held by the
  balance task's fall bar: ``noise.csv``) and a GIF
  of a typical episode of the hybrid per plant;
- ``report.md`` with the tables, the metric definitions, what ran and the figures.

Protocol (every choice is a config value under ``compare.<plant>``):
every cell runs plant -> sensor -> estimator (``estimator``, default kalman)
-> controller.  PPO and the hybrid are trained on ``swingup_balance``
(``main``) over the ``robust`` disturbance with the estimator in the loop,
their best model kept on a mixed evaluation and training stopped once it
holds (``hppo train``'s protocol); on the
cart–pole also on the Gym balance task (``convergence``: gymnasium preset,
discrete actions, the paper's Table 1 setup) for the convergence row.
Controllers that can swing up (PPO, hybrid, energy) are evaluated on
``swingup_balance`` from hanging; the balance-only controllers (SMC, LQR) on
``balance`` from near upright, which is the paper's "manual start".
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path
from typing import Any, NamedTuple, cast

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from hppo.commands.compare.cells import cell_config, claim_cells
from hppo.commands.compare.learning import convergence_table
from hppo.commands.compare.models import Models, compared, evaluated_model, train_models
from hppo.commands.compare.noise import noise_sweep
from hppo.commands.compare.outputs import write_compare_outputs
from hppo.commands.compare.robustness import compare_robustness
from hppo.config import builders, paper
from hppo.config.plain import as_dict
from hppo.evaluation.metrics import divergence_warning, episode_metrics
from hppo.evaluation.protocol import PROTOCOL_PLANTS
from hppo.evaluation.seeds import overlap, table_seed
from hppo.evaluation.simulate import EvalResult, recorded_values, simulate
from hppo.runs import resources, tracking
from hppo.runs.folders import command_line
from hppo.validation import count

#: one evaluation job: a plant and a controller, every scenario and seed
Cell = tuple[str, str]
#: what :func:`_evaluate_cells` returns: per-episode rows, seed 0's records, and what ran
#: (describe())
CellResult = tuple[list[pd.DataFrame], dict[str, EvalResult], dict[str, Any]]
#: what a job returns: its cells, and its rows of the noise sweep and of the robustness
#: protocol (None where they do not run)
JobResult = tuple[CellResult, pd.DataFrame | None, pd.DataFrame | None]


def _evaluate_cells(cfg: DictConfig, plant: str, name: str, seeds: int,
                    models: Models) -> CellResult:  # fmt: skip
    """Every (scenario, seed) of one (plant, controller): ``episodes`` batched episodes."""
    rows: list[pd.DataFrame] = []
    records: dict[str, EvalResult] = {}
    ran: dict[str, Any] = {"scenarios": {}, "controllers": {}, "tasks": {}, "claim_cells": {}}
    tables = [str(s) for s in cfg.scenarios]
    for scenario in tables + claim_cells(plant, name):  # the ledger's cells: no figures
        ecfg = cell_config(cfg, plant, name, scenario)
        for seed in range(seeds):
            model = evaluated_model(models, plant, name, seed)
            ecfg.model = None if model is None else str(model)
            p, spec, dist, ctrl, est = builders.build_evaluation(
                ecfg, balancer_from_hanging=scenario not in tables
            )
            # seed 0's record feeds the figures: every episode's states, to pick a
            # typical one for the GIF
            res = simulate(p, spec, dist, ctrl, episodes=int(cfg.episodes), seed=table_seed(seed),
                           record=int(cfg.episodes) if seed == 0 and scenario in tables else 0,
                           estimator=est)  # fmt: skip
            df = episode_metrics(res, balanced_from="start" if spec.name == "balance"
                                 else "auto")  # fmt: skip
            df.insert(0, "episode", np.arange(len(df)))
            for k, v in (("seed", seed), ("scenario", scenario), ("task", spec.name),
                         ("controller", name), ("plant", plant)):  # fmt: skip
                df.insert(0, k, v)
            rows.append(df)
            if seed == 0 and scenario not in tables:
                ran["claim_cells"][f"{scenario}/{name}"] = spec
            elif seed == 0:
                records[f"{plant}/{name}/{scenario}"] = res
                ran["scenarios"][str(scenario)] = dist.describe()
                ran["controllers"][name] = ctrl.describe()
                ran["estimator"] = est.describe()
                ran["tasks"][spec.name] = spec
                ran["plant"] = p
    return rows, records, ran


def _controller_job(cfg: DictConfig, plant: str, name: str, seeds: int,
                    models: Models) -> JobResult:  # fmt: skip
    """All compare measures of one (plant, controller).

    Its cells of the tables, its points of the noise figure (``noise_episodes`` > 0) and
    its rows of the robustness protocol (``robustness`` set, on a plant the protocol has).
    """
    cells = _evaluate_cells(cfg, plant, name, seeds, models)
    noise = robust = None
    if int(cfg.noise_episodes) > 0:
        noise = noise_sweep(cfg, plant, models, int(cfg.noise_episodes), controllers=(name,))
    if cfg.get("robustness") is not None and plant in PROTOCOL_PLANTS:
        robust = compare_robustness(cfg, plant, models, seeds, controllers=(name,))
    return cells, noise, robust


def _controller_worker(args: tuple[str, str, str, int, Models]) -> JobResult:
    """Worker: :func:`_controller_job` from a YAML config (runs in a subprocess)."""
    from hppo.config.commands import register_configs
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    register_configs()
    yaml_text, plant, name, seeds, models = args
    cfg = OmegaConf.create(yaml_text)
    assert isinstance(cfg, DictConfig)
    return _controller_job(cfg, plant, name, seeds, models)


class Measured(NamedTuple):
    """What :func:`evaluate_all` measured."""

    episodes: pd.DataFrame  #: one row per (plant, controller, scenario, seed, episode)
    records: dict[str, EvalResult]  #: seed 0's record of every cell, by plant/controller/scenario
    ran: dict[str, dict[str, Any]]  #: per plant, describe() of what ran
    noise: dict[str, pd.DataFrame]  #: per plant, the noise sweep (empty when off)
    robustness: dict[str, pd.DataFrame]  #: per plant the protocol has (empty when off)


def evaluate_all(cfg: DictConfig, plants: list[str], seeds: int, models: Models) -> Measured:
    """Every (plant, controller, scenario, seed)'s episodes, and each pair's sweeps.

    ``episodes`` batched episodes per (plant, controller, scenario, seed); and, per
    (plant, controller), its noise sweep and robustness protocol.

    One job per (plant, controller), ``workers`` at a time (in subprocesses
    when more than one; the learned controllers first, as the longest); the
    results are merged in the order of the loops, so the tables do not depend
    on the number of workers.
    """
    import concurrent.futures as cf
    import multiprocessing

    from tqdm.auto import tqdm

    cells: list[Cell] = [(p, n) for p in plants for n in compared(cfg)]
    longest = sorted(cells, key=lambda c: (c[1] not in ("ppo", "hybrid"),
                                           c[0] not in PROTOCOL_PLANTS))  # fmt: skip
    workers = max(1, min(int(cfg.workers), len(cells), os.cpu_count() or 1))
    done: dict[Cell, JobResult] = {}
    with tqdm(total=len(cells), desc="evaluate", unit="controller") as bar:
        if workers == 1:
            for cell in longest:
                done[cell] = _controller_job(cfg, *cell, seeds, models)
                bar.update()
        else:
            text = OmegaConf.to_yaml(cfg, resolve=True)
            ctx = multiprocessing.get_context("spawn")
            with cf.ProcessPoolExecutor(workers, mp_context=ctx) as pool:
                futures = {pool.submit(_controller_worker, (text, *cell, seeds, models)): cell
                           for cell in longest}  # fmt: skip
                for fut in cf.as_completed(futures):
                    done[futures[fut]] = fut.result()
                    bar.set_postfix_str(" ".join(futures[fut]), refresh=False)
                    bar.update()
    rows: list[pd.DataFrame] = []
    records: dict[str, EvalResult] = {}
    ran: dict[str, dict[str, Any]] = {
        p: {"scenarios": {}, "controllers": {}, "tasks": {}, "claim_cells": {}} for p in plants
    }
    noise: dict[str, list[pd.DataFrame]] = {}
    robust: dict[str, list[pd.DataFrame]] = {}
    for plant, name in cells:
        (r, rec, what), n, rb = done[(plant, name)]
        rows += r
        records.update(rec)
        for k in ("scenarios", "controllers", "tasks", "claim_cells"):
            ran[plant][k].update(what[k])
        ran[plant].update({k: what[k] for k in ("estimator", "plant") if k in what})
        for table, part in ((noise, n), (robust, rb)):
            if part is not None:
                table.setdefault(plant, []).append(part)
    return Measured(pd.concat(rows, ignore_index=True), records, ran,
                    {p: pd.concat(v, ignore_index=True) for p, v in noise.items()},
                    {p: pd.concat(v, ignore_index=True) for p, v in robust.items()})  # fmt: skip


def _warn_diverged(episodes: pd.DataFrame) -> None:
    """One line on stderr if any episode of the tables diverged, naming the cells."""
    warning = divergence_warning(episodes["end_reason"])
    if warning:
        bad = episodes[episodes["end_reason"] == "diverged"]
        cells = sorted({"/".join(map(str, k)) for k in
                        zip(bad["plant"], bad["controller"], bad["scenario"])})  # fmt: skip
        print(f"hppo compare: warning: {warning} (in {', '.join(cells)})", file=sys.stderr)


def _check_seeds(cfg: DictConfig, plants: list[str]) -> None:
    """Refuse tables that would reuse starts the training runs chose or confirmed on.

    ``best/`` is chosen on the training evaluations' starts and a stop confirmed on
    others (:mod:`hppo.evaluation.seeds`); the tables must be measured on neither.
    """
    from hppo.config.base import ConfigError

    for plant in plants:
        proto = cfg.compare[plant].main
        confirm = int(proto.get("stop_confirm") or 0) if proto.stop_at is not None else 0
        clash = overlap(int(cfg.seeds), int(cfg.episodes), int(proto.eval_episodes), confirm)
        if clash is not None:
            raise ConfigError(f"compare: {clash} (the tables must be measured on starts the "
                              "training never chose on): use fewer seeds or episodes")  # fmt: skip


def _check_memory(cfg: DictConfig, plants: list[str]) -> None:
    """Refuse sizes this machine cannot hold, before anything is trained.

    The sizes are estimated by :mod:`hppo.runs.resources`.

    Held at once: seed 0's records of every cell (every episode with its states, for the
    figures), one cell's episodes with their metrics per worker, the per-episode table of
    every seed, the noise figure's episodes one point at a time; and, in each training
    process, one training run.
    """
    from hppo.commands.compare.models import PROTOCOLS, learners, train_config

    seeds, episodes, noise = int(cfg.seeds), int(cfg.episodes), int(cfg.noise_episodes)
    workers = max(1, min(int(cfg.workers), os.cpu_count() or 1))
    scenarios = len(cfg.scenarios)
    kept = cell = noise_cell = 0.0
    cells = jobs = 0
    for plant in plants:
        for name in compared(cfg):
            ecfg = cell_config(cfg, plant, name, "none")
            p, spec = builders.build_plant(ecfg.plant), builders.build_task(ecfg.task)
            kept += scenarios * resources.samples(p, spec) * 8.0 * sum(recorded_values(p))
            cell = max(cell, resources.episode_bytes(p, spec))
            noise_cell = max(noise_cell, resources.episode_bytes(p, spec, metrics=False))
            cells += 1
        for proto_name in PROTOCOLS:
            proto = cfg.compare[plant].get(proto_name)
            if proto is None:
                continue
            where = f"compare.{plant}.{proto_name}"
            for learner in learners(cfg):
                tcfg = train_config(cfg, plant, learner, proto, 0)
                resources.require_memory(resources.training_needs(
                    builders.build_plant(tcfg.plant), builders.build_ppo_settings(tcfg),
                    n_envs=count(f"{where}.n_envs", proto.n_envs),
                    eval_episodes=count(f"{where}.eval_episodes", proto.eval_episodes, 0),
                    scenarios=max(1, len(proto.eval_scenarios)), envs_key=f"{where}.n_envs",
                    eval_key=f"{where}.eval_episodes"))  # fmt: skip
                jobs += 1
    per_seed = cells * scenarios * episodes * resources.TABLE_ROW_BYTES
    resources.require_memory([
        resources.Need(f"episodes={episodes}", episodes, kept + workers * cell,
                       f"episode of the {cells * scenarios} cells", "use fewer episodes"),
        resources.Need(f"seeds={seeds}", seeds, per_seed + jobs * resources.CONFIG_BYTES,
                       "seed", "use fewer seeds"),
        resources.Need(f"noise_episodes={noise}", noise, noise_cell, "episode",
                       "use fewer noise_episodes (0: no noise figure)"),
    ])  # fmt: skip


def run_compare(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """The Hydra task of ``hppo compare``, tracked as ``logger`` says.

    Tracking: :mod:`hppo.runs.tracking`; the models it used are artifacts there too.

    Returns the run folder, the wall time and the success rate of every
    (plant, controller, scenario) cell over its seeds (``success_rate``).
    """
    with tracking.tracked("compare", cfg, Path(run_dir)) as tracker:
        result, models = _compare(cfg, Path(run_dir))
        used = {f"models/{plant}/{folder.name}": folder
                for (plant, *_), folder in sorted(models.items(), key=str)}  # fmt: skip
        return tracker.finish(result, used)


def _compare(cfg: DictConfig, run_dir: Path) -> tuple[dict[str, Any], Models]:
    """Train, evaluate and write everything; returns the result and the models used."""
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()  # the evaluations run PPO policies in this process
    t0 = time.perf_counter()
    plants = [str(cfg.plant.name)] if cfg.get("plant") else ["cartpole", "acrobot"]
    builders.check_compare(cfg)
    _check_memory(cfg, plants)  # a size this machine cannot hold first: the larger problem
    _check_seeds(cfg, plants)
    seeds = int(cfg.seeds)
    command = command_line()
    run_dir.mkdir(parents=True, exist_ok=True)
    models = train_models(cfg, plants, seeds)
    parts = ["the tables"]
    if int(cfg.noise_episodes) > 0:
        parts.append("the sensor-noise sweep")
    if cfg.get("robustness") is not None:
        parts.append("the robustness protocol")
    print(f"evaluating ({', '.join(parts)}) ...", flush=True)
    episodes, records, ran, noise, robust = evaluate_all(cfg, plants, seeds, models)
    _warn_diverged(episodes)
    protocols = {p: as_dict(cfg.compare[p], resolve=False) for p in plants}
    tables = write_compare_outputs(
        run_dir, plants, episodes, convergence_table(models), records, models, ran,
        command=command, seeds=seeds, episodes_per_cell=int(cfg.episodes),
        experiment=str(cfg.experiment.name), protocols=protocols,
        gif_seconds=float(cfg.gif_seconds) if cfg.gif else 0.0, t0=t0, noise=noise,
        estimator=str(cfg.estimator), robustness=robust,
        controllers=compared(cfg),
    )  # fmt: skip
    wall = time.perf_counter() - t0
    for plant in plants:
        print(f"\nTable {paper.TABLE_NUMBER[plant]} ({plant}):")
        print(tables[plant].to_string(index=False))
    print(f"\nwritten to {run_dir} ({wall:.0f} s on {os.cpu_count()} cores)")
    rates = episodes.groupby(["plant", "controller", "scenario"], sort=True)["success"].mean()
    # a (plant, controller, scenario) key: pandas' stubs type a MultiIndex key as Hashable
    cells = {f"{p}/{c}/{s}": float(v) for (p, c, s), v in cast(Any, rates).items()}
    return {"run_dir": str(run_dir), "wall_time": wall, "success_rate": cells}, models


__all__ = ["convergence_table", "evaluate_all", "run_compare"]
