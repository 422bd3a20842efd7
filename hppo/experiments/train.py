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
or past the budget.  Ctrl-C or SIGTERM (what SLURM, submitit and ``timeout``
send) saves a checkpoint in ``checkpoints/`` (and the model files) and returns
with ``interrupted: true`` and ``interrupted_by`` (``SIGINT`` / ``SIGTERM``);
``hppo train`` then exits with 128 + the signal's number (130, 143), and
``resume=<this run folder>`` carries on.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import signal
import threading
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import pandas as pd
from omegaconf import DictConfig, OmegaConf
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

import hppo
from hppo.controllers.base import Controller
from hppo.controllers.switching import SwitchRule
from hppo.disturbances import Disturbance, RandomInit, make_disturbance
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.estimation import Estimator
from hppo.experiments.builders import (
    ConfigError,
    build_balancer,
    build_disturbance,
    build_estimator,
    build_plant,
    build_switch,
    build_task,
)
from hppo.experiments.config import ExperimentConfig, TrainConfig
from hppo.experiments.convergence import convergence_line, convergence_summary
from hppo.experiments.resources import check_training
from hppo.experiments.schemas import BalancerConfig, SwitchConfig
from hppo.plants.base import Plant
from hppo.rl.callbacks import (
    Checkpointer,
    EpisodeLogger,
    EvalCallback,
    MixedEvaluation,
    PolicyEvaluation,
    SaveBestModel,
    StopAfterSeconds,
    StopOnEvalMetric,
    TrainCallbacks,
    checkpoint_dir,
    copy_curve,
    latest_checkpoint,
    save_model,
)
from hppo.rl.hybrid_env import HybridVecEnv
from hppo.rl.policy import MODEL_FILE, NORM_FILE, check_fits, read_meta
from hppo.rl.ppo import HppoPPO, PPOSettings, build_ppo, one_torch_thread

log = logging.getLogger(__name__)

# ------------------------------------------------------------------------------ config


#: the train schema's defaults (its ``experiment`` group's too), for keys a config lacks
_SCHEMA = OmegaConf.merge(
    OmegaConf.structured(TrainConfig), {"experiment": OmegaConf.structured(ExperimentConfig)}
)


