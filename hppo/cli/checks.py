"""A command's first value checks, run before its task's module is imported.

A config error (a negative mass, a bad ``dt``, an unknown disturbance setting) is found
while the task builds its objects, after it has imported torch, Stable-Baselines3,
pandas and the rest: seconds before the one line it prints.  :func:`check` runs the
same checks first, with only the builders imported (numpy, omegaconf: the compiled
kernels, numba, are imported when something steps), so that line comes in under a second.

Each ``_<command>`` below is a *prefix* of its task's own checks: the same library
calls (:mod:`hppo.config.builders`, :func:`hppo.validation.count`,
:mod:`hppo.runs.resources`) in the task's order, so the first error found is the
one the task would report, with its message.  A prefix ends (:class:`_Rest`) where the
task's next check needs what is not imported here (a trained model, torch, the task's
own module) or where it guards a check that lives in the task's module; the task then
checks everything again as it always did.  Anything but a config error (ValueError,
OmegaConf's errors) is left to the task, which reports it in its own way.  When a task
changes the order of its checks, its prefix here follows (``tests/cli/test_checks.py``
compares the two on one bad value per check).

Not covered (checked by the task, seconds later): ``compare``'s memory check and what
follows it, and anything after a trained model is loaded.  Covered but not as cheap: what
a classical controller's design finds, and every check after it, costs python-control's
import (~1.5 s) on top (``evaluate`` and ``export`` check the estimator's settings before
the controller).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException


class _Rest(Exception):
    """The checks from here on are the task's."""


def _unless(cond: Callable[[], bool]) -> None:
    """Leave the rest to the task unless ``cond()`` holds (an error in it: leave it too)."""
    try:
        ok = bool(cond())
    except Exception:
        ok = False
    if not ok:
        raise _Rest


def _needs_no_model(cfg: DictConfig) -> bool:
    """:func:`~hppo.config.builders.config_controller` builds it without a model."""
    if str(cfg.controller.name) not in ("ppo", "hybrid"):
        return True
    return (cfg.get("model") or cfg.controller.get("model")) is None


def _evaluate(cfg: DictConfig) -> None:
    """:func:`hppo.commands.evaluate.evaluate_run` up to the simulation."""
    from hppo.config import builders
    from hppo.runs import resources
    from hppo.validation import count

    given = cfg.get("episodes")
    episodes = count("episodes", cfg.experiment.episodes if given is None else given)
    trajectories = count("experiment.trajectories", cfg.experiment.trajectories, 0)
    # builders.build_evaluation, step by step: a trained model is loaded with torch
    plant = builders.build_plant(cfg.plant)
    spec = builders.build_task(cfg.task)
    builders.build_disturbance(cfg.disturbance, plant)
    builders.build_estimator(cfg.get("estimator"))
    builders.refuse_balancer_from_hanging(cfg, spec)
    _unless(lambda: _needs_no_model(cfg))
    builders.config_controller(cfg, plant, spec)
    resources.require_memory(resources.evaluation_needs(plant, spec, episodes, trajectories))


def _train(cfg: DictConfig) -> None:
    """:func:`hppo.commands.train.run_train` up to its sizes' check."""
    from hppo.config import builders
    from hppo.config.commands import preset_training

    _unless(lambda: not cfg.get("resume"))  # the run's own config, checked by resume
    plant = builders.build_plant(cfg.plant)
    cfg = preset_training(cfg, plant)
    spec = builders.build_task(cfg.task)
    # EnvFactory: train's own checks of the controller and the action repeat come first
    _unless(lambda: str(cfg.controller.name) in ("ppo", "hybrid"))
    builders.check_shaping(OmegaConf.select(cfg, "shaping_bonus", default=None),
                           OmegaConf.select(cfg, "shaping_lookahead", default=None))  # fmt: skip
    repeat = OmegaConf.select(cfg, "action_repeat", default=None)
    _unless(lambda: repeat is None or int(repeat) >= 1)
    builders.check_balance_starts(spec, builders.build_disturbance(cfg.disturbance, plant))
    settings = builders.build_ppo_settings(cfg)
    from hppo.runs.resources import BUDGET_KEYS, check_training

    scenarios = OmegaConf.select(cfg, "eval_scenarios", default=None) or ()
    check_training(plant, settings, cfg.experiment.n_envs, cfg.eval_episodes, len(scenarios),
                   **{k: OmegaConf.select(cfg, k) for k in BUDGET_KEYS})  # fmt: skip
    from hppo.rl.stopping import check_stop_settings

    check_stop_settings(lambda key: OmegaConf.select(cfg, key, default=None))
    builders.check_scenarios(OmegaConf.select(cfg, "eval_scenarios", default=None))


