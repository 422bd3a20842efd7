"""``hppo train``: PPO alone, or PPO inside the hybrid with the balancer in the loop.

``hppo train plant=... task=... controller=ppo|hybrid seed=S [ppo=paper|tuned]
[total_steps=N] [resume=<run folder>]`` builds the batched vector env
(:class:`~hppo.envs.vector.BatchedVecEnv`, or
:class:`~hppo.rl.hybrid_env.HybridVecEnv` for ``controller=hybrid``), wraps it
in VecMonitor (raw returns) and VecNormalize, trains SB3 PPO and writes into
the run folder::

    model.zip  vecnormalize.pkl  model_meta.json     the trained model (load_controller)
    learning_curve.csv                               one row per finished training episode
    tensorboard/                                     train/..., eval/..., SB3's rollout/...
    checkpoints/step_<N>/                            loadable model folders; resume= reads them
    train_summary.json                               what run_train returns

``total_steps`` is the *total* step budget: a resumed run trains
``total_steps - steps already done`` more.  SB3 collects whole rollouts
(``ppo.rollout_batch`` steps), so a run ends at the first rollout boundary at
or past the budget.  Ctrl-C saves a checkpoint in
``checkpoints/`` (and the model files) and returns with ``interrupted: true``;
``resume=<this run folder>`` carries on.
"""

from __future__ import annotations

import csv
import dataclasses
import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

import hppo
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.experiments.builders import (
    ConfigError,
    build_balancer,
    build_disturbance,
    build_plant,
    build_switch,
    build_task,
)
from hppo.plants.base import Plant
from hppo.rl.callbacks import (
    CURVE_COLUMNS,
    Checkpointer,
    EpisodeLogger,
    PeriodicEval,
    checkpoint_dir,
    latest_checkpoint,
    save_model,
    stop_when_at_least,
)
from hppo.rl.hybrid_env import HybridVecEnv
from hppo.rl.policy import MODEL_FILE, NORM_FILE, check_fits, read_meta
from hppo.rl.ppo import HppoPPO, PPOSettings, build_ppo, one_torch_thread

log = logging.getLogger(__name__)

#: Convergence bars (see :func:`episodes_to_converge`).
CONVERGE_WINDOW = 20
BALANCE_RETURN_FRACTION = 0.95  # 475 of 500 for CartPole-v1's 500 steps
SWINGUP_VERTICALITY = 0.9


def convergence_bar(plant_name: str, task: str, max_steps: int) -> tuple[str, float]:
    """The learning-curve column and bar that define convergence for a plant and task."""
    if task == "balance":
        return "return", BALANCE_RETURN_FRACTION * max_steps
    return "max_verticality", SWINGUP_VERTICALITY


def episodes_to_converge(
    curve: pd.DataFrame | str | Path,
    plant_name: str,
    task: str,
    max_steps: int,
    window: int = CONVERGE_WINDOW,
) -> int | None:
    """Training episodes until the ``window``-episode rolling mean passes the task's bar.

    The rolling mean is taken over full windows only (episodes ``k - window +
    1 .. k``), in the order episodes finished; the answer is the 1-based
    episode number ``k`` of the first window that passes, or None if none does.

    - ``balance`` (either plant): rolling mean of the episode *return* (+1
      per step) ``>= 0.95 * max_steps``: 475 of 500 for Gymnasium's
      cart–pole (dt 0.02 s, 10 s), 950 of 1000 at the paper's dt 0.01 s.
    - ``swingup`` / ``swingup_balance`` (acrobot and cart–pole): rolling mean
      of the episode's *maximum verticality* ``> 0.9`` (the paper's switch
      bar: on average the last 20 episodes got above it).

    >>> df = pd.DataFrame({"return": [10.0] * 5 + [500.0] * 30})
    >>> episodes_to_converge(df, "cartpole", "balance", 500)
    24
    """
    df = pd.read_csv(curve) if isinstance(curve, (str, Path)) else curve
    column, bar = convergence_bar(plant_name, task, max_steps)
    if len(df) < window:
        return None
    roll = df[column].astype(float).rolling(window).mean().to_numpy()
    ok = roll >= bar if column == "return" else roll > bar
    hits = np.flatnonzero(ok)
    return int(hits[0]) + 1 if hits.size else None


