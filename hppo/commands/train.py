"""``hppo train``: PPO alone, or PPO inside the hybrid with the balancer in the loop.

``hppo train plant=... task=... controller=ppo|hybrid seed=S [ppo=paper|tuned]
[total_steps=N] [resume=<run folder>]`` builds the batched vector env
(:class:`~hppo.envs.vector.BatchedVecEnv`, or
:class:`~hppo.rl.hybrid_env.HybridVecEnv` for ``controller=hybrid``), wraps it
in VecMonitor (raw returns) and VecNormalize, trains SB3 PPO and writes into
the run folder::

    policy.pt  normalization.npz  model_meta.json    the trained model (hppo.rl.model_io)
    learning_curve.csv                               one row per finished training episode
    tensorboard/                                     train/..., eval/..., SB3's rollout/...
    checkpoints/step_<N>/                            loadable model folders; resume= reads them
    train_summary.json                               what run_train returns

``total_steps`` is the *total* step budget: a resumed run trains
``total_steps - steps already done`` more.  SB3 collects whole rollouts
(``ppo.rollout_batch`` steps), so a run ends at the first rollout boundary at
or past the budget.  Checkpoints are taken at rollout boundaries only
(``checkpoint_every`` rounded up to whole rollouts), each with its training state
(:mod:`hppo.rl.training_state`), so ``resume=`` (from the newest such checkpoint,
:func:`hppo.config.resume.resume_source`) continues exactly: the resumed run ends with
the steps, updates and weights of an uninterrupted one.  Ctrl-C, SIGTERM (what SLURM and
``timeout`` send) or a submitit job's preemption signal stops PPO at the next step
(:class:`hppo.runs.signals.Signals`), takes the run back to the start of the rollout being
collected and saves that boundary's checkpoint in ``checkpoints/`` (and the model files),
and returns with ``interrupted: true`` and
``interrupted_by`` (``SIGINT`` / ``SIGTERM`` / ``SIGUSR2``); ``hppo train``
then exits with 128 + the signal's number (130, 143), and
``resume=<this run folder>`` carries on with the run's own config
(:mod:`hppo.config.resume`) to the same total as an uninterrupted run.
A folder that already holds a training run is refused (resume it instead).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

import hppo
from hppo.commands.train_envs import EnvFactory, setting
from hppo.commands.train_report import learning_curve_figure, print_outcome, summary
from hppo.config.base import ConfigError
from hppo.config.builders import (
    build_plant,
    build_ppo_settings,
    build_task,
    check_scenarios,
    estimator_name,
)
from hppo.config.commands import preset_training
from hppo.config.plain import as_dict
from hppo.config.resume import resume_source
from hppo.evaluation.seeds import confirm_seed, train_eval_seed
from hppo.plants.base import Plant
from hppo.rl.checkpoints import Checkpointer, SaveBestModel
from hppo.rl.learning_curve import EpisodeLogger, copy_curve
from hppo.rl.model_format import ModelFileError, read_meta
from hppo.rl.model_io import load_for_training, save_model
from hppo.rl.normalize import FastVecNormalize
from hppo.rl.policy import check_fits
from hppo.rl.ppo import PPOSettings, build_ppo, one_torch_thread
from hppo.rl.stop_rules import (
    AnyStop,
    StopAfterSeconds,
    StopOnEvalMetric,
    StopOnPlateau,
    StopOnPrune,
)
from hppo.rl.stopping import STOP_METRIC, check_stop_settings
from hppo.rl.train_callbacks import TrainCallbacks
from hppo.rl.train_evaluation import EvalCallback
from hppo.rl.training_state import TRAINING_STATE_FILE, read_state
from hppo.runs import tracking
from hppo.runs.folders import refuse_overwrite, write_json
from hppo.runs.resources import BUDGET_KEYS, check_training
from hppo.runs.signals import Signals, signal_name
from hppo.runs.tracker import Tracker
from hppo.validation import count

log = logging.getLogger(__name__)

#: a hyperparameter search's pruning: ``prune(env_steps, evaluation)`` -> stop training
Prune = Callable[[int, dict[str, float]], bool]


def _train_meta(cfg: DictConfig, factory: EnvFactory, settings: PPOSettings,
                raw: VecEnv) -> dict[str, Any]:  # fmt: skip
    """What a saved model records about its training (``model_meta.json``)."""
    plant, spec = factory.plant, factory.spec
    agent_dt = plant.dt * factory.action_repeat
    return {
        "hppo_version": hppo.__version__, "plant": plant.name, "preset": plant.preset,
        "plant_describe": plant.describe(), "task": spec.name,
        # the effort weight as it ran: the one set, else the plant's default
        "task_spec": dataclasses.asdict(dataclasses.replace(
            spec, acrobot_effort_weight=spec.effort_weight(plant.name))),
        "action": spec.action,
        "action_space": repr(raw.action_space), "obs_dim": len(plant.observe(plant.hanging)[0]),
        "controller": factory.ctrl["name"],
        "shaping": factory.shaping if factory.hybrid else None,
        "action_repeat": factory.action_repeat, "ppo": settings.as_dict(),
        "gamma": settings.gamma_for(agent_dt), "seed": int(setting(cfg, "seed")),
        "config": as_dict(cfg), "choices": _choices(cfg),
        **factory.describe(),
    }  # fmt: skip


def _choices(cfg: DictConfig) -> dict[str, str]:
    """The run's config-group choices (plant=..., ppo=...); a resumed run's are its source's."""
    if setting(cfg, "resume"):
        from hppo.config.resume import saved_run

        return saved_run(str(setting(cfg, "resume")))[1]
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized() or HydraConfig.get().job.name != "train":
        return {}  # run from Python, or inside another command (tune, compare): not train's
    choices = as_dict(HydraConfig.get().runtime.choices, resolve=False)
    return {k: str(v) for k, v in choices.items() if not k.startswith("hydra/")}


