"""Typed schemas of the config groups, registered in Hydra's ConfigStore.

The groups: ``plant``, ``task``, ``controller``, ``disturbance``, ``estimator``,
``experiment``, ``ppo``, ``objective``, ``logger``; registered by
:func:`hppo.config.commands.register_configs`.

A field that mirrors a constructor's argument is ``None`` (``null`` in YAML)
= "the constructor's default" (for the plant's parameters: the preset's
value): every default lives once, in the library, and
``tests/config/test_defaults.py`` checks that none is restated here.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Optional

from omegaconf import MISSING

from hppo.config.search_schemas import SearchConfig

# ---------------------------------------------------------------------------- plant


@dataclass
class PlantConfig:
    """Plant preset plus optional overrides of its settings and parameters."""

    name: str = MISSING
    preset: str = "paper"
    dt: Optional[float] = None  #: control period [s]
    integrator: Optional[str] = None  #: rk4 | euler
    substeps: Optional[int] = None
    input_limit: Optional[float] = None  #: |u| <= input_limit [N or N m]


@dataclass
class CartPoleConfig(PlantConfig):
    """The cart-pole's settings and parameters (:class:`~hppo.plants.CartPoleParams`).

    Null: the preset's value.
    """

    name: str = "cartpole"
    track_limit: Optional[float] = None  #: [m]
    cart_mass: Optional[float] = None  #: [kg]
    pole_mass: Optional[float] = None  #: [kg]
    pole_length: Optional[float] = None  #: pivot to centre of mass [m]
    pole_inertia: Optional[float] = None  #: about the centre of mass [kg m^2]
    gravity: Optional[float] = None  #: [m/s^2]
    cart_friction: Optional[float] = None  #: [N s/m]
    pole_friction: Optional[float] = None  #: [N m s/rad]


@dataclass
class AcrobotConfig(PlantConfig):
    """The acrobot's settings and parameters (:class:`~hppo.plants.AcrobotParams`).

    Null: the preset's value.
    """

    name: str = "acrobot"
    velocity_limit: Optional[list[float]] = None  #: [rad/s] per joint
    link_mass_1: Optional[float] = None
    link_mass_2: Optional[float] = None
    link_length_1: Optional[float] = None
    link_length_2: Optional[float] = None
    link_com_1: Optional[float] = None
    link_com_2: Optional[float] = None
    link_inertia_1: Optional[float] = None
    link_inertia_2: Optional[float] = None
    gravity: Optional[float] = None
    joint_friction_1: Optional[float] = None
    joint_friction_2: Optional[float] = None
    coulomb_friction_1: Optional[float] = None  #: cf atan(100 qdot) [N m]
    coulomb_friction_2: Optional[float] = None
    motor_inertia: Optional[float] = None  #: rotor, before the gear [kg m^2]
    gear_ratio: Optional[float] = None


@dataclass
class PendubotConfig(AcrobotConfig):
    """The pendubot's settings and parameters: the acrobot's, the torque on the shoulder.

    Null: the preset's value.
    """

    name: str = "pendubot"
    preset: str = "realaigym"  #: realaigym | paper (:data:`hppo.plants.pendubot.PRESETS`)


# ----------------------------------------------------------------------------- task


@dataclass
class TaskConfig:
    """See :class:`hppo.envs.tasks.TaskSpec` for the meaning and the default of each field."""

    name: str = MISSING  #: balance | swingup | swingup_balance
    action: Optional[str] = None  #: continuous | discrete
    duration: Optional[float] = None  #: [s]
    hold_window: Optional[float] = None  #: [s]
    success_angle: Optional[float] = None  #: [deg]
    angle_limit: Optional[float] = None  #: [deg]
    start_spread: Optional[float] = None
    swingup_verticality: Optional[float] = None
    acrobot_weights: Optional[list[float]] = None
    acrobot_effort_weight: Optional[float] = None
    cartpole_weights: Optional[list[float]] = None
    upright_bonus: Optional[float] = None
    rate_cap: Optional[float] = None  #: [rad/s]; null: no cap


# ------------------------------------------------------------------------ estimator


@dataclass
class EstimatorConfig:
    """Between the sensor and every controller (:mod:`hppo.estimation`)."""

    name: str = MISSING


@dataclass
class NoEstimatorConfig(EstimatorConfig):
    """No estimator: the controllers get the measurements."""

    name: str = "none"


@dataclass
class KalmanConfig(EstimatorConfig):
    """The stationary Kalman filter (:class:`~hppo.estimation.KalmanFilter`)."""

    name: str = "kalman"
    measured: Optional[str] = None  #: sensor model: positions (angles, cart) | all
    process_std: Optional[float] = None  #: process noise, an acceleration [rad/s^2 or m/s^2]
    #: the measurement delay it predicts through [s] (whole control periods); 0: none
    delay: Optional[float] = None
    #: instead of delay, a bank: one filter per assumed delay [s], the controller told the
    #: member whose recent innovations are smallest (the first listed at the start)
    delays: Optional[list[float]] = None
    delay_memory: Optional[float] = None  #: a bank's memory of its innovations [s]
    #: a bank tells another member when its score is below this fraction of the told one's
    delay_switch: Optional[float] = None
    #: > 0: also estimate the joints' generalised forces (a disturbance observer), a random
    #: walk whose rate has this standard deviation [N m/s]; 0: none
    disturbance_std: Optional[float] = None
    #: the joints whose forces it estimates: all | passive (the one the motor does not drive)
    disturbance_joints: Optional[str] = None


# ----------------------------------------------------------------------- controller


@dataclass
class SwitchConfig:
    """When and how the balancer takes over (see :mod:`hppo.controllers.switching`)."""

    kind: str = "levelset"  #: verticality | hysteresis | levelset
    threshold: Optional[float] = None  #: verticality above which to switch
    release: Optional[float] = None  #: verticality below which to fall back
    latch: Optional[bool] = None  #: never fall back
    c: Optional[float] = None  #: level set e'Pe < c
    #: fall back when e'Pe > release_c (null: the preset's default, latched but for acrobot
    #: realaigym; .inf latches)
    release_c: Optional[float] = None
    #: [s] the hand-over's time constant: at a switch to the balancer the input goes on from
    #: the one applied and reaches the balancer's as exp(-t / handover) (0: at once)
    handover: float = 0.0


@dataclass
class BalancerConfig:
    """The balance controller: ``smc`` (variant designed | paper) or ``lqr``."""

    name: str = "smc"
    #: designed | paper: with ``name`` it picks the balancer's law, so it is set, not null
    #: (hppo.controllers.sliding_mode.DESIGNED, written out: the schemas import no numpy)
    variant: str = "designed"
    Q: Optional[list[float]] = None
    R: Optional[float] = None
    eta: Optional[float] = None
    phi: Optional[float] = None
    k: Optional[float] = None


@dataclass
class ControllerConfig:
    """A ``controller`` option: the base of the controllers' schemas."""

    name: str = MISSING