def _linearize(cfg: DictConfig) -> None:
    """:func:`hppo.commands.linearize.run_linearize` up to the analysis."""
    from hppo.commands.linearize import _check_samples  # a light module
    from hppo.config import builders

    plant = builders.build_plant(cfg.plant)
    _check_samples(cfg, plant)


def _robustness(cfg: DictConfig) -> None:
    """:func:`hppo.commands.robustness.run_robustness` up to its runs."""
    from hppo.config import builders
    from hppo.evaluation.protocol import PROTOCOL_PLANTS, protocol_task

    protocol = builders.build_protocol(cfg.protocol)
    _unless(lambda: str(cfg.plant.name) in PROTOCOL_PLANTS)  # the task's message
    plant = builders.build_plant(cfg.plant)
    builders.refuse_balancer_from_hanging(cfg, protocol_task(protocol))
    _unless(lambda: _needs_no_model(cfg))
    builders.config_controller(cfg, plant, protocol_task(protocol))
    builders.build_estimator(cfg.get("estimator"))


def _export(cfg: DictConfig) -> None:
    """:func:`hppo.commands.export.run_export` up to the controller (no model given)."""
    import importlib.util

    from hppo.config import builders
    from hppo.task_spec import TaskSpec

    _unless(lambda: str(cfg.get("format", "onnx")) == "onnx")  # export.FORMATS
    _unless(lambda: importlib.util.find_spec("onnx") is not None)  # export imports it here
    _unless(lambda: cfg.get("model") is None)  # exported as it trained
    plant = builders.build_plant(cfg.plant)
    builders.build_estimator(cfg.get("estimator"))
    builders.config_controller(cfg, plant, TaskSpec(action="continuous"))


#: the prefix of each command's checks (``compare``: none, see the module's docstring)
def _compare(cfg: DictConfig) -> None:
    """:func:`hppo.commands.compare.run.run_compare` up to its memory check."""
    from hppo.config import builders

    builders.check_compare(cfg)


def _tune(cfg: DictConfig) -> None:
    """:func:`hppo.commands.tune.run_tune` up to its first trial, then that command's checks.

    The search, the config its trials share (the searched keys at the command's
    defaults) and the tuned command's own first checks on it: a bad value given to every
    trial stops here, not once per trial.
    """
    from hppo.config.search import check_search, command_config

    _unless(lambda: not cfg.get("resume"))  # the resumed run's search, checked by the task
    check_search(cfg.hparams_search)
    base = command_config(cfg.hparams_search, [str(o) for o in cfg.overrides])
    CHECKS[str(cfg.hparams_search.command)](base)


CHECKS: dict[str, Callable[[DictConfig], None]] = {
    "evaluate": _evaluate,
    "train": _train,
    "linearize": _linearize,
    "robustness": _robustness,
    "export": _export,
    "compare": _compare,
    "tune": _tune,
}


def check(cmd: str, cfg: DictConfig) -> str | None:
    """The error the task of ``cmd`` would report first for ``cfg``, else None.

    Of the checks the task runs first; the message unchanged.

    ``cfg`` is the command's composed config, without the ``hydra`` node, as the task
    receives it.  What the checks build is dropped; warnings are not shown (the task
    shows them when it builds the same objects).
    """
    fn = CHECKS.get(cmd)
    if fn is None:
        return None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            fn(cfg)
        except _Rest:
            return None
        except (ValueError, OmegaConfBaseException) as e:  # ConfigError is a ValueError
            return str(e)
        except Exception:  # not a config error: the task meets it again and says so
            return None
    return None


def task_config(cfg: DictConfig) -> DictConfig:
    """``cfg`` (composed with its ``hydra`` node) as Hydra hands it to the task."""
    import copy

    from omegaconf import open_dict, read_write

    out = copy.deepcopy(cfg)
    with read_write(out), open_dict(out):
        del out["hydra"]
    return out


__all__ = ["CHECKS", "check", "task_config"]
