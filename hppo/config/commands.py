"""Typed config schemas, registered in Hydra's ConfigStore.

Every group (``plant``, ``task``, ``controller``, ``disturbance``,
``experiment``; their schemas are in :mod:`hppo.config.schemas`) and
every command's primary config (here) is backed by a dataclass,
so a misspelt key or a wrong type fails when the config is composed, with
Hydra's own message.  A field that mirrors a constructor's argument is
``None`` (``null`` in YAML) = "the constructor's default" (for the plant's
parameters: the preset's value): every default lives once, in the library,
and ``tests/config/test_defaults.py`` checks that none is restated here.  A command's own
settings (train's budget and stop rule, compare's per-plant protocols) have their
defaults here, not in ``conf/<command>.yaml``, which only composes (the same test).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING

from hppo.config.disturbance_schemas import DisturbanceConfig
from hppo.config.schemas import (
    GROUP_SCHEMAS,
    BalancerConfig,
    ControllerConfig,
    EstimatorConfig,
    ExperimentConfig,
    KalmanConfig,
    LoggerConfig,
    LQRConfig,
    ObjectiveConfig,
    PlantConfig,
    PPOConfig,
    SMCConfig,
    SwitchConfig,
    TaskConfig,
)
from hppo.config.search_schemas import SearchConfig
from hppo.rl.stopping import STOP_METRIC  # torch-free

# ------------------------------------------------------------------------- commands

#: the mixed evaluation ``hppo train`` and ``hppo compare`` keep the best model on and stop
#: on: these scenarios (each at its defaults), ``EVAL_EPISODES`` episodes each
EVAL_SCENARIOS: tuple[str, ...] = ("none", "random_init", "param_mismatch", "sensor_noise")
EVAL_EPISODES = 25
#: the stop rule's bar: training stops once ``stop_metric >= STOP_AT``
STOP_AT = 0.95
#: ``hppo train``'s budget when none is given
TOTAL_STEPS = 1_500_000
#: ``stop_metric``'s default: the plant and preset's stop rule (:func:`preset_training`)
AUTO = "auto"
#: ``hppo train``'s budget and stop rule where a (plant, preset) has its own (elsewhere
#: :data:`TOTAL_STEPS`, stopping at ``eval/success_rate >= STOP_AT``), used for the keys left
#: at their defaults (``total_steps=null``, ``stop_metric=auto``).  Measured, on the
#: training's own evaluations and the robustness protocol's validation split, never its
#: test (benchmarks/README, measurement history, 2026-12-24):
#:
#: - the acrobot ``realaigym``: its mixed evaluation already passes at 25k steps, a hybrid
#:   that scored 0.765 on validation against 0.809 trained 500k steps with the stop rule
#:   off (92 s);
#: - the pendubot ``realaigym``: with its default effort weight
#:   (:data:`hppo.task_spec.PLANT_EFFORT_WEIGHT`) the stop rule ended it near 200k steps
#:   (its ``best/`` 0.863 on validation, the mean over seeds 0-3); trained 1M steps with no
#:   rule, the last policy scored 0.906 / 0.892 / 0.923 / 0.903 on seeds 0-3 (151-166 s of
#:   training).
PRESET_TRAINING: dict[tuple[str, str], dict[str, Any]] = {
    ("acrobot", "realaigym"): {"total_steps": 500_000, "stop_metric": None},
    ("pendubot", "realaigym"): {"total_steps": 1_000_000, "stop_metric": None},
}


def preset_training(cfg: Any, plant: Any) -> Any:
    """``cfg`` (a train config) with its budget and stop rule resolved for ``plant``.

    ``total_steps`` null: the (plant, preset)'s of :data:`PRESET_TRAINING`, else
    :data:`TOTAL_STEPS`.  ``stop_metric`` ``auto``: the preset's metric (a preset without
    one trains its budget, unless ``stop_at`` is other than :data:`STOP_AT`), else
    :data:`~hppo.rl.stopping.STOP_METRIC`; with ``stop_at`` null, no rule.  A metric given
    is kept (:func:`~hppo.rl.stopping.check_stop_settings` checks it against the bar).  A
    copy; ``cfg`` is not changed.
    """
    import copy

    from omegaconf import OmegaConf, open_dict

    own = PRESET_TRAINING.get((str(plant.name), str(plant.preset)), {})
    out = copy.deepcopy(cfg)
    steps = OmegaConf.select(out, "total_steps", default=None)
    metric = OmegaConf.select(out, "stop_metric", default=AUTO)
    bar = OmegaConf.select(out, "stop_at", default=STOP_AT)
    if metric == AUTO:  # stop_at=null: no rule; a preset without one: none at STOP_AT, the
        # usual metric at a bar of the user's own
        metric = None if bar is None else own.get("stop_metric", STOP_METRIC)
        if metric is None and bar is not None:
            metric, bar = (None, None) if bar == STOP_AT else (STOP_METRIC, bar)
    with open_dict(out):
        out.total_steps = int(own.get("total_steps", TOTAL_STEPS)) if steps is None else steps
        out.stop_metric, out.stop_at = metric, bar
    return out


#: fresh episodes per scenario that confirm a passing evaluation before training stops:
#: 4 x 100 = 400 episodes put a success rate near 0.95 within about +-2 points (Wilson 95 %)
STOP_CONFIRM = 100
#: extra evaluations at these steps before the ``eval_every`` grid: a curve that rises
#: early is resolved where it rises (the evaluation-based convergence reads them)
EVAL_EARLY: tuple[int, ...] = (5_000, 10_000, 25_000)


@dataclass
class SimulationGroups:
    """The groups a simulation is composed of: the base of train's and evaluate's configs.

    plant -> sensor (``disturbance``) -> ``estimator`` -> ``controller``, on a ``task``,
    with the ``experiment``'s batch settings.
    """

    plant: PlantConfig = MISSING
    task: TaskConfig = MISSING
    controller: ControllerConfig = MISSING
    disturbance: DisturbanceConfig = MISSING
    estimator: EstimatorConfig = MISSING
    experiment: ExperimentConfig = MISSING


@dataclass
class EvaluateConfig(SimulationGroups):
    """``hppo evaluate``'s primary config (``conf/evaluate.yaml``): one controller over episodes."""

    seed: int = 0
    episodes: Optional[int] = None  #: default: experiment.episodes
    model: Optional[str] = None  #: shortcut for controller.model
    #: also load a pickled model (SB3 model.zip / vecnormalize.pkl, written before hppo's
    #: own format): runs code stored in the model's pickles; only for files you trust
    trust_model: bool = False
    plots: bool = True
    progress: bool = True  #: a progress bar over the control periods (on a terminal)
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    logger: LoggerConfig = MISSING  #: tensorboard (the run folder) | mlflow


