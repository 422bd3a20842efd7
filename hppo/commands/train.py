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
or past the budget.  Ctrl-C, SIGTERM (what SLURM and ``timeout`` send) or a
submitit job's preemption signal stops PPO at the next step (:class:`hppo.runs.signals.Signals`)
and saves a checkpoint in ``checkpoints/``, counted at the last whole rollout
(and the model files), and returns with ``interrupted: true`` and
``interrupted_by`` (``SIGINT`` / ``SIGTERM`` / ``SIGUSR2``); ``hppo train``
then exits with 128 + the signal's number (130, 143), and
``resume=<this run folder>`` carries on with the run's own config
(:mod:`hppo.config.resume`) to the same total as an uninterrupted run.
A folder that already holds a training run is refused (resume it instead).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecMonitor

import hppo
from hppo.config.base import ConfigError
from hppo.config.builders import (
    build_disturbance,
    build_estimator,
    build_plant,
    build_ppo_settings,
    build_task,
    check_balance_starts,
)
from hppo.config.commands import ExperimentConfig, TrainConfig
from hppo.config.controllers import build_balancer, build_switch
from hppo.config.plain import as_dict
from hppo.config.resume import resume_source
from hppo.config.schemas import BalancerConfig, SwitchConfig
from hppo.controllers.base import Controller
from hppo.controllers.switching import SwitchRule
from hppo.disturbances import Disturbance, make_disturbance
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.estimation import Estimator
from hppo.evaluation.convergence import convergence_line, convergence_summary
from hppo.plants.base import Plant
from hppo.rl.checkpoints import Checkpointer, SaveBestModel, checkpoint_dir
from hppo.rl.hybrid_env import HybridVecEnv
from hppo.rl.learning_curve import EpisodeLogger, copy_curve
from hppo.rl.model_format import MODEL_FILE, ModelFileError, read_meta
from hppo.rl.model_io import load_for_training, save_model
from hppo.rl.normalize import FastVecNormalize
from hppo.rl.policy import check_fits
from hppo.rl.ppo import PPOSettings, build_ppo, one_torch_thread
from hppo.rl.stop_rules import AnyStop, StopAfterSeconds, StopOnEvalMetric, StopOnPlateau
from hppo.rl.stopping import STOP_METRIC, check_stop_settings
from hppo.rl.train_callbacks import TrainCallbacks
from hppo.rl.train_evaluation import EvalCallback, MixedEvaluation, PolicyEvaluation
from hppo.runs import tracking
from hppo.runs.folders import refuse_overwrite
from hppo.runs.resources import check_training
from hppo.runs.signals import Signals, signal_name
from hppo.validation import count

log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------ config


#: the train schema's defaults (its ``experiment`` group's too), for keys a config lacks
_SCHEMA = OmegaConf.merge(
    OmegaConf.structured(TrainConfig), {"experiment": OmegaConf.structured(ExperimentConfig)}
)


_ABSENT = object()


def _get(cfg: DictConfig, key: str) -> Any:
    """``key`` of ``cfg``, or its default in the train schema if ``cfg`` lacks it.

    A null it has is kept: ``stop_at=null`` turns the stop rule off.
    """
    v = OmegaConf.select(cfg, key, default=_ABSENT)
    return OmegaConf.select(_SCHEMA, key, default=None) if v is _ABSENT else v


#: the PPO settings of a config (:func:`hppo.config.builders.build_ppo_settings`)
ppo_settings = build_ppo_settings


def _controller(cfg: DictConfig) -> dict[str, Any]:
    d = as_dict(cfg.controller)
    if d.get("name") not in ("ppo", "hybrid"):
        raise ConfigError(
            f"hppo train needs controller=ppo or controller=hybrid, got {d.get('name')!r}"
        )
    return d


#: PPO's control period for the swing-up tasks when ``action_repeat`` is null [s]
SWINGUP_AGENT_PERIOD = 0.1