# ------------------------------------------------------------------------------ config


def _get(cfg: DictConfig, key: str, default: Any) -> Any:
    v = OmegaConf.select(cfg, key, default=default)
    return default if v is None else v


def ppo_settings(cfg: DictConfig) -> PPOSettings:
    node = OmegaConf.select(cfg, "ppo", default=None)
    d: dict[str, Any] = {}
    if node is not None:
        c = OmegaConf.to_container(node, resolve=True)
        assert isinstance(c, dict)
        d = {str(k): v for k, v in c.items()}
    preset = d.pop("preset", None) or "paper"
    try:
        return PPOSettings.from_preset(preset, **d)
    except ValueError as e:
        raise ConfigError(str(e)) from None


def _controller(cfg: DictConfig) -> dict[str, Any]:
    c = OmegaConf.to_container(cfg.controller, resolve=True)
    assert isinstance(c, dict)
    d = {str(k): v for k, v in c.items()}
    if d.get("name") not in ("ppo", "hybrid"):
        raise ConfigError(
            f"hppo train needs controller=ppo or controller=hybrid, got {d.get('name')!r}"
        )
    return d


#: PPO's control period for the swing-up tasks when ``action_repeat`` is null [s]
SWINGUP_AGENT_PERIOD = 0.1


def default_action_repeat(plant: Plant[Any], spec: TaskSpec, given: Any) -> int:
    """``given``, or 1 for balance and a ~0.1 s PPO period for the swing-up tasks.

    At 100 Hz a Gaussian policy's exploration is white noise that pumps no
    energy into a pendulum, and 2000-step episodes leave gamma = 0.99 a 1 s
    horizon: on the acrobot (paper preset) PPO settled hanging after 576k
    steps at ``action_repeat=1`` and reached verticality 0.98 within 100
    episodes at ``action_repeat=10`` (``hppo train plant=acrobot controller=ppo
    ppo=tuned action_repeat=1|10``).
    """
    if given is not None:
        k = int(given)
        if k < 1:
            raise ConfigError(f"action_repeat must be an integer >= 1, got {given}")
        return k
    if spec.name == "balance":
        return 1
    return max(1, round(SWINGUP_AGENT_PERIOD / plant.dt))


class EnvFactory:
    """Builds the raw (un-normalised) training / evaluation env of a train config."""

    def __init__(self, cfg: DictConfig, plant: Plant[Any], spec: TaskSpec) -> None:
        self.cfg = cfg
        self.plant = plant
        self.spec = spec
        self.ctrl = _controller(cfg)
        self.hybrid = self.ctrl["name"] == "hybrid"
        self.shaping = bool(_get(cfg, "shaping", True))
        self.bonus = float(_get(cfg, "shaping_bonus", 10.0))
        self.lookahead = float(_get(cfg, "shaping_lookahead", 2.0))
        self.action_repeat = default_action_repeat(plant, spec, _get(cfg, "action_repeat", None))

    def __call__(self, n: int, *, shaping: bool | None = None) -> VecEnv:
        dist = build_disturbance(self.cfg.disturbance)
        kw: dict[str, Any] = {
            "plant": self.plant,
            "task": self.spec,
            "disturbance": dist,
            "action_repeat": self.action_repeat,
        }
        if not self.hybrid:
            return BatchedVecEnv(n, **kw)
        bal_cfg = self.ctrl.get("balancer") or {"name": "smc", "variant": "designed"}
        sw_cfg = self.ctrl.get("switch") or {"kind": "levelset"}
        return HybridVecEnv(
            n,
            balancer=build_balancer(self.plant, bal_cfg),
            rule=build_switch(self.plant, sw_cfg),
            shaping=self.shaping if shaping is None else shaping,
            bonus=self.bonus,
            lookahead=self.lookahead,
            **kw,
        )


def _resume_source(resume: str | Path) -> Path:
    """The model folder to resume from: the run's latest checkpoint or final model."""
    run = Path(resume).expanduser()
    cands = [
        p for p in (latest_checkpoint(run), run) if p is not None and (p / MODEL_FILE).is_file()
    ]
    if not cands:
        raise ConfigError(
            f"resume={str(resume)!r}: no checkpoints/step_*/model.zip nor model.zip there; "
            "give the run folder of an earlier `hppo train`"
        )
    return max(cands, key=lambda p: int(read_meta(p).get("num_timesteps", -1)))


