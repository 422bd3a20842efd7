"""``hppo train resume=<run>``: continue a run as it was.

A resumed run takes plant, task, controller, disturbance, estimator, the PPO
settings, the seed and everything else from the run's own saved config (the
``config`` its model records in ``model_meta.json``), not from ``train``'s
defaults; only the settings in :data:`SAFE_ON_RESUME` (how long, how often it
checkpoints and evaluates, how it reports) may be given new values.  Any other
override that differs from the run is refused, by name, before anything is
written (:func:`check_resume_overrides`, called by the CLI before Hydra
starts); :func:`resumed_config` builds the config the resumed run trains with.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf

from hppo.config.plain import as_dict

#: what a resumed run may change, and why that is safe: none of it changes what is learned
SAFE_ON_RESUME: dict[str, str] = {
    "total_steps": "the budget: the run continues to it",
    "max_seconds": "a wall-clock limit for this session",
    "progress": "the progress bar",
    "checkpoint_every": "how often checkpoints are written",
    "eval_every": "how often the policy is evaluated",
    "eval_early": "the extra early evaluations",
    "eval_episodes": "the size of each evaluation",
    "eval_seed": "the evaluation's seeds",
    "eval_scenarios": "what the evaluation runs",
    "stop_metric": "the early-stop rule",
    "stop_at": "the early-stop bar",
    "stop_confirm": "the confirmation of a stop",
    "plateau_evals": "the stop on a plateaued evaluation curve",
    "plateau_delta": "what counts as a gain on that curve",
    "trust_model": "whether a pickled (old-format) checkpoint may be loaded",
    "logger": "where the run is tracked besides its folder (logger=mlflow)",
    "resume": "the run to continue",
}


class ResumeConflict(ValueError):
    """An override asks a resumed run to change what it learns."""


def resume_source(resume: str | Path) -> Path:
    """The model folder to resume from: the run's newest consistent checkpoint or final model.

    Consistent: saved at a rollout boundary with its training state
    (:func:`hppo.rl.checkpoints.is_consistent`), so the run continues exactly; the one with
    the most steps of those (a checkpoint before the run's own model of as many).  A run
    without any (an earlier hppo's) resumes from its model with the most steps.
    """
    from hppo.config.base import ConfigError
    from hppo.rl.checkpoints import is_consistent, latest_checkpoint
    from hppo.rl.model_format import MODEL_FILE, ModelFileError, is_model_folder, read_meta

    run = Path(resume).expanduser()
    cands = [p for p in (latest_checkpoint(run), run) if p is not None and is_model_folder(p)]
    if not cands:
        raise ConfigError(
            f"resume={str(resume)!r}: no model there nor in checkpoints/step_*/ "
            f"({MODEL_FILE}); give the run folder of an earlier `hppo train`"
        )
    cands = [p for p in cands if is_consistent(p)] or cands
    try:
        return max(cands, key=lambda p: int(read_meta(p).get("num_timesteps", -1)))
    except ModelFileError as e:
        raise ConfigError(f"resume={str(resume)!r}: {e}") from None


def saved_run(run: str | Path) -> tuple[DictConfig, dict[str, str], Path]:
    """The run's config, its Hydra group choices (may be empty) and the model it resumes from."""
    from hppo.rl.model_format import read_meta

    src = resume_source(str(run))
    meta = read_meta(src)
    if not isinstance(meta.get("config"), dict):
        from hppo.config.base import ConfigError

        raise ConfigError(
            f"resume={str(run)!r}: its model {src} records no training config "
            "(model_meta.json 'config'); it cannot be resumed as it was"
        )
    cfg = OmegaConf.create(meta["config"])
    assert isinstance(cfg, DictConfig)
    choices = dict(meta.get("choices") or {})
    run_root = src.parent.parent if src.parent.name == "checkpoints" else src
    hydra_yaml = run_root / ".hydra" / "hydra.yaml"
    if not choices and hydra_yaml.is_file():
        saved = OmegaConf.load(hydra_yaml)
        choices = as_dict(saved.hydra.runtime.choices, resolve=False)
    return cfg, {str(k): str(v) for k, v in choices.items()}, src


def _plain(value: Any) -> Any:
    if OmegaConf.is_config(value):
        return OmegaConf.to_container(value, resolve=True)
    return value


def _same(a: Any, b: Any) -> bool:
    return bool(json.dumps(_plain(a), sort_keys=True, default=str)
                == json.dumps(_plain(b), sort_keys=True, default=str))  # fmt: skip


def _key(override: Any) -> str:
    return str(override.key_or_group)


def conflicts(typed: list[str], composed: DictConfig, run_cfg: DictConfig,
              choices: dict[str, str]) -> list[str]:  # fmt: skip
    """``key=value (the run: ...)`` for each typed override that changes the run."""
    from hydra.core.override_parser.overrides_parser import OverridesParser

    out = []
    for o in OverridesParser.create().parse_overrides(typed):
        key = _key(o)
        if o.is_hydra_override() or key.split(".")[0] in SAFE_ON_RESUME:
            continue
        group = key.split("@")[0]
        ran_node = OmegaConf.select(run_cfg, group, default=None)
        if group in choices or ("." not in group and OmegaConf.is_dict(ran_node)):
            # a config group (plant=cartpole): the run's choice, else its node's name
            ran = choices.get(group)
            if ran is None and OmegaConf.is_dict(ran_node):
                ran = ran_node.get("name")
            if ran is None or str(o.value()) != str(ran):
                out.append(f"{o.input_line} (the run: {ran})")
            continue
        ran_value = OmegaConf.select(run_cfg, key, default="<absent>")
        new_value = OmegaConf.select(composed, key, default="<absent>")
        if o.is_delete() or not _same(ran_value, new_value):
            shown = _plain(ran_value)
            out.append(f"{o.input_line} (the run: {json.dumps(shown, default=str)})")
    return out


def check_resume_overrides(typed: list[str], composed: DictConfig) -> None:
    """Raise :class:`ResumeConflict` naming every typed override that differs from the run."""
    run = composed.get("resume")
    if not run:
        return
    run_cfg, choices, _ = saved_run(str(run))
    bad = conflicts(typed, composed, run_cfg, choices)
    if bad:
        raise ResumeConflict(
            f"resume={run} continues that run as it was, but {'; '.join(bad)}: drop "
            f"{'it' if len(bad) == 1 else 'them'} (on resume only "
            f"{', '.join(k for k in SAFE_ON_RESUME if k != 'resume')} may change), or "
            "start a new run without resume="
        )


def resumed_config(cfg: DictConfig, typed: list[str] | None) -> DictConfig:
    """The config a resumed run trains with: the run's own, with the safe settings given.

    ``typed`` are the overrides as typed (``hppo train resume=<run> total_steps=...``);
    None (called from Python, not the CLI) takes every safe setting from ``cfg``.
    """
    run_cfg, choices, _ = saved_run(str(cfg.resume))
    if typed is not None:
        from hydra.core.override_parser.overrides_parser import OverridesParser

        keys = {_key(o).split(".")[0] for o in OverridesParser.create().parse_overrides(typed)}
        bad = conflicts(typed, cfg, run_cfg, choices)
        if bad:
            raise ResumeConflict(f"resume={cfg.resume}: {'; '.join(bad)} differ from the run")
    else:
        keys = set(SAFE_ON_RESUME)
    out = OmegaConf.create(as_dict(run_cfg))
    assert isinstance(out, DictConfig)
    for key in SAFE_ON_RESUME:
        if key in keys and key in cfg:
            out[key] = _plain(cfg[key])
    out.resume = str(cfg.resume)
    return out
