"""PPO's settings: a documented dataclass and its presets (no torch: config checks import it).

Two presets:

``paper``
    The paper's hyper-parameters (section 4): rollout batch 2048 transitions
    (``n_steps * n_envs``), learning rate 3e-4, clip 0.2, 10 epochs per
    update, gamma 0.99, separate actor and critic (2 x 64, ReLU), running
    observation normalisation (VecNormalize).  Minibatch 64 and GAE lambda
    0.95 are SB3's defaults (the paper does not state them).
``tuned``
    Our guess, from three observations, not from a search:

    1. gamma 0.99 is a 1 s horizon (``dt / (1 - gamma)``) at the paper's
       control period of 0.01 s, shorter than a swing-up (1-3 s).  ``tuned``
       sets the horizon in *seconds*: ``gamma = 1 - dt / 2 s`` (0.995 at
       dt = 0.01 s, 0.99 at Gymnasium's 0.02 s), never below 0.99.
    2. RL-Zoo's tuned CartPole-v1/Acrobot-v1 PPO uses larger minibatches
       (256) and a smaller GAE lambda (0.8-0.94); we take 256 and 0.95 with
       the same rollout batch, which makes an update 4x cheaper in
       wall time on 2 cores at equal sample use.
    3. Reward normalisation (``norm_reward``) keeps the critic's targets on a
       unit scale across the tasks' very different reward ranges (+1 per
       step for balance, about -2..0 for the acrobot swing-up).

    Checked once against ``paper`` (cart-pole balance, Gymnasium preset,
    discrete, 8 envs, seed 0, 51k steps): both reach the 20-episode rolling
    mean return >= 475 at episode ~295 (paper 295, tuned 298), and tuned's
    final deterministic evaluation held all 8 episodes (500) where paper's
    fell to 294.  One seed: a starting point for ``hparams_search``, not a
    result.  (Wall times of that run: ``benchmarks/README.md``, "Measurement
    history".)

``balance``
    For the Gym balance task (cart-pole, ``gymnasium`` preset, discrete
    actions), chosen to reach a 20-episode rolling mean training return of
    475 in few *episodes*: small rollouts (128 transitions: 4 envs x 32
    steps) updated often and hard (20 epochs of minibatch 64, lr 1e-3,
    ``target_kl`` 0.02 to stop an epoch loop that moves too far), learning
    rate and clip decaying linearly over the budget, gamma 0.99, GAE 0.95.
    Found by a hand search, 5 seeds per setting, 50k steps, median
    episodes to converge ("never" counted as infinite): the ``paper`` preset
    270, ``tuned`` 327; 4 x 32 with gamma 0.98 and GAE 0.8 161 (constant lr)
    and 109 (linear, but 2 of 5 seeds never converged); gamma 0.99 with GAE
    0.8: 169; gamma 0.99 with GAE 0.95 (this preset): 89, 117, 122, 126,
    137 -> 122, every seed converging.  With 1 env (rollouts 64 or 128) or
    8 envs x 32 (RL-Zoo's CartPole-v1 values) 3 of 5 seeds did not converge.
    Budget 50k: the linear schedule ties the decay to ``total_steps``.

>>> s = PPOSettings.from_preset("paper")
>>> s.n_steps(n_envs=8), s.gamma, s.pi_layers
(256, 0.99, (64, 64))
"""

from __future__ import annotations

import dataclasses
import re
from typing import Any

from hppo.validation import positive

PRESETS: tuple[str, ...] = ("paper", "tuned", "balance")
SCHEDULES: tuple[str, ...] = ("constant", "linear")
#: how PPO's update runs: SB3's torch code, or the same update compiled (hppo.rl.compiled_update)
UPDATES: tuple[str, ...] = ("torch", "compiled")
#: the policies' activations, by name (the torch modules: :data:`hppo.rl.ppo.ACTIVATIONS`)
ACTIVATION_NAMES: tuple[str, ...] = ("relu", "tanh")
#: what ``ppo.device`` may name: a torch device type, optionally with an index
_DEVICE = re.compile(r"^(cpu|cuda|mps|xpu|meta|auto)(:\d+)?$")


def _check_update(update: str) -> str:
    if update not in UPDATES:
        raise ValueError(f"ppo update must be one of {UPDATES}, got {update!r}")
    return update