def _build_model(
    cfg: DictConfig, run_dir: Path, factory: EnvFactory, settings: PPOSettings,
    raw: VecEnv, meta: dict[str, Any],
) -> tuple[PPO, int]:  # fmt: skip
    """A new PPO on ``raw`` (VecMonitor, VecNormalize), or the one ``resume=`` names.

    Resuming copies the old learning curve's rows up to the model's steps into
    this run and records ``resumed_from`` in ``meta``; returns the model and
    the number of episodes already in the curve.
    """
    tb = str(run_dir / "tensorboard")
    monitored = VecMonitor(raw)
    resume = setting(cfg, "resume")
    if not resume:
        venv: VecEnv = monitored
        if settings.norm_obs or settings.norm_reward:
            venv = FastVecNormalize(monitored, norm_obs=settings.norm_obs,
                                norm_reward=settings.norm_reward, clip_obs=settings.clip_obs,
                                gamma=meta["gamma"])  # fmt: skip
        agent_dt = factory.plant.dt * factory.action_repeat
        return build_ppo(venv, settings, seed=meta["seed"], tensorboard_log=tb, dt=agent_dt), 0
    src = resume_source(str(resume))
    meta_src = read_meta(src)
    done, budget = int(meta_src.get("num_timesteps", -1)), int(setting(cfg, "total_steps"))
    if budget < done:  # before anything is written into the run's folder
        raise ConfigError(f"resume={resume} has trained {done} steps already, more than "
                          f"total_steps={budget} (the budget in all, not more steps): give a "
                          "larger total_steps")  # fmt: skip
    if meta_src:  # without one, the loader below says what the folder is
        check_fits(meta_src, factory.plant, factory.spec, str(src), estimator=estimator_name(cfg),
                   allow_mismatch=bool(cfg.controller.get("allow_mismatch")),
                   controller=str(cfg.controller.name))  # fmt: skip
    try:
        model = load_for_training(src, monitored, device=settings.device, tensorboard_log=tb,
                                  trust_model=bool(setting(cfg, "trust_model")))  # fmt: skip
    except ModelFileError as e:
        raise ConfigError(f"resume={str(resume)!r}: {e}") from None
    run_src = src.parent.parent if src.parent.name == "checkpoints" else src
    curve = "learning_curve.csv"
    start_episode = copy_curve(run_src / curve, run_dir / curve, model.num_timesteps)
    meta["resumed_from"] = str(src)
    log.info("resuming from %s at %d steps", src, model.num_timesteps)
    return model, start_episode


