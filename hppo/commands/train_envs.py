"""What ``hppo train`` trains on.

Its settings with the schema's defaults (:func:`setting`), the PPO period and the vector env
of PPO alone or of the hybrid (:class:`EnvFactory`).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

from omegaconf import DictConfig, OmegaConf
from stable_baselines3.common.vec_env import VecEnv

from hppo.config.base import ConfigError
from hppo.config.builders import (
    build_disturbance,
    build_estimator,
    check_balance_starts,
    check_shaping,
    eval_scenario,
)
from hppo.config.commands import ExperimentConfig, TrainConfig
from hppo.config.controllers import build_balancer, build_switch
from hppo.config.plain import as_dict
from hppo.config.schemas import BalancerConfig, SwitchConfig
from hppo.controllers.base import Controller
from hppo.controllers.switching import SwitchRule
from hppo.disturbances import Disturbance
from hppo.envs.tasks import TaskSpec
from hppo.envs.vector import BatchedVecEnv
from hppo.estimation import Estimator
from hppo.plants.base import Plant
from hppo.rl.hybrid_env import HybridVecEnv
from hppo.rl.train_evaluation import MixedEvaluation, PolicyEvaluation

#: the train schema's defaults (its ``experiment`` group's too), for keys a config lacks
_SCHEMA = OmegaConf.merge(
    OmegaConf.structured(TrainConfig), {"experiment": OmegaConf.structured(ExperimentConfig)}
)


_ABSENT = object()


def setting(cfg: DictConfig, key: str) -> Any:
    """``key`` of ``cfg``, or its default in the train schema if ``cfg`` lacks it.

    A null it has is kept: ``stop_at=null`` turns the stop rule off.
    """
    v = OmegaConf.select(cfg, key, default=_ABSENT)
    return OmegaConf.select(_SCHEMA, key, default=None) if v is _ABSENT else v


def controller_section(cfg: DictConfig) -> dict[str, Any]:
    """The config's controller section as a dict; a one-line error unless ppo or hybrid."""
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
        self.ctrl = controller_section(cfg)
        self.hybrid = self.ctrl["name"] == "hybrid"
        self.shaping = bool(setting(cfg, "shaping"))
        #: HybridVecEnv's bonus / lookahead, when the config sets them (else its defaults)
        given = {"bonus": setting(cfg, "shaping_bonus"),
                 "lookahead": setting(cfg, "shaping_lookahead")}  # fmt: skip
        try:
            check_shaping(given["bonus"], given["lookahead"])
        except ValueError as e:
            raise ConfigError(str(e)) from None
        self.shaping_kw = {k: float(v) for k, v in given.items() if v is not None}
        self.action_repeat = default_action_repeat(plant, spec, setting(cfg, "action_repeat"))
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

        names = setting(self.cfg, "eval_scenarios")
        if not names:
            return one(build_disturbance(self.cfg.disturbance, self.plant))
        return MixedEvaluation({str(n): one(eval_scenario(str(n))) for n in names})


# ------------------------------------------------------------------------------- train