@dataclass
class TrainConfig(SimulationGroups):
    """``hppo train``'s primary config (``conf/train.yaml``): PPO alone or inside the hybrid."""

    ppo: PPOConfig = MISSING
    seed: int = 0
    # train until the policy holds, within a budget: keep the best model on a mixed
    # evaluation every eval_every steps and stop once its success rate reaches stop_at
    #: training budget, an upper bound chosen on validation seeds (benchmarks/train_defaults.py);
    #: resume trains the remainder; null: the plant and preset's (:data:`PRESET_TRAINING`),
    #: else :data:`TOTAL_STEPS`
    total_steps: Optional[int] = None
    #: steps, rounded up to a whole number of rollouts (ppo.rollout_batch); 0 = off
    checkpoint_every: int = 50_000
    eval_every: int = 50_000  #: steps; 0 = only a final evaluation
    #: extra evaluations at these steps, those below eval_every, before its grid
    eval_early: list[int] = field(default_factory=lambda: list(EVAL_EARLY))
    eval_episodes: int = EVAL_EPISODES  #: per scenario; 0 = no evaluation
    #: evaluate under each of these scenarios (their defaults), metrics averaged; the best
    #: model is kept on that mix.  Empty: under the training disturbance.
    eval_scenarios: list[str] = field(default_factory=lambda: list(EVAL_SCENARIOS))
    resume: Optional[str] = None  #: an earlier train run folder
    #: resume from a pickled model (SB3 model.zip / vecnormalize.pkl, written before hppo's
    #: own format): runs code stored in the model's pickles; only for files you trust
    trust_model: bool = False
    shaping: bool = True  #: hybrid: reward hand-overs the balancer then holds
    shaping_bonus: Optional[float] = None  #: hybrid, reward units (HybridVecEnv's default)
    shaping_lookahead: Optional[float] = None  #: hybrid, [s] (HybridVecEnv's default)
    progress: bool = True  #: tqdm progress bar
    #: stop once an evaluation's stop_metric (e.g. eval/success_rate) is >= stop_at; both
    #: null: train the budget; auto: the plant and preset's rule (:data:`PRESET_TRAINING`:
    #: the acrobot realaigym's trains its budget), else eval/success_rate
    stop_metric: Optional[str] = AUTO
    stop_at: Optional[float] = STOP_AT
    #: confirm a passing evaluation on this many fresh episodes per scenario (seeds from
    #: eval_seed + 10000) before stopping, and report that confirmation; 0: stop at the
    #: first evaluation that passes (a lucky one, of many noisy checks)
    stop_confirm: int = STOP_CONFIRM
    #: stop once this many evaluations in a row have not raised the best stop_metric (or,
    #: without one, eval/success_rate) by plateau_delta: the curve has plateaued; null: off
    plateau_evals: Optional[int] = None
    plateau_delta: float = 0.01
    #: the evaluation metric the plateau rule watches; null: stop_metric, else
    #: eval/success_rate (eval/mean_return: a learner that never holds still learns)
    plateau_metric: Optional[str] = None
    eval_seed: Optional[int] = None  #: evaluation starts; null = seed + 10000
    max_seconds: Optional[float] = None  #: stop training after this wall time
    objective: ObjectiveConfig = field(default_factory=ObjectiveConfig)
    #: PPO acts every action_repeat control periods (its period is action_repeat * dt);
    #: the balancer always acts every period. null: 1 for balance, else a 0.1 s period
    action_repeat: Optional[int] = None
    logger: LoggerConfig = MISSING  #: tensorboard (the default) | mlflow