def default_action_repeat(plant: Plant[Any], spec: TaskSpec, given: Any) -> int:
    """``given``, or 1 for balance and a ~0.1 s PPO period for the swing-up tasks.

    At the plants' 100 Hz a Gaussian policy's exploration is white noise that
    pumps little energy into a pendulum, and gamma = 0.99 sees 1 s ahead; a
    longer PPO period gives both a swing-up's time scale.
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
    """Builds the raw (un-normalised) training env of a train config and its evaluation."""

    def __init__(self, cfg: DictConfig, plant: Plant[Any], spec: TaskSpec) -> None:
        self.cfg = cfg
        self.plant = plant
        self.spec = spec
        self.ctrl = _controller(cfg)
        self.hybrid = self.ctrl["name"] == "hybrid"
        self.shaping = bool(_get(cfg, "shaping"))
        #: HybridVecEnv's bonus / lookahead, when the config sets them (else its defaults)
        given = {"bonus": _get(cfg, "shaping_bonus"), "lookahead": _get(cfg, "shaping_lookahead")}
        self.shaping_kw = {k: float(v) for k, v in given.items() if v is not None}
        self.action_repeat = default_action_repeat(plant, spec, _get(cfg, "action_repeat"))
        check_balance_starts(spec, build_disturbance(cfg.disturbance, plant))

    def balancer(self) -> Controller:
        """The hybrid's balancer (a new one each call)."""
        return build_balancer(self.plant, self.ctrl.get("balancer") or asdict(BalancerConfig()))

    def rule(self) -> SwitchRule:
        """The hybrid's switch rule."""
        return build_switch(self.plant, self.ctrl.get("switch") or asdict(SwitchConfig()))

    def estimator(self) -> Estimator:
        """The estimator between the sensor and the policy (a new one each call)."""
        return build_estimator(self.cfg.get("estimator"))

    def __call__(self, n: int) -> VecEnv:
        """The training env with ``n`` rows."""
        kw: dict[str, Any] = {"plant": self.plant, "task": self.spec,
                              "disturbance": build_disturbance(self.cfg.disturbance, self.plant),
                              "action_repeat": self.action_repeat,
                              "estimator": self.estimator()}  # fmt: skip
        if not self.hybrid:
            return BatchedVecEnv(n, **kw)
        return HybridVecEnv(n, balancer=self.balancer(), rule=self.rule(), shaping=self.shaping,
                            **self.shaping_kw, **kw)  # fmt: skip

    def describe(self) -> dict[str, Any]:
        """What the training env is built of, as the objects report themselves.

        Their defaults resolved for the plant and preset: ``disturbance``, and for the
        hybrid ``balancer`` and ``switch``.
        """
        disturbance = build_disturbance(self.cfg.disturbance, self.plant)
        disturbance.bind(self.plant, 1)
        d: dict[str, Any] = {"disturbance": disturbance.describe()}
        if self.hybrid:
            d["balancer"] = self.balancer().describe()
            d["switch"] = self.rule().describe()  # type: ignore[attr-defined]
        return d

    def evaluation(self, episodes: int, seed: int) -> PolicyEvaluation | MixedEvaluation:
        """Deterministic episodes of the policy as trained, without the shaping bonus.

        The same task, estimator, action repeat and (hybrid) balancer and rule.

        Under the training disturbance, or (``eval_scenarios``) under each of those
        scenarios with ``episodes`` episodes each, their metrics averaged.
        """

        def one(disturbance: Disturbance) -> PolicyEvaluation:
            return PolicyEvaluation(self.plant, self.spec, disturbance, episodes, seed,
                                    action_repeat=self.action_repeat,
                                    balancer=self.balancer() if self.hybrid else None,
                                    rule=self.rule() if self.hybrid else None,
                                    estimator=self.estimator())  # fmt: skip

        names = _get(self.cfg, "eval_scenarios")
        if not names:
            return one(build_disturbance(self.cfg.disturbance, self.plant))
        return MixedEvaluation({str(n): one(_scenario(str(n))) for n in names})


def _scenario(name: str) -> Disturbance:
    """An evaluation scenario by name, with its defaults (as ``disturbance=<name>``)."""
    try:
        return make_disturbance(name)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"eval_scenarios: {e}") from None


# ------------------------------------------------------------------------------- train


def _train_meta(cfg: DictConfig, factory: EnvFactory, settings: PPOSettings,
                raw: VecEnv) -> dict[str, Any]:  # fmt: skip
    """What a saved model records about its training (``model_meta.json``)."""
    plant, spec = factory.plant, factory.spec
    agent_dt = plant.dt * factory.action_repeat
    return {
        "hppo_version": hppo.__version__, "plant": plant.name, "preset": plant.preset,
        "plant_describe": plant.describe(), "task": spec.name,
        "task_spec": dataclasses.asdict(spec), "action": spec.action,
        "action_space": repr(raw.action_space), "obs_dim": len(plant.observe(plant.hanging)[0]),
        "controller": factory.ctrl["name"],
        "shaping": factory.shaping if factory.hybrid else None,
        "action_repeat": factory.action_repeat, "ppo": settings.as_dict(),
        "gamma": settings.gamma_for(agent_dt), "seed": int(_get(cfg, "seed")),
        "config": as_dict(cfg), "choices": _choices(cfg),
        **factory.describe(),
    }  # fmt: skip