def _callbacks(cfg: DictConfig, run_dir: Path, factory: EnvFactory, meta: dict[str, Any],
               start_episode: int, prune: Prune | None = None) -> TrainCallbacks:  # fmt: skip
    """Learning curve, checkpoints, the time limit and evaluation (best model, stop rules).

    ``prune``: told each evaluation, it may stop training (:class:`StopOnPrune`).
    """
    metric, bar = setting(cfg, "stop_metric"), setting(cfg, "stop_at")
    patience = setting(cfg, "plateau_evals")
    episodes = int(setting(cfg, "eval_episodes"))
    # chosen on one set of starts, confirmed on another, compare's tables on a third
    seed = train_eval_seed(meta["seed"], setting(cfg, "eval_seed"))
    try:
        early = [count("eval_early", k) for k in setting(cfg, "eval_early") or ()]
        confirm_n = count("stop_confirm", setting(cfg, "stop_confirm"), 0)
        confirm = (factory.evaluation(confirm_n, confirm_seed(seed))
                   if confirm_n and episodes else None)  # fmt: skip
        rules: list[Any] = [] if metric is None else [StopOnEvalMetric(str(metric), float(bar),
                                                                       confirm)]  # fmt: skip
        if patience is not None:
            watched = setting(cfg, "plateau_metric") or metric or STOP_METRIC
            rules.append(StopOnPlateau(str(watched), patience,
                                       float(setting(cfg, "plateau_delta"))))  # fmt: skip
        if prune is not None:  # after the stop rules: a run that holds stops as a success
            rules.append(StopOnPrune(prune))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    stop_rule = None if not rules else rules[0] if len(rules) == 1 else AnyStop(rules)
    cbs = TrainCallbacks(
        EpisodeLogger(run_dir / "learning_curve.csv", int(setting(cfg, "total_steps")),
                      progress=bool(setting(cfg, "progress")), start_episode=start_episode),
        Checkpointer(run_dir / "checkpoints", int(setting(cfg, "checkpoint_every")), meta),
    )  # fmt: skip
    _keep_states(cbs.checkpoints, rules, meta.get("resumed_from"))
    if setting(cfg, "max_seconds") is not None:
        cbs.time_limit = StopAfterSeconds(float(setting(cfg, "max_seconds")))
    if episodes > 0:
        cbs.evaluation = EvalCallback(factory.evaluation(episodes, seed),
                                      int(setting(cfg, "eval_every")),
                                      callback_on_new_best=SaveBestModel(run_dir / "best", meta),
                                      callback_after_eval=stop_rule, early=early)  # fmt: skip
    return cbs


def _keep_states(checkpoints: Checkpointer, rules: list[Any], resumed_from: str | None) -> None:
    """The plateau rule's counters saved with every training state, and taken back on resume.

    So a resumed run stops at the evaluation the uninterrupted run stops at.
    """
    plateau = next((r for r in rules if isinstance(r, StopOnPlateau)), None)
    if plateau is None:
        return
    checkpoints.callback_states["plateau"] = plateau.state
    state_file = None if resumed_from is None else Path(resumed_from) / TRAINING_STATE_FILE
    if state_file is not None and state_file.is_file():  # read by the loader already
        saved = read_state(state_file).callbacks.get("plateau")
        if saved:
            plateau.load_state(saved)


class _Hooks(CallbackList):
    """The training callbacks, and the tracker's output format once training starts.

    The format joins the model's SB3 logger then (``learn`` makes a new logger before that,
    and a callback on every step only to do it once would sit on PPO's hot path).
    """

    def __init__(self, callbacks: list[BaseCallback], tracker: Tracker) -> None:
        super().__init__(callbacks)
        self.tracker = tracker

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.tracker.attach(self.model.logger)


def _learn(model: PPO, cbs: TrainCallbacks, steps: int, run_dir: Path, signals: Signals,
           tracker: Tracker) -> tuple[float, KeyboardInterrupt | None]:  # fmt: skip
    """Train ``steps`` more steps; Ctrl-C or SIGTERM saves a checkpoint.

    Returns the wall time and the interruption (KeyboardInterrupt / Terminated), or None.
    """
    interrupted: KeyboardInterrupt | None = None
    t0 = time.perf_counter()
    try:
        if steps > 0 and signals.pending is None:
            hooks = _Hooks([*cbs.all(), signals.callback()], tracker)
            model.learn(steps, callback=hooks, tb_log_name="ppo",
                        reset_num_timesteps=False)  # fmt: skip
    except KeyboardInterrupt as e:
        interrupted = e
    finally:
        cbs.episodes._on_training_end()  # closes the CSV and the bar, also after Ctrl-C
    interrupted = signals.pending or interrupted
    if interrupted is not None:
        if not hasattr(cbs.checkpoints, "model"):  # before learning started
            cbs.checkpoints.init_callback(model)
        ck = cbs.checkpoints.save_interrupted()
        if ck is None:
            log.warning("interrupted (%s) inside PPO's update, at %d steps: no checkpoint of "
                        "it; resume=%s continues from the last one", signal_name(interrupted),
                        model.num_timesteps, run_dir)  # fmt: skip
        else:
            log.warning("interrupted (%s) at %d steps; checkpoint %s; resume=%s to continue",
                        signal_name(interrupted), model.num_timesteps, ck, run_dir)  # fmt: skip
    return time.perf_counter() - t0, interrupted