@dataclass
class LearnerProtocol:
    """How ``hppo compare`` trains PPO and the hybrid for one table."""

    preset: str = "paper"
    task: str = "swingup_balance"
    action: str = "continuous"
    total_steps: int = 50_000  #: agent steps
    action_repeat: int = 1
    ppo: str = "tuned"  #: the hybrid's PPO (a ``ppo`` option: paper | tuned | balance | ...)
    #: standalone PPO's own settings (a ``ppo`` option, e.g. from hparams_search=ppo_alone);
    #: null: ``ppo``
    ppo_alone: Optional[str] = None
    n_envs: int = 16
    #: evaluate every N agent steps and keep the best model (0: keep the last)
    eval_every: int = 0
    #: extra evaluations at these steps (those below eval_every) before its grid
    eval_early: list[int] = field(default_factory=lambda: list(EVAL_EARLY))
    #: estimator in the training loop (none | kalman); null = compare's ``estimator``
    estimator: Optional[str] = None
    #: the training disturbance (a ``disturbance`` option: robust, none, ...)
    disturbance: str = "robust"
    #: best/ is chosen on these scenarios (eval_episodes each), as ``hppo train``'s
    eval_scenarios: list[str] = field(default_factory=lambda: list(EVAL_SCENARIOS))
    eval_episodes: int = EVAL_EPISODES
    #: stop once the evaluation's stop_metric reaches stop_at (null: train the budget):
    #: eval/success_rate (the mix) or eval/min_success_rate (its worst scenario)
    stop_metric: str = STOP_METRIC
    stop_at: Optional[float] = STOP_AT
    #: fresh episodes per scenario that confirm a pass before training stops (0: off)
    stop_confirm: int = STOP_CONFIRM
    #: stop once this many evaluations have not raised the best success rate (hppo train's
    #: plateau_evals; null: off)
    plateau_evals: Optional[int] = None
    plateau_metric: Optional[str] = None  #: hppo train's plateau_metric (null: its default)
    plateau_delta: Optional[float] = None  #: hppo train's plateau_delta (null: its default)
    #: standalone PPO's budget (null: total_steps)
    ppo_total_steps: Optional[int] = None


@dataclass
class PlantProtocol:
    """``hppo compare``'s protocol on one plant: its training runs, balance spread and push."""

    #: training for the swing-up controllers that are evaluated
    main: LearnerProtocol = field(default_factory=LearnerProtocol)
    #: training for the convergence row (None: use main)
    convergence: Optional[LearnerProtocol] = None
    #: start spread of the balance task the balance-only controllers are evaluated on
    balance_spread: float = 0.05
    #: magnitude of the impulse scenario's push [N or N m]
    impulse_magnitude: Optional[float] = None  #: null: the plant's default push


def _cartpole_protocol() -> PlantProtocol:
    # every learner gets the same budget (total_steps, an upper bound: training stops once
    # the mixed evaluation holds); the report states each budget and how each run ended
    return PlantProtocol(
        main=LearnerProtocol(
            total_steps=300_000,  # an upper bound: training stops once every scenario holds
            eval_every=25_000,  # keep the best evaluated model (PPO can get worse)
            # the worst evaluation scenario >= 0.92, not the mix >= 0.95: on validation seeds
            # 108-119 10 of 12 hybrids held every scenario on fresh episodes against 8 of 12
            stop_metric="eval/min_success_rate",
            stop_at=0.92,
            action_repeat=5,
            ppo_alone="alone_cartpole",  # hparams_search=ppo_alone on validation seed 100
        ),
        convergence=LearnerProtocol(  # the paper's Gym setup for the convergence row
            preset="gymnasium",
            task="balance",
            action="discrete",
            total_steps=50_000,  # ppo=balance's learning rate decays to 0 over this budget
            ppo="balance",
            n_envs=4,  # ppo=balance: rollouts of 4 x 32 steps
            estimator="none",  # the Gym task as the paper ran it: the state, undisturbed
            disturbance="none",
        ),
    )