def _choices(cfg: DictConfig) -> dict[str, str]:
    """The run's config-group choices (plant=..., ppo=...); a resumed run's are its source's."""
    if _get(cfg, "resume"):
        from hppo.config.resume import saved_run

        return saved_run(str(_get(cfg, "resume")))[1]
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return {}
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
    resume = _get(cfg, "resume")
    if not resume:
        venv: VecEnv = monitored
        if settings.norm_obs or settings.norm_reward:
            venv = FastVecNormalize(monitored, norm_obs=settings.norm_obs,
                                norm_reward=settings.norm_reward, clip_obs=settings.clip_obs,
                                gamma=meta["gamma"])  # fmt: skip
        agent_dt = factory.plant.dt * factory.action_repeat
        return build_ppo(venv, settings, seed=meta["seed"], tensorboard_log=tb, dt=agent_dt), 0
    src = resume_source(str(resume))
    check_fits(read_meta(src), factory.plant, factory.spec, str(src))
    try:
        model = load_for_training(src, monitored, device=settings.device, tensorboard_log=tb,
                                  trust_model=bool(_get(cfg, "trust_model")))  # fmt: skip
    except ModelFileError as e:
        raise ConfigError(f"resume={str(resume)!r}: {e}") from None
    run_src = src.parent.parent if src.parent.name == "checkpoints" else src
    curve = "learning_curve.csv"
    start_episode = copy_curve(run_src / curve, run_dir / curve, model.num_timesteps)
    meta["resumed_from"] = str(src)
    log.info("resuming from %s at %d steps", src, model.num_timesteps)
    return model, start_episode


def _callbacks(cfg: DictConfig, run_dir: Path, factory: EnvFactory, meta: dict[str, Any],
               start_episode: int) -> TrainCallbacks:  # fmt: skip
    """Learning curve, checkpoints, the time limit and evaluation (best model, stop rule)."""
    metric, bar = _get(cfg, "stop_metric"), _get(cfg, "stop_at")
    patience = _get(cfg, "plateau_evals")
    episodes, eval_seed = int(_get(cfg, "eval_episodes")), _get(cfg, "eval_seed")
    seed = meta["seed"] + 10_000 if eval_seed is None else int(eval_seed)
    try:
        confirm_n = count("stop_confirm", _get(cfg, "stop_confirm"), 0)
        confirm = factory.evaluation(confirm_n, seed + 10_000) if confirm_n and episodes else None
        rules: list[Any] = [] if metric is None else [StopOnEvalMetric(str(metric), float(bar),
                                                                       confirm)]  # fmt: skip
        if patience is not None:
            rules.append(StopOnPlateau(str(metric or STOP_METRIC), patience,
                                       float(_get(cfg, "plateau_delta"))))  # fmt: skip
    except ValueError as e:
        raise ConfigError(str(e)) from None
    stop_rule = None if not rules else rules[0] if len(rules) == 1 else AnyStop(rules)
    cbs = TrainCallbacks(
        EpisodeLogger(run_dir / "learning_curve.csv", int(_get(cfg, "total_steps")),
                      progress=bool(_get(cfg, "progress")), start_episode=start_episode),
        Checkpointer(run_dir / "checkpoints", int(_get(cfg, "checkpoint_every")), meta),
    )  # fmt: skip
    if _get(cfg, "max_seconds") is not None:
        cbs.time_limit = StopAfterSeconds(float(_get(cfg, "max_seconds")))
    if episodes > 0:
        cbs.evaluation = EvalCallback(factory.evaluation(episodes, seed),
                                      int(_get(cfg, "eval_every")),
                                      callback_on_new_best=SaveBestModel(run_dir / "best", meta),
                                      callback_after_eval=stop_rule)  # fmt: skip
    return cbs


class _Hooks(CallbackList):
    """The training callbacks, and the tracker's output format once training starts.

    The format joins the model's SB3 logger then (``learn`` makes a new logger before that,
    and a callback on every step only to do it once would sit on PPO's hot path).
    """

    def __init__(self, callbacks: list[BaseCallback], tracker: tracking.Tracker) -> None:
        super().__init__(callbacks)
        self.tracker = tracker

    def _on_training_start(self) -> None:
        super()._on_training_start()
        self.tracker.attach(self.model.logger)