def run_train(cfg: DictConfig, run_dir: Path, prune: Prune | None = None) -> dict[str, Any]:
    """Train PPO (``controller=ppo``) or PPO within the hybrid (``controller=hybrid``).

    Reads ``plant, task, controller, disturbance, experiment.n_envs, seed,
    ppo, total_steps, checkpoint_every, eval_every, eval_episodes, resume,
    shaping, shaping_bonus, shaping_lookahead, progress, stop_metric, stop_at,
    eval_seed, max_seconds, action_repeat`` (a key the config lacks takes the
    schema's default, :class:`~hppo.config.commands.TrainConfig`).
    Returns (and writes to ``train_summary.json``) the model path, steps,
    episodes, ``episodes_to_converge`` (:func:`episodes_to_converge`), wall
    time, steps per second, the last evaluation, the evaluations, why training
    stopped early (``stopped_early``) and ``interrupted``.  ``prune`` (``hppo tune``'s
    trials) is told each evaluation during training and may stop it: ``stopped_early``
    then has ``reason: "pruned"``.
    """
    one_torch_thread()
    run_dir = Path(run_dir)
    if setting(cfg, "resume"):
        cfg = _resumed(cfg, run_dir)
    else:
        refuse_overwrite(run_dir, TRAIN_OUTPUTS, "train", held="a training run",
                         fix=f"continue it with resume={run_dir}, or use a new folder")  # fmt: skip
    run_dir.mkdir(parents=True, exist_ok=True)
    plant = build_plant(cfg.plant)
    # the budget and stop rule of its plant and preset, before anything records the settings
    cfg = preset_training(cfg, plant)
    with Signals() as signals, tracking.tracked("train", cfg, run_dir) as tracker:
        result = tracker.finish(_run_train(cfg, plant, run_dir, signals, tracker, prune))
    stop = signals.pending
    if result["interrupted"] and stop is not None and stop.chain is not None:
        stop.chain(stop.signum, None)  # submitit's preemption handler: requeue (it exits the job)
    return result


#: what a training run writes into its folder (any of them: the folder holds one)
TRAIN_OUTPUTS = ("train_summary.json", "learning_curve.csv", "checkpoints", "model_meta.json")


def _resumed(cfg: DictConfig, run_dir: Path) -> DictConfig:
    """The run's own config with the safe settings typed (:mod:`hppo.config.resume`)."""
    from hydra.core.hydra_config import HydraConfig

    from hppo.config.resume import ResumeConflict, resumed_config

    typed = list(HydraConfig.get().overrides.task) if HydraConfig.initialized() else None
    try:
        out = resumed_config(cfg, typed)
    except ResumeConflict as e:
        raise ConfigError(str(e)) from None
    saved = run_dir / ".hydra" / "config.yaml"
    if saved.is_file():  # Hydra wrote train's defaults there: record what trains
        saved.write_text(OmegaConf.to_yaml(out))
    return out


def _run_train(cfg: DictConfig, plant: Plant[Any], run_dir: Path, signals: Signals,
               tracker: Tracker, prune: Prune | None = None) -> dict[str, Any]:  # fmt: skip
    factory = EnvFactory(cfg, plant, build_task(cfg.task))
    settings = build_ppo_settings(cfg)
    check_training(factory.plant, settings, setting(cfg, "experiment.n_envs"),
                   setting(cfg, "eval_episodes"), len(setting(cfg, "eval_scenarios") or ()),
                   **{k: setting(cfg, k) for k in BUDGET_KEYS})  # fmt: skip
    try:
        check_stop_settings(lambda key: setting(cfg, key))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    check_scenarios(setting(cfg, "eval_scenarios"))  # also those no evaluation runs
    raw = factory(int(setting(cfg, "experiment.n_envs")))
    meta = _train_meta(cfg, factory, settings, raw)
    model, start_episode = _build_model(cfg, run_dir, factory, settings, raw, meta)
    steps0 = model.num_timesteps
    remaining = max(0, int(setting(cfg, "total_steps")) - steps0)
    cbs = _callbacks(cfg, run_dir, factory, meta, start_episode, prune)
    wall, interrupted = _learn(model, cbs, remaining, run_dir, signals, tracker)
    # at a rollout boundary (the budget trained, or interrupted) with what resumes it exactly
    save_model(run_dir, model, meta, training_state=cbs.checkpoints.boundary_state(model))
    last_eval = cbs.final_evaluation(trained=interrupted is None and remaining > 0)
    steps_done = model.num_timesteps - steps0
    by = signal_name(interrupted)
    result = summary(run_dir, model, factory, steps_done, wall, cbs, last_eval, by)
    write_json(run_dir / "train_summary.json", result)
    learning_curve_figure(run_dir, factory, result["evaluations"])
    print_outcome(result, steps_done)
    return result