def _copy_curve(src: Path, dst: Path, max_steps: int) -> int:
    """Copy rows with env_steps <= ``max_steps`` of a learning curve; returns their count."""
    if not src.is_file():
        return 0
    with src.open() as f:
        rows = [r for r in csv.DictReader(f) if int(r["env_steps"]) <= max_steps]
    with dst.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(CURVE_COLUMNS))
        w.writeheader()
        w.writerows(rows)
    return len(rows)


# ------------------------------------------------------------------------------- train


def run_train(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Train PPO (``controller=ppo``) or PPO within the hybrid (``controller=hybrid``).

    Reads ``plant, task, controller, disturbance, experiment.n_envs, seed,
    ppo, total_steps, checkpoint_every, eval_every, eval_episodes, resume,
    shaping`` (+ optional ``shaping_bonus, shaping_lookahead, progress``).
    Returns (and writes to ``train_summary.json``) the model path, steps,
    episodes, ``episodes_to_converge`` (:func:`episodes_to_converge`), wall
    time, steps per second, the last evaluation and ``interrupted``.
    """
    one_torch_thread()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    plant = build_plant(cfg.plant)
    spec = build_task(cfg.task)
    factory = EnvFactory(cfg, plant, spec)
    settings = ppo_settings(cfg)
    seed = int(_get(cfg, "seed", 0))
    n_envs = int(_get(cfg, "experiment.n_envs", 8))
    total = int(_get(cfg, "total_steps", 100_000))
    ck_every = int(_get(cfg, "checkpoint_every", 0))
    eval_every = int(_get(cfg, "eval_every", 0))
    eval_episodes = int(_get(cfg, "eval_episodes", 0))
    resume = OmegaConf.select(cfg, "resume", default=None)
    progress = bool(_get(cfg, "progress", True))
    agent_dt = plant.dt * factory.action_repeat  # PPO acts every action_repeat periods
    gamma = settings.gamma_for(agent_dt)
    max_steps = spec.max_steps(plant.dt)

    obs_dim = len(plant.observe(plant.hanging)[0])
    raw = factory(n_envs)
    meta = {
        "hppo_version": hppo.__version__,
        "plant": plant.name,
        "preset": plant.preset,
        "plant_describe": plant.describe(),
        "task": spec.name,
        "task_spec": dataclasses.asdict(spec),
        "action": spec.action,
        "action_space": repr(raw.action_space),
        "obs_dim": obs_dim,
        "controller": factory.ctrl["name"],
        "shaping": factory.shaping if factory.hybrid else None,
        "action_repeat": factory.action_repeat,
        "ppo": settings.as_dict(),
        "gamma": gamma,
        "seed": seed,
        "config": OmegaConf.to_container(cfg, resolve=True),
    }
    curve = run_dir / "learning_curve.csv"
    tb = run_dir / "tensorboard"
    start_episode = 0
    monitored = VecMonitor(raw)
    if resume:
        src = _resume_source(str(resume))
        check_fits(read_meta(src), plant, spec, str(src))
        if (src / NORM_FILE).is_file():
            venv: VecEnv = VecNormalize.load(str(src / NORM_FILE), monitored)
        else:
            venv = monitored
        model: PPO = HppoPPO.load(
            src / MODEL_FILE, env=venv, device=settings.device, tensorboard_log=str(tb)
        )
        run_src = src.parent.parent if src.parent.name == "checkpoints" else src
        start_episode = _copy_curve(run_src / "learning_curve.csv", curve, model.num_timesteps)
        meta["resumed_from"] = str(src)
        log.info("resuming from %s at %d steps", src, model.num_timesteps)
    else:
        if settings.norm_obs or settings.norm_reward:
            venv = VecNormalize(monitored, norm_obs=settings.norm_obs,
                                norm_reward=settings.norm_reward, clip_obs=settings.clip_obs,
                                gamma=gamma)  # fmt: skip
        else:
            venv = monitored
        model = build_ppo(venv, settings, seed=seed, tensorboard_log=tb, dt=agent_dt)
    steps0 = model.num_timesteps
    remaining = max(0, total - steps0)

    ep_logger = EpisodeLogger(curve, total, progress=progress, start_episode=start_episode)
    checkpointer = Checkpointer(run_dir / "checkpoints", ck_every, meta)
    callbacks: list[Any] = [ep_logger, checkpointer]
    evaluator = None
    max_seconds = _get(cfg, "max_seconds", None)
    if eval_episodes > 0 or max_seconds is not None:
        metric, bar = _get(cfg, "stop_metric", None), _get(cfg, "stop_at", None)
        if (metric is None) != (bar is None):
            raise ConfigError("stop_metric and stop_at go together, e.g. "
                              "stop_metric=eval/success_rate stop_at=0.95")  # fmt: skip
        try:
            stop_when = None if metric is None else stop_when_at_least(str(metric), float(bar))
        except ValueError as e:
            raise ConfigError(str(e)) from None
        eval_seed = _get(cfg, "eval_seed", None)
        evaluator = PeriodicEval(lambda n: factory(n, shaping=False), eval_every, eval_episodes,
                                 max_steps, seed=seed + 10_000 if eval_seed is None else eval_seed,
                                 best_folder=run_dir / "best", meta=meta, stop_when=stop_when,
                                 max_seconds=max_seconds)  # fmt: skip
        callbacks.append(evaluator)
    interrupted = False
    t0 = time.perf_counter()
    try:
        if remaining > 0:
            model.learn(remaining, callback=CallbackList(callbacks), tb_log_name="ppo",
                        reset_num_timesteps=False)  # fmt: skip
    except KeyboardInterrupt:
        interrupted = True
        ck = checkpointer.save()
        log.warning("interrupted at %d steps; checkpoint %s; resume=%s to continue",
                    model.num_timesteps, ck, run_dir)  # fmt: skip
    finally:
        ep_logger._on_training_end()  # closes the CSV and the bar, also after Ctrl-C
    wall = time.perf_counter() - t0
    save_model(run_dir, model, meta)
    last_eval: dict[str, float] = {}
    stopped = None if evaluator is None else evaluator.stopped
    if stopped is not None and stopped["reason"] == "stop_when":
        last_eval = {k: v for k, v in stopped.items() if k.startswith("eval/")}
    elif evaluator is not None and eval_episodes > 0 and not interrupted and remaining > 0:
        last_eval = evaluator.evaluate()
    n_episodes = 0
    conv = None
    if curve.is_file():
        df = pd.read_csv(curve)
        n_episodes = len(df)
        conv = episodes_to_converge(df, plant.name, spec.name, max_steps)
    column, bar = convergence_bar(plant.name, spec.name, max_steps)
    steps_done = model.num_timesteps - steps0
    result: dict[str, Any] = {
        "run_dir": str(run_dir),
        "model": str(run_dir / MODEL_FILE),
        "num_timesteps": int(model.num_timesteps),
        "episodes": n_episodes,
        "episodes_to_converge": conv,
        "converge_metric": {"column": column, "bar": bar, "window": CONVERGE_WINDOW},
        "wall_time": wall,
        "steps_per_second": steps_done / wall if wall > 0 and steps_done else math.nan,
        "last_eval": last_eval,
        "stopped_early": stopped,
        "evaluations": [] if evaluator is None else evaluator.history,
        "interrupted": interrupted,
        "checkpoint": str(checkpoint_dir(run_dir / "checkpoints", model.num_timesteps))
        if interrupted
        else None,
    }
    (run_dir / "train_summary.json").write_text(json.dumps(result, indent=2, default=str))
    if interrupted:
        print(f"hppo train: interrupted at {model.num_timesteps} steps; checkpoint saved. "
              f"Continue with resume={run_dir}")  # fmt: skip
    else:
        evals = ", ".join(f"{k} {v:.4g}" for k, v in last_eval.items())
        print(
            f"trained {steps_done} steps ({model.num_timesteps} in all) in {wall:.1f} s, "
            f"{n_episodes} episodes; episodes to converge ({column} bar {bar:g}, "
            f"{CONVERGE_WINDOW}-episode window): {conv}"
        )
        if evals:
            print(f"final evaluation: {evals}")
        print(f"model: {run_dir / MODEL_FILE}\nwritten to {run_dir}")
    return result
