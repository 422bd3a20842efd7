"""Models ``hppo compare`` trains, cached by a hash of their training config.

:func:`train_config` composes the ``hppo train`` config of one (plant,
learner, protocol, seed) from the compare config; :func:`train_models`
trains what the cache lacks (in worker processes) and returns every model
folder.  A folder enters the cache only once training completed.  A cached
folder without hppo's own model format (``policy.pt``; one written by an
earlier hppo holds a pickled ``model.zip``, which ``hppo compare`` does not
load) is trained again.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import io
import json
import multiprocessing
import os
import shutil
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

#: (plant, learner, protocol, seed) -> model folder
Models = dict[tuple[str, str, str, int], Path]
LEARNERS = ("ppo", "hybrid")
PROTOCOLS = ("main", "convergence")


def compose(config_name: str, overrides: list[str]) -> DictConfig:
    """A command's config composed with ``overrides`` (inside a Hydra app or not)."""
    from hydra import compose as hydra_compose
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():  # inside `hppo compare` (a Hydra app)
        return hydra_compose(config_name, overrides=overrides)
    with initialize_config_module("hppo.conf", version_base="1.3"):
        return hydra_compose(config_name, overrides=overrides)


def hybrid_overrides(cfg: DictConfig) -> list[str]:
    """``controller.balancer.* / controller.switch.*`` overrides from ``compare.hybrid``."""
    ov = []
    for k in ("balancer", "switch"):
        section = OmegaConf.to_container(cfg.hybrid[k])
        assert isinstance(section, dict)
        ov += [
            f"controller.{k}.{kk!s}={json.dumps(v)}" for kk, v in section.items() if v is not None
        ]
    return ov


def train_config(cfg: DictConfig, plant: str, learner: str, proto: Any, seed: int) -> DictConfig:
    """The ``hppo train`` config of one (plant, learner, protocol, seed)."""
    ppo_budget = learner == "ppo" and proto.ppo_total_steps is not None
    steps = proto.ppo_total_steps if ppo_budget else proto.total_steps
    stops = proto.stop_at is not None and bool(proto.eval_every)
    stop = ["stop_metric=eval/success_rate", f"stop_at={proto.stop_at}"] if stops else [
        "stop_metric=null", "stop_at=null"]  # fmt: skip
    ov = [
        f"plant={plant}",
        f"plant.preset={proto.preset}",
        f"task={proto.task}",
        f"task.action={proto.action}",
        f"controller={learner}",
        f"ppo={proto.ppo}",
        f"seed={seed}",
        f"total_steps={steps}",
        f"action_repeat={proto.action_repeat}",
        f"experiment.n_envs={proto.n_envs}",
        f"estimator={proto.estimator or cfg.estimator}",
        "checkpoint_every=0",
        f"eval_every={proto.eval_every}",
        f"eval_episodes={proto.eval_episodes if proto.eval_every else 0}",
        f"eval_scenarios={json.dumps(list(proto.eval_scenarios))}",
        f"disturbance={proto.disturbance}",
        "progress=false",
        *stop,
    ]
    if learner == "hybrid":
        ov += hybrid_overrides(cfg)
    return compose("train", ov)


def cache_key(tcfg: DictConfig) -> str:
    """16 hex digits of the SHA-256 of the resolved training config."""
    blob = json.dumps(OmegaConf.to_container(tcfg, resolve=True), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _train_job(args: tuple[str, str]) -> str:
    """Worker: train from a YAML config into a folder (runs in a subprocess)."""
    yaml_text, folder = args
    from hppo.experiments.train import run_train
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    cfg = OmegaConf.create(yaml_text)
    assert isinstance(cfg, DictConfig)
    out = Path(folder)
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    with contextlib.redirect_stdout(io.StringIO()):  # the compare bar reports progress
        run_train(cfg, tmp)
    tmp.rename(out)  # only complete models enter the cache
    return str(out)


def _cost(yaml_text: str) -> int:
    """A job's budget in control periods (its steps times its action repeat): the longest first."""
    cfg = OmegaConf.create(yaml_text)
    assert isinstance(cfg, DictConfig)
    return int(cfg.total_steps) * int(cfg.get("action_repeat") or 1)


def _run_jobs(todo: list[tuple[str, str]], workers: int) -> None:
    """Train ``todo`` (YAML config, folder) with a progress bar, ``workers`` at a time.

    The largest budgets start first, so the short jobs fill the other workers
    instead of one long job running alone at the end.
    """
    todo = sorted(todo, key=lambda job: -_cost(job[0]))
    from tqdm.auto import tqdm

    print(f"training {len(todo)} models ({workers} at a time) ...", flush=True)
    with tqdm(total=len(todo), desc="train", unit="model") as bar, contextlib.ExitStack() as st:
        if workers == 1:
            results: Any = map(_train_job, todo)
        else:
            ctx = multiprocessing.get_context("spawn")
            results = st.enter_context(cf.ProcessPoolExecutor(workers, mp_context=ctx)).map(
                _train_job, todo
            )
        for done in results:
            bar.set_postfix_str(Path(done).name.split("-")[0], refresh=False)
            bar.update()


def train_models(cfg: DictConfig, plants: list[str], seeds: int) -> Models:
    """Train (or reuse) every model; returns {(plant, learner, protocol, seed): folder}."""
    from hppo.rl.model_io import MODEL_FILE

    cache = Path(str(cfg.model_cache))
    todo: list[tuple[str, str]] = []
    found: Models = {}
    for plant in plants:
        for proto_name in PROTOCOLS:
            proto = cfg.compare[plant].get(proto_name)
            if proto is None:
                continue
            for learner in LEARNERS:
                for seed in range(seeds):
                    tcfg = train_config(cfg, plant, learner, proto, seed)
                    folder = cache / plant / f"{learner}-{proto_name}-s{seed}-{cache_key(tcfg)}"
                    found[(plant, learner, proto_name, seed)] = folder
                    if cfg.retrain or not (folder / MODEL_FILE).is_file():
                        if folder.exists():
                            shutil.rmtree(folder)
                        folder.parent.mkdir(parents=True, exist_ok=True)
                        todo.append((OmegaConf.to_yaml(tcfg), str(folder)))
    if todo:
        _run_jobs(todo, max(1, min(int(cfg.workers), len(todo), os.cpu_count() or 1)))
    else:
        print("all models found in the cache (retrain=true to train again)", flush=True)
    return found


def evaluated_model(models: Models, plant: str, name: str, seed: int) -> Path | None:
    """The model a learner is evaluated with: its run's best evaluated policy if kept."""
    from hppo.rl.model_io import MODEL_FILE

    model = models.get((plant, name, "main", seed))
    if model is not None and (model / "best" / MODEL_FILE).is_file():
        return model / "best"
    return model