def _get(cfg: DictConfig, key: str) -> Any:
    """``key`` of ``cfg``, or its default in the train schema if ``cfg`` lacks it or has null."""
    v = OmegaConf.select(cfg, key, default=None)
    return OmegaConf.select(_SCHEMA, key, default=None) if v is None else v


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
        _check_balance_starts(spec, build_disturbance(cfg.disturbance))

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
                              "disturbance": build_disturbance(self.cfg.disturbance),
                              "action_repeat": self.action_repeat,
                              "estimator": self.estimator()}  # fmt: skip
        if not self.hybrid:
            return BatchedVecEnv(n, **kw)
        return HybridVecEnv(n, balancer=self.balancer(), rule=self.rule(), shaping=self.shaping,
                            **self.shaping_kw, **kw)  # fmt: skip

    def evaluation(self, episodes: int, seed: int) -> PolicyEvaluation | MixedEvaluation:
        """Deterministic episodes of the policy as trained: the same task, estimator, action
        repeat and (hybrid) balancer and rule, without the shaping bonus.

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
            return one(build_disturbance(self.cfg.disturbance))
        return MixedEvaluation({str(n): one(_scenario(str(n))) for n in names})


def _check_balance_starts(spec: TaskSpec, disturbance: Disturbance) -> None:
    """Refuse a random start that would put most balance episodes past their angle limit."""
    parts = getattr(disturbance, "parts", [disturbance])
    spread = max((p.spreads[0] for p in parts if isinstance(p, RandomInit)), default=0.0)
    if spec.name == "balance" and math.degrees(spread) >= spec.angle_limit:
        raise ConfigError(
            f"disturbance {disturbance.name!r} starts balance episodes up to "
            f"{math.degrees(spread):.0f} deg off upright, past task.angle_limit="
            f"{spec.angle_limit:g} deg (the default disturbance=robust is for the swing-up "
            "tasks); use disturbance=none, or a smaller random_init.angle"
        )


def _scenario(name: str) -> Disturbance:
    """An evaluation scenario by name, with its defaults (as ``disturbance=<name>``)."""
    try:
        return make_disturbance(name)
    except (TypeError, ValueError) as e:
        raise ConfigError(f"eval_scenarios: {e}") from None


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
        "config": OmegaConf.to_container(cfg, resolve=True),
    }  # fmt: skip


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
            venv = VecNormalize(monitored, norm_obs=settings.norm_obs,
                                norm_reward=settings.norm_reward, clip_obs=settings.clip_obs,
                                gamma=meta["gamma"])  # fmt: skip
        agent_dt = factory.plant.dt * factory.action_repeat
        return build_ppo(venv, settings, seed=meta["seed"], tensorboard_log=tb, dt=agent_dt), 0
    src = _resume_source(str(resume))
    check_fits(read_meta(src), factory.plant, factory.spec, str(src))
    norm = src / NORM_FILE
    venv = VecNormalize.load(str(norm), monitored) if norm.is_file() else monitored
    model: PPO = HppoPPO.load(src / MODEL_FILE, env=venv, device=settings.device,
                              tensorboard_log=tb)  # fmt: skip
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
    if (metric is None) != (bar is None):
        raise ConfigError("stop_metric and stop_at go together, e.g. "
                          "stop_metric=eval/success_rate stop_at=0.95")  # fmt: skip
    try:
        stop_rule = None if metric is None else StopOnEvalMetric(str(metric), float(bar))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    cbs = TrainCallbacks(
        EpisodeLogger(run_dir / "learning_curve.csv", int(_get(cfg, "total_steps")),
                      progress=bool(_get(cfg, "progress")), start_episode=start_episode),
        Checkpointer(run_dir / "checkpoints", int(_get(cfg, "checkpoint_every")), meta),
    )  # fmt: skip
    if _get(cfg, "max_seconds") is not None:
        cbs.time_limit = StopAfterSeconds(float(_get(cfg, "max_seconds")))
    episodes, eval_seed = int(_get(cfg, "eval_episodes")), _get(cfg, "eval_seed")
    if episodes > 0:
        seed = meta["seed"] + 10_000 if eval_seed is None else int(eval_seed)
        cbs.evaluation = EvalCallback(factory.evaluation(episodes, seed),
                                      int(_get(cfg, "eval_every")),
                                      callback_on_new_best=SaveBestModel(run_dir / "best", meta),
                                      callback_after_eval=stop_rule)  # fmt: skip
    return cbs


class Terminated(KeyboardInterrupt):
    """SIGTERM during training (what SLURM, submitit and ``timeout`` send): handled as Ctrl-C."""


def _on_sigterm(signum: int, frame: Any) -> None:
    raise Terminated()


def _learn(model: PPO, cbs: TrainCallbacks, steps: int, run_dir: Path) -> tuple[float, str | None]:
    """Train ``steps`` more steps; Ctrl-C or SIGTERM saves a checkpoint.

    Returns the wall time and what interrupted training (``"SIGINT"``, ``"SIGTERM"``) or None.
    """
    interrupted = None
    t0 = time.perf_counter()
    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _on_sigterm) if main_thread else None
    try:
        if steps > 0:
            model.learn(steps, callback=CallbackList(cbs.all()), tb_log_name="ppo",
                        reset_num_timesteps=False)  # fmt: skip
    except KeyboardInterrupt as e:
        interrupted = "SIGTERM" if isinstance(e, Terminated) else "SIGINT"
        ck = cbs.checkpoints.save()
        log.warning("interrupted (%s) at %d steps; checkpoint %s; resume=%s to continue",
                    interrupted, model.num_timesteps, ck, run_dir)  # fmt: skip
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)
        cbs.episodes._on_training_end()  # closes the CSV and the bar, also after Ctrl-C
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
        "eval_episodes": None if cbs.evaluation is None else _eval_episodes(cbs.evaluation),
        "best": str(run_dir / "best"),
    }  # fmt: skip


def _stop_rule(cfg: DictConfig) -> dict[str, Any] | None:
    metric, bar = _get(cfg, "stop_metric"), _get(cfg, "stop_at")
    return None if metric is None else {"metric": str(metric), "bar": float(bar)}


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
    if stop is None:
        return f"verdict: best evaluation {rates} {where}"
    metric, bar = stop["metric"], float(stop["bar"])
    value = float(best.get(metric, float("nan")))
    if value >= bar:
        return f"verdict: holds: {metric} {value:.2f} >= {bar:g}; {rates} {where}"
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
    schema's default, :class:`~hppo.experiments.config.TrainConfig`).
    Returns (and writes to ``train_summary.json``) the model path, steps,
    episodes, ``episodes_to_converge`` (:func:`episodes_to_converge`), wall
    time, steps per second, the last evaluation, the evaluations, why training
    stopped early (``stopped_early``) and ``interrupted``.
    """
    one_torch_thread()
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    factory = EnvFactory(cfg, build_plant(cfg.plant), build_task(cfg.task))
    settings = ppo_settings(cfg)
    check_training(factory.plant, settings, _get(cfg, "experiment.n_envs"),
                   _get(cfg, "eval_episodes"), len(_get(cfg, "eval_scenarios") or ()))  # fmt: skip
    raw = factory(int(_get(cfg, "experiment.n_envs")))
    meta = _train_meta(cfg, factory, settings, raw)
    model, start_episode = _build_model(cfg, run_dir, factory, settings, raw, meta)
    steps0 = model.num_timesteps
    remaining = max(0, int(_get(cfg, "total_steps")) - steps0)
    cbs = _callbacks(cfg, run_dir, factory, meta, start_episode)
    wall, interrupted = _learn(model, cbs, remaining, run_dir)
    save_model(run_dir, model, meta)
    last_eval = cbs.final_evaluation(trained=interrupted is None and remaining > 0)
    steps_done = model.num_timesteps - steps0
    result = _summary(run_dir, model, factory, steps_done, wall, cbs, last_eval, interrupted)
    (run_dir / "train_summary.json").write_text(json.dumps(result, indent=2, default=str))
    _print_outcome(result, steps_done)
    return result
