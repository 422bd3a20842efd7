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
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hppo.config import paper
from hppo.config.compose import compose
from hppo.config.plain import as_dict
from hppo.runs.signals import STOP_SIGNALS, handling
from hppo.runs.tracking import NOT_RUN_KEYS

#: (plant, learner, protocol, seed) -> model folder
Models = dict[tuple[str, str, str, int], Path]
LEARNERS = ("ppo", "hybrid")
PROTOCOLS = ("main", "convergence")


def hybrid_overrides(cfg: DictConfig) -> list[str]:
    """``controller.balancer.* / controller.switch.*`` overrides from ``compare.hybrid``."""
    ov = []
    for k in ("balancer", "switch"):
        section = as_dict(cfg.hybrid[k], resolve=False)
        ov += [f"controller.{k}.{kk}={json.dumps(v)}" for kk, v in section.items() if v is not None]
    return ov


def train_config(cfg: DictConfig, plant: str, learner: str, proto: Any, seed: int) -> DictConfig:
    """The ``hppo train`` config of one (plant, learner, protocol, seed)."""
    ppo_budget = learner == "ppo" and proto.ppo_total_steps is not None
    ppo = (proto.get("ppo_alone") or proto.ppo) if learner == "ppo" else proto.ppo
    steps = proto.ppo_total_steps if ppo_budget else proto.total_steps
    stops = proto.stop_at is not None and bool(proto.eval_every)
    stop = [f"stop_metric={proto.stop_metric}", f"stop_at={proto.stop_at}"] if stops else [
        "stop_metric=null", "stop_at=null"]  # fmt: skip
    plateau = proto.get("plateau_evals")
    if plateau is not None and proto.eval_every:
        stop.append(f"plateau_evals={plateau}")
        stop += [f"{k}={proto[k]}" for k in ("plateau_metric", "plateau_delta")
                 if proto.get(k) is not None]  # fmt: skip
    ov = [
        f"plant={plant}",
        f"plant.preset={proto.preset}",
        f"task={proto.task}",
        f"task.action={proto.action}",
        f"controller={learner}",
        f"ppo={ppo}",
        f"seed={seed}",
        f"total_steps={steps}",
        f"action_repeat={proto.action_repeat}",
        f"experiment.n_envs={proto.n_envs}",
        f"estimator={proto.estimator or cfg.estimator}",
        "checkpoint_every=0",
        f"eval_every={proto.eval_every}",
        f"eval_early={json.dumps([int(k) for k in proto.get('eval_early') or ()])}",
        f"eval_episodes={proto.eval_episodes if proto.eval_every else 0}",
        f"stop_confirm={proto.get('stop_confirm', 0) if stops else 0}",
        f"eval_scenarios={json.dumps(list(proto.eval_scenarios))}",
        f"disturbance={proto.disturbance}",
        "progress=false",
        *stop,
    ]
    if learner == "hybrid":
        ov += hybrid_overrides(cfg)
    return compose("train", ov)


def cache_key(tcfg: DictConfig) -> str:
    """16 hex digits of the SHA-256 of the resolved training config.

    Its ``logger`` aside (:data:`~hppo.runs.tracking.NOT_RUN_KEYS`); a composed config has
    no ``hydra``.
    """
    plain = as_dict(tcfg)
    blob = json.dumps({k: v for k, v in plain.items() if k not in NOT_RUN_KEYS}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


#: set in a training worker once compare is interrupted: the jobs not yet started are skipped
_STOP: Any = None


def _init_worker(stop: Any) -> None:
    """A training worker: Ctrl-C and SIGTERM reach it from the main process, as SIGTERM.

    Its own SIGINT is ignored (a terminal's Ctrl-C reaches the whole process
    group; the main process decides), and SIGTERM between jobs only stops it
    taking the next one; inside a job ``run_train`` handles it (checkpoint).
    """
    global _STOP
    _STOP = stop
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, lambda signum, frame: stop.set())


def _train_job(args: tuple[str, str]) -> tuple[str, str]:
    """Worker: train from a YAML config into a folder; returns (outcome, folder).

    Outcomes: ``done`` (the folder enters the cache), ``interrupted`` (a
    checkpoint in ``<folder>.partial``, which the next compare resumes) or
    ``skipped`` (compare was interrupted before the job started).
    """
    yaml_text, folder = args
    out = Path(folder)
    if _STOP is not None and _STOP.is_set():
        return "skipped", str(out)
    from hppo.commands.train import run_train
    from hppo.rl.model_format import MODEL_FILE
    from hppo.rl.ppo import one_torch_thread

    one_torch_thread()
    cfg = OmegaConf.create(yaml_text)
    assert isinstance(cfg, DictConfig)
    tmp = out.with_name(out.name + ".partial")
    # an interrupted compare: continue it (from hppo's own format; an earlier version's
    # pickled checkpoints are not loaded, the model is trained again)
    if any((tmp / "checkpoints").glob(f"step_*/{MODEL_FILE}")):
        cfg.resume = str(tmp)
    elif tmp.exists():
        shutil.rmtree(tmp)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # the compare bar reports progress
            result = run_train(cfg, tmp)
    except KeyboardInterrupt:  # before training started: nothing worth keeping
        shutil.rmtree(tmp, ignore_errors=True)
        return "interrupted", str(out)
    if result.get("interrupted"):
        return "interrupted", str(out)
    tmp.rename(out)  # only complete models enter the cache
    return "done", str(out)