@dataclass
class LQRConfig(ControllerConfig):
    """The LQR balancer (:class:`~hppo.controllers.lqr.LQRController`)."""

    name: str = "lqr"
    Q: Optional[list[float]] = None  #: diagonal of Q (per-plant default)
    R: Optional[float] = None


@dataclass
class SMCConfig(ControllerConfig):
    """The sliding-mode balancer (:class:`~hppo.controllers.sliding_mode.SlidingModeController`)."""

    name: str = "smc"
    #: designed | paper: the law, set, not null (controller=smc and smc_paper differ by it;
    #: hppo.controllers.sliding_mode.DESIGNED, written out as in BalancerConfig)
    variant: str = "designed"
    eta: Optional[float] = None  #: switching gain [N or N m]
    phi: Optional[float] = None  #: boundary layer
    k: Optional[float] = None  #: designed: proportional reaching gain
    Q: Optional[list[float]] = None  #: designed: weights of the surface design
    lambdas: Optional[list[float]] = None  #: paper: surface slopes per angle
    gains: Optional[list[float]] = None  #: paper: K_i per angle
    weights: Optional[list[float]] = None  #: paper: surface weights (acrobot 0.7, 0.3)


@dataclass
class EnergyConfig(ControllerConfig):
    """Energy-shaping swing-up, then a balancer once the switch rule fires."""

    name: str = "energy"
    #: gains of the swing-up law (see hppo.controllers.energy); unset ones take the
    #: constructor's per-preset defaults (acrobot_energy.ACROBOT_PRESET_DEFAULTS, e.g. realaigym)
    gains: dict[str, Any] = field(default_factory=dict)
    balancer: BalancerConfig = field(default_factory=BalancerConfig)
    switch: SwitchConfig = field(default_factory=SwitchConfig)


@dataclass
class LearnedConfig(ControllerConfig):
    """A controller driven by a trained model: the base of ``ppo`` and ``hybrid``."""

    name: str = MISSING
    model: Optional[str] = None  #: a model folder (run, best/, checkpoint) or a file in it
    #: run a model trained on another preset, task, estimator, period or input limit (a
    #: robustness test; the differences are recorded); false: each is a one-line error
    allow_mismatch: bool = False