def _acrobot_protocol() -> PlantProtocol:
    return PlantProtocol(
        main=LearnerProtocol(
            total_steps=800_000,  # an upper bound: training stops at mixed success >= 0.95
            eval_every=50_000,
            # one early evaluation: at 5k and 10k steps the hybrid held 0 of 100 starts in
            # every seed (compare, 5 seeds), each such evaluation ~3 % of a run's wall time
            eval_early=[25_000],
            action_repeat=10,
            ppo_alone="alone_acrobot",  # hparams_search=ppo_alone on validation seed 100
        ),
        # the paper preset's acrobot is weakly actuated (10 N m): its balancers catch
        # about +-2 deg, so the balance-only controllers start within +-0.01 rad (its push,
        # the acrobot's default impulse, is 0.2 N m x 0.1 s: 0.5 N m already defeats LQR and SMC)
        balance_spread=0.01,
    )


@dataclass
class CompareProtocols:
    """How ``hppo compare`` trains on each plant (``experiment=paper_full``: the full run)."""

    cartpole: PlantProtocol = field(default_factory=_cartpole_protocol)
    acrobot: PlantProtocol = field(default_factory=_acrobot_protocol)


@dataclass
class HybridSettings:
    """The balancer and the switch rule of ``hppo compare``'s hybrid."""

    balancer: BalancerConfig = field(default_factory=BalancerConfig)
    switch: SwitchConfig = field(default_factory=SwitchConfig)


@dataclass
class ProtocolConfig:
    """:class:`hppo.evaluation.protocol.Protocol`; null = the published protocol's value."""

    name: str = "realaigym"
    levels: Optional[int] = None  #: per category
    repeats: Optional[int] = None  #: runs per level of the noise categories
    perturbation_runs: Optional[int] = None
    duration: Optional[float] = None  #: [s]
    start: Optional[list[float]] = None  #: (theta1, theta2, rates)
    tolerance: Optional[list[float]] = None  #: of the final state from upright
    categories: Optional[list[str]] = None
    split: Optional[str] = None  #: test (the published levels and seeds) | validation
    model_scale: Optional[list[float]] = None
    motor_inertia: Optional[list[float]] = None
    viscous_friction: Optional[list[float]] = None
    coulomb_friction: Optional[list[float]] = None
    velocity_noise: Optional[list[float]] = None
    torque_noise: Optional[list[float]] = None
    torque_response: Optional[list[float]] = None
    delay: Optional[list[float]] = None
    pulses_per_joint: Optional[int] = None
    pulse_gap: Optional[float] = None
    pulse_width: Optional[list[float]] = None
    pulse_amplitude: Optional[list[float]] = None


@dataclass
class CompareConfig:
    """``hppo compare``'s primary config (``conf/compare.yaml``): the paper's tables, measured."""

    plant: Optional[PlantConfig] = None  #: null = both plants
    experiment: ExperimentConfig = MISSING
    seeds: int = 5
    episodes: int = 20
    scenarios: list[str] = field(
        default_factory=lambda: ["none", "impulse", "sensor_noise", "random_init",
                                 "param_mismatch"]
    )  # fmt: skip
    #: the controllers of the tables, any registered ones (hppo.config.registry; smc_paper:
    #: SMC as the paper printed it); null: the paper's (hppo.config.paper.CONTROLLERS). The
    #: learned ones among them (ppo, hybrid) are trained
    controllers: Optional[list[str]] = None
    #: between the sensor and every controller, in every cell: none | kalman
    estimator: str = "kalman"
    retrain: bool = False  #: train again even if a model with the same config exists
    workers: int = 2  #: training processes at once
    model_cache: str = "outputs/models"
    #: episodes per point of the noise figure (success vs sensor noise, raw and estimated); 0 = off
    noise_episodes: int = 20
    #: its levels: multiples of the encoder sensor's standard deviations
    noise_scales: list[float] = field(default_factory=lambda: [1.0, 3.0, 10.0, 30.0])
    gif: bool = True
    gif_seconds: float = 8.0
    #: score every controller on RealAIGym's robustness protocol (robustness.csv and a
    #: table in report.md) for the plants it is defined for (the acrobot); null: off
    robustness: Optional[ProtocolConfig] = field(default_factory=lambda: ProtocolConfig())
    hybrid: HybridSettings = field(default_factory=HybridSettings)
    compare: CompareProtocols = field(default_factory=CompareProtocols)
    logger: LoggerConfig = MISSING  #: tensorboard (the run folder) | mlflow