@dataclasses.dataclass(frozen=True)
class PPOSettings:
    """PPO hyper-parameters (SB3 names where they exist).

    ``None`` in ``gamma`` means "from the control period" (the ``tuned``
    rule ``max(0.99, 1 - dt / horizon)``); :meth:`resolved` fills it in.
    """

    preset: str = "paper"
    #: transitions per update, n_steps * n_envs (must divide by n_envs)
    rollout_batch: int = 2048
    batch_size: int = 64  #: minibatch size
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float | None = 0.99
    #: with gamma None: discount horizon [s], gamma = 1 - dt / horizon (>= 0.99)
    horizon: float = 2.0
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    target_kl: float | None = None
    #: constant | linear: learning rate and clip range decay linearly to 0 over the
    #: budget (RL-Zoo's ``lin_`` values) with ``linear``
    schedule: str = "constant"
    pi_layers: tuple[int, ...] = (64, 64)
    vf_layers: tuple[int, ...] = (64, 64)
    activation: str = "relu"  #: relu | tanh
    norm_obs: bool = True
    norm_reward: bool = False
    clip_obs: float = 10.0
    device: str = "cpu"
    #: compiled (the default): the rollouts' forward pass and the update compiled
    #: (:mod:`hppo.rl.compiled_rollouts`, :mod:`hppo.rl.compiled_update`; learning-equivalent
    #: to SB3's, measured in ``benchmarks/update_equivalence.py``); torch: SB3's own code
    #: (bit-identical to SB3)
    update: str = "compiled"

    def __post_init__(self) -> None:
        """Check every setting (preset, schedule, activation, sizes, coefficients, layers, device).

        Each bad one raises a one-line ValueError naming it.
        """
        _check_update(self.update)
        if self.preset not in PRESETS and self.preset != "custom":
            raise ValueError(
                f"ppo preset must be one of {[*PRESETS, 'custom']}, got {self.preset!r}"
            )
        if self.schedule not in SCHEDULES:
            raise ValueError(f"ppo schedule must be one of {SCHEDULES}, got {self.schedule!r}")
        if self.activation not in ACTIVATION_NAMES:
            raise ValueError(
                f"ppo activation must be one of {sorted(ACTIVATION_NAMES)}, got {self.activation!r}"
            )
        if self.rollout_batch < 2:
            raise ValueError(f"ppo rollout_batch must be >= 2, got {self.rollout_batch}")
        if not 1 <= self.batch_size <= self.rollout_batch:
            raise ValueError(
                f"ppo batch_size must be in [1, rollout_batch={self.rollout_batch}], "
                f"got {self.batch_size}"
            )
        if self.gamma is not None and not 0 < self.gamma <= 1:
            raise ValueError(f"ppo gamma must be in (0, 1], got {self.gamma}")
        if not self.horizon > 0:
            raise ValueError(f"ppo horizon must be > 0 s, got {self.horizon}")
        if positive("ppo learning_rate", self.learning_rate) > 1:
            raise ValueError(f"ppo learning_rate must be at most 1, got {self.learning_rate}")
        if positive("ppo clip_range", self.clip_range) > 1:
            raise ValueError(f"ppo clip_range must be at most 1 (a ratio's change), got "
                             f"{self.clip_range}")  # fmt: skip
        positive("ppo max_grad_norm", self.max_grad_norm)
        positive("ppo clip_obs", self.clip_obs)
        for name in ("ent_coef", "vf_coef"):  # a loss weight of 1e308 overflows to NaN
            if positive(f"ppo {name}", getattr(self, name), allow_zero=True) > 1e3:
                raise ValueError(f"ppo {name} must be at most 1000, got {getattr(self, name)}")
        if self.target_kl is not None:
            positive("ppo target_kl", self.target_kl)
        if not 0 <= self.gae_lambda <= 1:
            raise ValueError(f"ppo gae_lambda must be in [0, 1], got {self.gae_lambda}")
        if self.n_epochs < 1:
            raise ValueError(f"ppo n_epochs must be >= 1, got {self.n_epochs}")
        for name in ("pi_layers", "vf_layers"):
            layers = getattr(self, name)
            if not all(1 <= n <= 100_000 for n in layers):
                raise ValueError(f"ppo {name} must be layer widths in [1, 100000], got "
                                 f"{list(layers)}")  # fmt: skip
        if not isinstance(self.device, str) or not _DEVICE.match(self.device):
            raise ValueError(
                f"ppo device must be a torch device such as cpu or cuda, got {self.device!r}"
            )

    @classmethod
    def from_preset(cls, preset: str | None = None, **overrides: Any) -> PPOSettings:
        """The preset's settings with ``overrides``.

        ``preset`` None: the class's default, ``paper``; None values in ``overrides`` are
        ignored.
        """
        preset = cls.preset if preset is None else preset
        base: dict[str, Any] = {"preset": preset}
        if preset == "tuned":
            base.update(gamma=None, horizon=2.0, batch_size=256, gae_lambda=0.95, norm_reward=True)
        elif preset == "balance":
            base.update(rollout_batch=128, batch_size=64, n_epochs=20, learning_rate=1e-3,
                        gamma=0.99, gae_lambda=0.95, target_kl=0.02, schedule="linear")  # fmt: skip
        elif preset not in PRESETS:
            raise ValueError(f"ppo preset must be one of {list(PRESETS)}, got {preset!r}")
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(overrides) - fields)
        if unknown:
            raise ValueError(f"ppo: unknown setting(s) {unknown}; valid: {sorted(fields)}")
        for k, v in overrides.items():
            if v is None and k not in ("gamma", "target_kl"):
                continue
            if k in ("pi_layers", "vf_layers"):
                v = tuple(int(n) for n in v)
            base[k] = v
        return cls(**base)

    def n_steps(self, n_envs: int) -> int:
        """Steps per env per rollout, ``rollout_batch / n_envs``."""
        if n_envs < 1 or self.rollout_batch % n_envs:
            raise ValueError(
                f"ppo rollout_batch ({self.rollout_batch}) must be a multiple of "
                f"n_envs ({n_envs}); change experiment.n_envs or ppo.rollout_batch"
            )
        return self.rollout_batch // n_envs

    def gamma_for(self, dt: float) -> float:
        """The discount at control period ``dt`` [s]."""
        if self.gamma is not None:
            return float(self.gamma)
        return max(0.99, 1.0 - dt / self.horizon)

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain data (the layer widths as lists), for the model's meta."""
        d = dataclasses.asdict(self)
        d["pi_layers"] = list(self.pi_layers)
        d["vf_layers"] = list(self.vf_layers)
        return d