@dataclass
class PPOControllerConfig(LearnedConfig):
    """PPO alone, from a trained model (:class:`~hppo.rl.policy.PPOController`)."""

    name: str = "ppo"


@dataclass
class HybridConfig(LearnedConfig):
    """PPO swings up; the balancer takes over when the switch rule fires."""

    name: str = "hybrid"
    balancer: BalancerConfig = field(default_factory=BalancerConfig)
    switch: SwitchConfig = field(default_factory=SwitchConfig)


# ----------------------------------------------------------------------- experiment


@dataclass
class ExperimentConfig:
    """Sizes of a run; ``experiment=<name>`` swaps them all at once."""

    name: str = "default"
    episodes: int = 20  #: evaluation episodes per (controller, scenario, seed)
    seeds: int = 5  #: seeds for compare
    trajectories: int = 3  #: episodes whose per-step trajectories are saved
    n_envs: int = 16  #: vector env copies for training


# ------------------------------------------------------------------------ objective


@dataclass
class ObjectiveConfig:
    """The number a run of a search scores (``hppo tune hparams_search=...``, a sweeper).

    ``hppo tune`` reads it from each trial's config; as a Hydra sweep's job the task
    returns it to the sweeper.  ``metric`` null: the job returns its result dict.
    Otherwise ``result[metric]`` (dotted for nested keys:
    ``last_eval.eval/mean_return``) ``+ success_weight * (1 - success_rate)``,
    or ``penalty`` when the run fails or the value is not finite; see
    :func:`hppo.runs.objective.objective_value`.
    """

    metric: Optional[str] = None
    penalty: float = 1.0e6
    success_weight: float = 0.0


# ------------------------------------------------------------------------------ ppo


@dataclass
class PPOConfig:
    """Stable-Baselines3 PPO settings; null = the preset's value (hppo.rl.ppo.PPOSettings)."""

    #: paper | tuned | balance (the ``ppo`` group's options set it); null: PPOSettings' default
    preset: Optional[str] = None
    rollout_batch: Optional[int] = None  #: steps per update over all envs (paper 2048)
    batch_size: Optional[int] = None  #: minibatch
    n_epochs: Optional[int] = None
    learning_rate: Optional[float] = None
    gamma: Optional[float] = None
    horizon: Optional[float] = None  #: [s], derives gamma from dt when gamma is null
    gae_lambda: Optional[float] = None
    clip_range: Optional[float] = None
    ent_coef: Optional[float] = None
    vf_coef: Optional[float] = None
    max_grad_norm: Optional[float] = None
    target_kl: Optional[float] = None
    schedule: Optional[str] = None  #: constant | linear (lr and clip decay to 0 over the budget)
    pi_layers: Optional[list[int]] = None  #: actor hidden sizes (paper 64, 64)
    vf_layers: Optional[list[int]] = None  #: critic hidden sizes
    activation: Optional[str] = None  #: relu | tanh
    norm_obs: Optional[bool] = None
    norm_reward: Optional[bool] = None
    clip_obs: Optional[float] = None
    device: Optional[str] = None
    #: torch (SB3's own update) | compiled (the same update as one numba loop)
    update: Optional[str] = None


# --------------------------------------------------------------------------- logger


@dataclass
class LoggerConfig:
    """Where a run is tracked besides its own folder (:mod:`hppo.runs.tracking`)."""

    name: str = MISSING  #: tensorboard | mlflow


@dataclass
class TensorBoardLoggerConfig(LoggerConfig):
    """The default: the run folder is the record (``hppo train`` writes ``tensorboard/``)."""

    name: str = "tensorboard"


@dataclass
class MLflowLoggerConfig(LoggerConfig):
    """MLflow (``pip install 'hppo[mlflow]'``): :class:`hppo.runs.mlflow_tracker.MLflowTracker`."""

    name: str = "mlflow"
    tracking_uri: Optional[str] = None  #: null: the local file store outputs/mlruns
    experiment_name: Optional[str] = None  #: null: hppo-<command>
    run_name: Optional[str] = None  #: null: the run folder's name


#: the schema of each option of the groups with no registry (the plants, disturbances,
#: estimators and controllers are registered: :mod:`hppo.config.registry`)
GROUP_SCHEMAS: dict[str, dict[str, type]] = {
    "task": {"task": TaskConfig},
    "experiment": {"experiment": ExperimentConfig},
    "ppo": {"ppo": PPOConfig},
    "logger": {"tensorboard": TensorBoardLoggerConfig, "mlflow": MLflowLoggerConfig},
    "hparams_search": {"search": SearchConfig},  # hppo tune's presets
}