@dataclass
class RobustnessConfig:
    """``hppo robustness``'s primary config: one controller on RealAIGym's robustness protocol."""

    plant: PlantConfig = MISSING
    controller: ControllerConfig = MISSING
    estimator: EstimatorConfig = MISSING
    protocol: ProtocolConfig = field(default_factory=ProtocolConfig)
    seed: int = 0
    model: Optional[str] = None  #: a trained run (controller=ppo | hybrid)
    #: also load a pickled model (SB3 model.zip / vecnormalize.pkl): runs code stored in it
    trust_model: bool = False
    plots: bool = True
    progress: bool = True  #: tqdm progress bar
    #: also the RealAI performance score (one nominal 10 s run from hanging)
    performance: bool = True


@dataclass
class ExportConfig:
    """``hppo export``'s primary config: a trained or classical controller for a robot."""

    plant: PlantConfig = MISSING
    controller: ControllerConfig = MISSING
    estimator: EstimatorConfig = MISSING
    #: a trained run (its run folder, best/ or a checkpoint): its plant, controller and
    #: estimator are exported as it trained them (but for controller.balancer.*,
    #: controller.switch.* and the estimator given); null: the classical controller given
    model: Optional[str] = None
    format: str = "onnx"
    #: also load a pickled model (SB3 model.zip / vecnormalize.pkl): runs code stored in it
    trust_model: bool = False


@dataclass
class LinearizeConfig:
    """``hppo linearize``'s primary config: the python-control checks behind the gains."""

    plant: PlantConfig = MISSING
    lqr: LQRConfig = field(default_factory=LQRConfig)
    smc: SMCConfig = field(default_factory=SMCConfig)
    #: the estimator reported with its LQG closed loops, designed for the encoder sensor level
    estimator: KalmanConfig = field(default_factory=KalmanConfig)
    #: the hand-over region checked by sampling its boundary (a levelset switch)
    switch: SwitchConfig = field(default_factory=SwitchConfig)
    region_samples: int = 200  #: boundary states sampled; 0 = skip the check
    eta_over_phi: list[float] = field(default_factory=lambda: [0.0, 1.0, 5.0, 15.0, 50.0, 150.0])


@dataclass
class TuneConfig:
    """``hppo tune``'s primary config (``conf/tune.yaml``): an Optuna study of a command's runs."""

    hparams_search: SearchConfig = MISSING  #: the search: a preset of conf/hparams_search/
    #: the tuned command's settings in every trial, after the preset's (`hppo tune` puts
    #: each key=value of its command line that is not one of its own here)
    overrides: list[str] = field(default_factory=lambda: [])
    #: an earlier tune run folder: continue its study with its settings (only
    #: hparams_search.n_trials, the study's size, and progress may be given)
    resume: Optional[str] = None
    progress: bool = True  #: tqdm progress bar over the trials


COMMAND_SCHEMAS: dict[str, type] = {
    "evaluate": EvaluateConfig,
    "linearize": LinearizeConfig,
    "train": TrainConfig,
    "compare": CompareConfig,
    "robustness": RobustnessConfig,
    "export": ExportConfig,
    "tune": TuneConfig,
}


def group_schemas() -> dict[str, dict[str, type]]:
    """Group -> option -> its schema, the registered options included.

    :data:`~hppo.config.schemas.GROUP_SCHEMAS` and the registered controllers, plants,
    disturbances and estimators (:mod:`hppo.config.registry`).
    """
    # the built-ins' registry lines: controllers; plants, disturbances and estimators
    import hppo.config.controllers
    import hppo.config.options  # noqa: F401
    from hppo.config.registry import option_schemas

    return {**GROUP_SCHEMAS, **option_schemas()}


def register_configs() -> None:
    """Store every schema in Hydra's ConfigStore, and the options without a yaml file.

    Every schema as ``<group>/schema_<name>`` and ``schema_<command>``, and each registered
    option without a yaml file as ``<group>/<name>``.
    """
    from hppo.config.registry import store_once, store_options

    for group, schemas in group_schemas().items():
        for name, node in schemas.items():
            store_once(group, f"schema_{name}", node)
    store_options()
    for name, node in COMMAND_SCHEMAS.items():
        store_once(None, f"schema_{name}", node)