def _learn(model: PPO, cbs: TrainCallbacks, steps: int, run_dir: Path, signals: Signals,
           tracker: tracking.Tracker) -> tuple[float, KeyboardInterrupt | None]:  # fmt: skip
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
        log.warning("interrupted (%s) at %d steps; checkpoint %s; resume=%s to continue",
                    signal_name(interrupted), model.num_timesteps, ck, run_dir)  # fmt: skip
    return time.perf_counter() - t0, interrupted


def _summary(run_dir: Path, model: PPO, factory: EnvFactory, steps_done: int, wall: float,
             cbs: TrainCallbacks, last_eval: dict[str, float],
             interrupted: str | None) -> dict[str, Any]:  # fmt: skip
    """What ``train_summary.json`` holds (see :func:`run_train`)."""
    plant, spec = factory.plant, factory.spec
    max_steps = spec.max_steps(plant.dt)
    curve = run_dir / "learning_curve.csv"
    df = pd.read_csv(curve) if curve.is_file() else None
    n_episodes = 0 if df is None else len(df)
    ck = checkpoint_dir(run_dir / "checkpoints", model.num_timesteps)
    return {
        "run_dir": str(run_dir), "model": str(run_dir / MODEL_FILE),
        "num_timesteps": int(model.num_timesteps), "episodes": n_episodes,
        **convergence_summary(df, plant.name, spec.name, max_steps),
        "wall_time": wall,
        "steps_per_second": steps_done / wall if wall > 0 and steps_done else math.nan,
        "last_eval": last_eval, "stopped_early": cbs.stopped,
        "evaluations": [] if cbs.evaluation is None else cbs.evaluation.history,
        "interrupted": interrupted is not None, "interrupted_by": interrupted,
        "checkpoint": str(ck) if interrupted else None,
        "best_eval": {} if cbs.evaluation is None else cbs.evaluation.best_eval,
        "stop_rule": _stop_rule(factory.cfg),
        "stop_refuted": _refuted(cbs),
        "eval_episodes": None if cbs.evaluation is None else _eval_episodes(cbs.evaluation),
        "best": str(run_dir / "best"),
    }  # fmt: skip


def _refuted(cbs: TrainCallbacks) -> list[dict[str, float]]:
    """The passing evaluations a confirmation on fresh episodes did not confirm."""
    rule = None if cbs.evaluation is None else cbs.evaluation.callback
    rules = getattr(rule, "rules", [rule])
    return [r for s in rules for r in getattr(s, "refuted", [])]


def _stop_rule(cfg: DictConfig) -> dict[str, Any] | None:
    metric, bar, patience = (
        _get(cfg, "stop_metric"),
        _get(cfg, "stop_at"),
        _get(cfg, "plateau_evals"),
    )
    if metric is None and patience is None:
        return None
    rule: dict[str, Any] = {} if metric is None else {
        "metric": str(metric), "bar": float(bar),
        "confirm_episodes": int(_get(cfg, "stop_confirm"))}  # fmt: skip
    if patience is not None:
        rule["plateau"] = {
            "metric": str(metric or STOP_METRIC),
            "evaluations": int(patience),
            "delta": float(_get(cfg, "plateau_delta")),
        }
    return rule


def _eval_episodes(cb: EvalCallback) -> int | None:
    n = getattr(cb.evaluation, "episodes", None)
    return None if n is None else int(n)


def _print_outcome(result: dict[str, Any], steps_done: int) -> None:
    """What ``hppo train`` prints at its end."""
    run_dir, steps, wall = result["run_dir"], result["num_timesteps"], result["wall_time"]
    if result["interrupted"]:
        print(f"hppo train: interrupted ({result['interrupted_by']}) at {steps} steps; "
              f"checkpoint saved. Continue with resume={run_dir}")  # fmt: skip
        return
    print(
        f"trained {steps_done} steps ({steps} in all) in {wall:.1f} s, "
        f"{result['episodes']} episodes; {convergence_line(result)}"
    )
    evals = ", ".join(f"{k} {v:.4g}" for k, v in result["last_eval"].items())
    if evals:
        print(f"final evaluation: {evals}")
    verdict = _verdict(result)
    if verdict:
        print(verdict)
    best = Path(result["best"])
    if (best / MODEL_FILE).is_file():
        print(f"model: {best} (the best evaluation; the last one: {Path(run_dir) / MODEL_FILE})")
    else:
        print(f"model: {Path(run_dir) / MODEL_FILE}")
    print(f"written to {run_dir}")