def _cost(yaml_text: str) -> int:
    """A job's budget in control periods (its steps times its action repeat): the longest first."""
    cfg = OmegaConf.create(yaml_text)
    assert isinstance(cfg, DictConfig)
    return int(cfg.total_steps) * int(cfg.get("action_repeat") or 1)


@contextlib.contextmanager
def _forwarding(pool: cf.ProcessPoolExecutor, stop: Any) -> Iterator[dict[str, str]]:
    """While the pool trains: Ctrl-C or SIGTERM to compare reaches the workers as SIGTERM.

    Yields a dict that gets ``signal`` (its name) once one arrived.
    """
    got: dict[str, str] = {}

    def forward(signum: int, frame: Any) -> None:
        got.setdefault("signal", signal.Signals(signum).name)
        stop.set()
        for proc in list(getattr(pool, "_processes", {}).values()):
            with contextlib.suppress(OSError):
                os.kill(proc.pid, signal.SIGTERM)

    with handling(dict.fromkeys(STOP_SIGNALS, forward)):
        yield got


def _run_jobs(todo: list[tuple[str, str]], workers: int) -> str | None:
    """Train ``todo`` (YAML config, folder) with a progress bar, ``workers`` at a time.

    The largest budgets start first, so the short jobs fill the other workers
    instead of one long job running alone at the end.  Returns the signal that
    interrupted training (``SIGINT`` / ``SIGTERM``), or None: then each running
    job has saved a checkpoint in its ``.partial`` folder, which the next
    ``hppo compare`` with the same config resumes.
    """
    todo = sorted(todo, key=lambda job: -_cost(job[0]))
    from tqdm.auto import tqdm

    print(f"training {len(todo)} models ({workers} at a time) ...", flush=True)
    interrupted: str | None = None
    with tqdm(total=len(todo), desc="train", unit="model") as bar, contextlib.ExitStack() as st:
        if workers == 1:  # in this process: run_train handles the signals itself
            results: Any = (_train_job(job) for job in todo)
            got: dict[str, str] = {}
        else:
            ctx = multiprocessing.get_context("spawn")
            stop = ctx.Event()
            pool = st.enter_context(cf.ProcessPoolExecutor(
                workers, mp_context=ctx, initializer=_init_worker, initargs=(stop,)))  # fmt: skip
            results = pool.map(_train_job, todo)
            got = st.enter_context(_forwarding(pool, stop))
        for outcome, done in results:
            if outcome != "done":
                interrupted = interrupted or got.get("signal") or "SIGINT"
                if workers == 1:
                    break
                continue
            bar.set_postfix_str(Path(done).name.split("-")[0], refresh=False)
            bar.update()
    return got.get("signal") or interrupted


def compared(cfg: DictConfig) -> list[str]:
    """The controllers of compare's tables: its ``controllers``, or the paper's."""
    names = cfg.get("controllers")
    return list(paper.CONTROLLERS) if names is None else [str(n) for n in names]


def learners(cfg: DictConfig) -> list[str]:
    """The learners compare trains: those of :data:`LEARNERS` among its ``controllers``."""
    return [name for name in LEARNERS if name in compared(cfg)]


def train_models(cfg: DictConfig, plants: list[str], seeds: int) -> Models:
    """Train (or reuse) every model; returns {(plant, learner, protocol, seed): folder}."""
    from hppo.rl.model_format import MODEL_FILE

    cache = Path(str(cfg.model_cache))
    todo: list[tuple[str, str]] = []
    found: Models = {}
    for plant in plants:
        for proto_name in PROTOCOLS:
            proto = cfg.compare[plant].get(proto_name)
            if proto is None:
                continue
            for learner in learners(cfg):
                for seed in range(seeds):
                    tcfg = train_config(cfg, plant, learner, proto, seed)
                    folder = cache / plant / f"{learner}-{proto_name}-s{seed}-{cache_key(tcfg)}"
                    found[(plant, learner, proto_name, seed)] = folder
                    if cfg.retrain or not (folder / MODEL_FILE).is_file():
                        for old in (folder, folder.with_name(folder.name + ".partial")):
                            if old.exists() and (cfg.retrain or old == folder):
                                shutil.rmtree(old)
                        folder.parent.mkdir(parents=True, exist_ok=True)
                        todo.append((OmegaConf.to_yaml(tcfg), str(folder)))
    if todo:
        by = _run_jobs(todo, max(1, min(int(cfg.workers), len(todo), os.cpu_count() or 1)))
        if by is not None:
            from hppo.runs.signals import Terminated

            partial = sorted(cache.glob("*/*.partial/checkpoints"))
            print(f"hppo compare: interrupted ({by}) while training; {len(partial)} models keep "
                  f"a checkpoint in {cache}/<plant>/*.partial: the same command continues "
                  "them", flush=True)  # fmt: skip
            raise Terminated(int(signal.Signals[by]))
    else:
        print("all models found in the cache (retrain=true to train again)", flush=True)
    return found


def evaluated_model(models: Models, plant: str, name: str, seed: int) -> Path | None:
    """The model a learner is evaluated with: its run's best evaluated policy if kept."""
    from hppo.rl.model_format import MODEL_FILE

    model = models.get((plant, name, "main", seed))
    if model is not None and (model / "best" / MODEL_FILE).is_file():
        return model / "best"
    return model