def _verdict(result: dict[str, Any]) -> str:
    """One line: did the best evaluated model meet the stop bar, with the rates measured."""
    best, stop = result["best_eval"], result.get("stop_rule")
    if not best:
        return ""
    key = "eval/success_rate"
    parts = [f"{k.split('/')[1]} {v:.2f}" for k, v in best.items()
             if k.startswith("eval/") and k.endswith("/success_rate") and k != key]  # fmt: skip
    rates = f"success {best[key]:.2f}" + (f" ({', '.join(parts)})" if parts else "")
    n = result.get("eval_episodes")
    where = f"at {int(best['env_steps'])} steps, {n} evaluation episodes; kept in {result['best']}"
    stopped = result.get("stopped_early") or {}
    plateau = (
        (
            f" (stopped: its curve plateaued, {stopped['evaluations_without_gain']} "
            "evaluations without a gain)"
        )
        if stopped.get("reason") == "plateau"
        else ""
    )
    if stop is None or "bar" not in stop:
        return f"verdict: best evaluation {rates} {where}{plateau}"
    metric, bar = stop["metric"], float(stop["bar"])
    value = float(best.get(metric, float("nan")))
    if value >= bar:
        confirmed = stopped.get("confirmed")
        again = "" if not confirmed else (
            f"; confirmed on {stop['confirm_episodes']} fresh episodes per scenario: "
            f"{metric} {confirmed[metric]:.2f}")  # fmt: skip
        return f"verdict: holds: {metric} {value:.2f} >= {bar:g}; {rates} {where}{again}"
    if plateau:
        return f"verdict: did not reach {metric} >= {bar:g}: best {rates} {where}{plateau}"
    return (
        f"verdict: did not reach {metric} >= {bar:g} within {result['num_timesteps']} steps: "
        f"best {rates} {where}; train longer (total_steps=...)"
    )


def run_train(cfg: DictConfig, run_dir: Path) -> dict[str, Any]:
    """Train PPO (``controller=ppo``) or PPO within the hybrid (``controller=hybrid``).

    Reads ``plant, task, controller, disturbance, experiment.n_envs, seed,
    ppo, total_steps, checkpoint_every, eval_every, eval_episodes, resume,
    shaping, shaping_bonus, shaping_lookahead, progress, stop_metric, stop_at,
    eval_seed, max_seconds, action_repeat`` (a key the config lacks takes the
    schema's default, :class:`~hppo.config.commands.TrainConfig`).
    Returns (and writes to ``train_summary.json``) the model path, steps,
    episodes, ``episodes_to_converge`` (:func:`episodes_to_converge`), wall
    time, steps per second, the last evaluation, the evaluations, why training
    stopped early (``stopped_early``) and ``interrupted``.
    """
    one_torch_thread()
    run_dir = Path(run_dir)
    if _get(cfg, "resume"):
        cfg = _resumed(cfg, run_dir)
    else:
        refuse_overwrite(run_dir, TRAIN_OUTPUTS, "train", held="a training run",
                         fix=f"continue it with resume={run_dir}, or use a new folder")  # fmt: skip
    run_dir.mkdir(parents=True, exist_ok=True)
    with Signals() as signals, tracking.tracked("train", cfg, run_dir) as tracker:
        result = tracker.finish(_run_train(cfg, run_dir, signals, tracker))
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


def _run_train(cfg: DictConfig, run_dir: Path, signals: Signals,
               tracker: tracking.Tracker) -> dict[str, Any]:  # fmt: skip
    factory = EnvFactory(cfg, build_plant(cfg.plant), build_task(cfg.task))
    settings = ppo_settings(cfg)
    check_training(factory.plant, settings, _get(cfg, "experiment.n_envs"),
                   _get(cfg, "eval_episodes"), len(_get(cfg, "eval_scenarios") or ()))  # fmt: skip
    try:
        check_stop_settings(lambda key: _get(cfg, key))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    raw = factory(int(_get(cfg, "experiment.n_envs")))
    meta = _train_meta(cfg, factory, settings, raw)
    model, start_episode = _build_model(cfg, run_dir, factory, settings, raw, meta)
    steps0 = model.num_timesteps
    remaining = max(0, int(_get(cfg, "total_steps")) - steps0)
    cbs = _callbacks(cfg, run_dir, factory, meta, start_episode)
    wall, interrupted = _learn(model, cbs, remaining, run_dir, signals, tracker)
    save_model(run_dir, model, meta)
    last_eval = cbs.final_evaluation(trained=interrupted is None and remaining > 0)
    steps_done = model.num_timesteps - steps0
    by = signal_name(interrupted)
    result = _summary(run_dir, model, factory, steps_done, wall, cbs, last_eval, by)
    (run_dir / "train_summary.json").write_text(json.dumps(result, indent=2, default=str))
    _print_outcome(result, steps_done)
    return result
