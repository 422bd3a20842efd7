"""The ``hppo`` command: parse, compose the Hydra config, call hppo.commands.

Subcommands map to primary configs in ``hppo.conf`` (``conf/`` in the
checkout): ``hppo evaluate plant=acrobot`` composes ``evaluate.yaml`` with the
override ``plant=acrobot``.  Everything after the subcommand is passed to
Hydra, so ``-m`` (multirun), ``--cfg job``, ``--help`` and sweeps work as in
any Hydra app.  Bad input (an unknown plant, a misspelt key, a negative mass)
ends with one line ``hppo <command>: error: ...`` and exit status 2.
"""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

USAGE = """\
usage: hppo <command> [key=value ...] [hydra flags]

commands:
  train       train PPO alone or inside the hybrid    hppo train plant=acrobot controller=hybrid
  evaluate    evaluate a controller over N episodes   hppo evaluate disturbance=impulse
  compare     the paper's Tables 1 and 2, measured    hppo compare seeds=5
  linearize   python-control checks behind the gains  hppo linearize plant=acrobot
  robustness  RealAIGym's robustness score            hppo robustness controller=lqr
  export      a controller for a robot (ONNX + JSON)  hppo export model=outputs/train/<run>/best
  tune        an Optuna study of a command's runs     hppo tune hparams_search=smc_gains
  report      aggregate a sweep folder                hppo report outputs/multirun/...

`hppo <command> --help` lists its config groups and settings; `--cfg job` prints the
composed config; `-m` runs a Hydra sweep.
"""

COMMANDS = ("train", "evaluate", "compare", "linearize", "robustness", "export", "tune",
            "report")  # fmt: skip


def _fail(cmd: str, msg: str) -> int:
    first = " ".join(str(msg).split())  # one line
    print(f"{' '.join(['hppo', cmd]).strip()}: error: {first}", file=sys.stderr)
    return 2


#: the Hydra task of each command: (module in hppo.commands, function)
TASKS: dict[str, tuple[str, str]] = {
    "train": ("train", "run_train"),
    "evaluate": ("evaluate", "run_evaluate"),
    "compare": ("compare.run", "run_compare"),
    "linearize": ("linearize", "run_linearize"),
    "robustness": ("robustness", "run_robustness"),
    "export": ("export", "run_export"),
    "tune": ("tune", "run_tune"),
}


def _task(cmd: str) -> Callable[..., Any]:
    """Import the module the command needs; an import error surfaces as itself."""
    import importlib

    module, function = TASKS[cmd]
    fn: Callable[..., Any] = getattr(importlib.import_module(f"hppo.commands.{module}"),
                                     function)  # fmt: skip
    return fn


def _explain_compose_error(e: BaseException) -> str:
    """Hydra/OmegaConf composition errors, shortened to one informative line."""
    from hydra.errors import MissingConfigException

    if isinstance(e, MissingConfigException):
        opts = [o for o in (e.options or []) if not o.startswith("schema_")]
        name = str(e.missing_cfg_file or "")
        group, _, option = name.rpartition("/")
        if group and opts:
            return f"unknown {group} {option!r}; choose one of {', '.join(sorted(opts))}"
    cause = e.__cause__
    key = getattr(cause, "key", None)
    otype = getattr(cause, "object_type", None)
    if key is not None and otype is not None and dataclasses.is_dataclass(otype):
        import difflib

        fields = [f.name for f in dataclasses.fields(otype)]
        if key not in fields:
            full = getattr(cause, "full_key", key)
            near = difflib.get_close_matches(str(key), fields, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            return f"unknown key {full!r}; {hint}valid keys here: {', '.join(fields)}"
    text = str(e)
    if cause is not None and str(cause) not in text:
        text = f"{text} {cause}"
    lines = [ln.strip() for ln in text.splitlines()]
    keep = [
        ln for ln in lines
        if ln and not ln.startswith(("full_key", "object_type", "reference_type"))
        and "To append to your config" not in ln
    ]  # fmt: skip
    return " ".join(keep)


#: Hydra flags that print something and run nothing
_NO_RUN_FLAGS = ("--cfg", "-c", "--help", "-h", "--hydra-help", "--info", "-i",
                 "--shell-completion", "-sc")  # fmt: skip


def _prints_only(args: list[str]) -> bool:
    """The command line has a Hydra flag that prints something and runs nothing."""
    return any(a.split("=")[0] in _NO_RUN_FLAGS for a in args if a.startswith("-"))


def _preflight(cmd: str, args: list[str], found: dict[str, Path]) -> str | None:
    """Check the command line before Hydra runs (and writes anything): one line if it is bad.

    Composes the config once (bad groups, keys, values), then checks the
    folder the run (or the sweep) will write: never one that holds a run,
    never one that cannot be written (a sweep's folder, resolved, goes into
    ``found["sweep"]``).  ``hppo train resume=<run>``: overrides
    that would change the run are refused (:mod:`hppo.config.resume`).
    Last, for one run, the first value checks of the command's task
    (:mod:`hppo.cli.checks`: the plant, task, disturbance, ... it builds), before the
    task's module and its heavy imports.
    """
    from hydra import compose, initialize_config_module
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    if _prints_only(args):
        return None
    flags = [a.split("=")[0] for a in args if a.startswith("-")]
    plain = [a for a in args if not a.startswith("-")]
    try:
        parsed = OverridesParser.create().parse_overrides(plain)
    except Exception as e:  # hydra's OverrideParseException
        return f"cannot read the command line: {_explain_compose_error(e)}"
    multirun = "-m" in flags or "--multirun" in flags
    sweeps = [o.input_line for o in parsed if o.is_sweep_override()]
    if sweeps and not multirun:
        return (f"{sweeps[0]!r} sweeps over values: add -m to run one job per value, or "
                "write a list as key=[a,b]")  # fmt: skip
    fixed = [str(o.input_line) for o in parsed if not o.is_sweep_override()]
    GlobalHydra.instance().clear()
    try:
        with initialize_config_module("hppo.conf", version_base="1.3"):
            cfg = compose(cmd, overrides=fixed, return_hydra_config=True)
    except Exception as e:  # composition errors of every kind
        # in a sweep the fixed overrides alone may not compose (a key of one swept plant)
        return None if multirun else _explain_compose_error(e)
    finally:
        GlobalHydra.instance().clear()
    from omegaconf import OmegaConf

    try:
        ours = OmegaConf.masked_copy(cfg, [str(k) for k in cfg if k != "hydra"])
        missing = sorted(OmegaConf.missing_keys(ours))
    except Exception as e:  # an interpolation that does not resolve
        return _explain_compose_error(e)
    if missing:
        return (f"{', '.join(missing)} must be given (it has no value), e.g. "
                f"{missing[0]}=<choice>")  # fmt: skip
    for key in ("seed", "eval_seed"):
        seed = ours.get(key)
        if isinstance(seed, int) and not 0 <= seed < 2**32:
            return f"{key} must be in [0, 2**32), got {seed}"
    from hppo.runs.tracking import check_logger

    problem = check_logger(ours)  # logger=mlflow without MLflow installed: before any work
    if problem:
        return problem
    from hppo.runs.folders import check_output_dir

    mode = cfg.hydra.get("mode")
    multirun = multirun or getattr(mode, "name", mode) == "MULTIRUN"
    where = "hydra.sweep.dir" if multirun else "hydra.run.dir"
    folder = str(cfg.hydra.sweep.dir if multirun else cfg.hydra.run.dir)
    problem = check_output_dir(folder, where)
    if multirun:
        found["sweep"] = Path(folder)
    if problem is None and cmd == "train" and not multirun and cfg.get("resume"):
        from hppo.config.base import ConfigError
        from hppo.config.resume import check_resume_overrides

        try:
            check_resume_overrides(plain, cfg)
        except (ConfigError, ValueError) as e:
            problem = str(e)
    if problem is None and not multirun and not flags:
        # the task's first value checks (hppo.cli.checks), before its heavy imports; a sweep's
        # jobs fail one by one, and a flag (--config-dir, -cn, ...) may change what is composed
        from hppo.cli.checks import check, task_config

        problem = check(cmd, task_config(cfg))
    return problem


def share_config_store() -> None:
    """Let copies of Hydra's config repository share its one ConfigStore.

    Hydra 1.3 deep-copies the repository, and with it the whole ConfigStore (every schema,
    Hydra's own and its plugins'), each time it composes or lists a group: ~0.1 s a copy,
    100 copies for ``--help`` (one per config group).  The copy is never written to (the
    store's ``load`` returns copies of its nodes), and Hydra's main branch reads
    ``ConfigStore.instance()`` instead of keeping a copy (facebookresearch/hydra#2928).
    """
    from hydra.core.config_store import ConfigStore

    def same(self: ConfigStore, memo: dict[int, Any]) -> ConfigStore:
        return self

    setattr(ConfigStore, "__deepcopy__", same)  # noqa: B010


def run_hydra(cmd: str, args: list[str]) -> int:
    """Run ``cmd``'s Hydra task with the arguments ``args``; returns the exit status.

    0 on success; 2 for bad input (one line ``hppo <command>: error: ...``) or when jobs of a
    sweep failed; 1 for an internal error (a bug); 128 + the signal's number when interrupted.
    With an ``objective`` metric the task returns the float an Optuna sweeper optimises.
    """
    share_config_store()
    import hydra
    from hydra.core.hydra_config import HydraConfig
    from omegaconf import DictConfig, open_dict
    from omegaconf.errors import OmegaConfBaseException

    from hppo.config.commands import register_configs
    from hppo.runs.folders import set_command, write_run_info

    register_configs()
    found: dict[str, Path] = {}
    problem = _preflight(cmd, args, found)
    if problem:
        return _fail(cmd, problem)
    sweep = found.get("sweep")
    # the task's module (torch, Stable-Baselines3, the compiled kernels, ...) only for a run:
    # --help, --cfg and the like print without it
    run_task = None if _prints_only(args) else _task(cmd)
    command = set_command(cmd, args)
    status: dict[str, int] = {"code": 0}

    def task(cfg: DictConfig) -> Any:
        from hppo.config.base import ConfigError
        from hppo.runs.folders import requeued, scheduler_job

        run_dir = Path(HydraConfig.get().runtime.output_dir)
        if cmd == "train" and requeued(run_dir) and (run_dir / "checkpoints").is_dir():
            # a preempted job run again (submitit requeues it with the same arguments)
            with open_dict(cfg):
                cfg.resume = str(run_dir)
        write_run_info(run_dir, command, {"scheduler_job": scheduler_job()})
        mode = HydraConfig.get().mode
        multirun = mode is not None and mode.name == "MULTIRUN"
        objective = cfg.get("objective")
        metric = None if objective is None else objective.get("metric")
        try:
            result = (run_task or _task(cmd))(cfg, run_dir)
        except (ConfigError, ValueError, FileExistsError, OmegaConfBaseException) as e:
            status["code"] = _fail(cmd, str(e))
            if not multirun:
                return None
            from hppo.runs.objective import write_job_error  # pandas: only when needed

            # `hppo report` lists the job with this reason; the others go on, and the
            # sweep ends by counting the failed jobs (_failed_jobs, any launcher)
            write_job_error(run_dir, e)
            return None if metric is None else float(objective.penalty)  # Optuna goes on
        except Exception as e:
            if multirun:
                from hppo.runs.objective import write_job_error

                write_job_error(run_dir, e)
            if os.environ.get("HYDRA_FULL_ERROR") == "1":
                raise
            # a bug, not bad input: one line that says so, the traceback on request
            status["code"] = 1
            print(f"hppo {cmd}: internal error: {type(e).__name__}: "
                  f"{' '.join(str(e).split())[:500]} (a bug in hppo: please report it; "
                  "HYDRA_FULL_ERROR=1 shows the traceback)", file=sys.stderr)  # fmt: skip
            return None if metric is None or not multirun else float(objective.penalty)
        by = result.get("interrupted_by") if isinstance(result, dict) else None
        if by is not None:  # the shell's convention: 128 + the signal's number
            status["code"] = 128 + int(getattr(signal, str(by), signal.SIGINT))
        if metric is None:
            return result
        from hppo.runs.objective import objective_value

        try:  # the float an Optuna sweeper optimises
            return objective_value(result, str(metric), penalty=float(objective.penalty),
                                   success_weight=float(objective.success_weight))  # fmt: skip
        except ValueError as e:  # a misspelt metric: stop the sweep
            status["code"] = _fail(cmd, str(e))
            if not multirun:
                return None
            raise

    main = hydra.main(config_path="pkg://hppo.conf", config_name=cmd, version_base="1.3")(task)
    old = sys.argv
    # the sweep folder as resolved here (its default has a timestamp): known after the sweep
    sys.argv = [f"hppo {cmd}", *args, *([f"hydra.sweep.dir={sweep}"] if sweep else [])]
    _ran["job"] = run_task is not None
    try:
        main()
    except KeyboardInterrupt as e:  # before or after training (train handles its own)
        signum = int(getattr(e, "signum", signal.SIGINT))
        print(f"hppo {cmd}: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + signum
    finally:
        sys.argv = old
    if cmd == "robustness" and sweep is not None and sweep.is_dir():
        _compare_controllers(sweep)
    return _failed_jobs(cmd, sweep) or status["code"]


def _compare_controllers(sweep: Path) -> None:
    """After a robustness sweep: its report (``hppo report``), the scores side by side.

    A report that cannot be written costs one warning line (the sweep's jobs are done;
    failed jobs are counted by :func:`_failed_jobs`).
    """
    from hppo.cli.report import REPORT_ERRORS, one_line
    from hppo.reports.sweep_report import build_report

    try:
        res = build_report(sweep, sweep / "report")
    except REPORT_ERRORS as e:
        print(f"hppo robustness: warning: the sweep's report was not written ({one_line(e)}); "
              f"`hppo report {sweep}` tries again", file=sys.stderr)  # fmt: skip
        return
    table = sweep / "report" / "robustness_scores.csv"
    if table.is_file():
        print(f"robustness scores of {res['read']} jobs compared in {sweep / 'report'} "
              "(report.md, robustness_scores.csv / .png)")  # fmt: skip


def _failed_jobs(cmd: str, sweep: Path | None) -> int:
    """After a sweep: one line counting its failed jobs, and status 2 (else 0).

    Jobs of the joblib and submitit launchers run in other processes, so the
    count comes from the file every failed job writes (``write_job_error``).
    """
    from hppo.runs.objective import JOB_ERROR_FILE

    if sweep is None or not sweep.is_dir():
        return 0
    jobs = [p for p in sweep.iterdir() if p.is_dir() and p.name.isdigit()]
    failed = sum(1 for p in jobs if (p / JOB_ERROR_FILE).is_file())
    if not failed:
        return 0
    return _fail(cmd, f"{failed} of {len(jobs)} sweep jobs failed (the reasons are in their "
                      f"{JOB_ERROR_FILE}; `hppo report {sweep}` lists them)")  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """The ``hppo`` command on ``argv`` (default: ``sys.argv[1:]``); returns the exit status.

    ``-h``/``--help`` and ``-V``/``--version`` print and return 0; ``<command> --help`` prints
    the command's page without Hydra (:mod:`hppo.cli.help`); ``report`` runs
    :func:`hppo.cli.report.report_main`; the other commands run through :func:`run_hydra`.
    """
    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        from hppo.cli.help import groups_overview

        print(USAGE + groups_overview(), end="")
        return 0
    if args[0] in ("-V", "--version"):
        import hppo

        print(f"hppo {hppo.__version__}")
        return 0
    cmd, rest = args[0], args[1:]
    if cmd not in COMMANDS:
        return _fail("", f"unknown command {cmd!r}; choose one of {', '.join(COMMANDS)}")
    if any(a in ("-h", "--help") for a in rest) and cmd in TASKS:
        from hppo.cli.help import command_help  # no Hydra: ~0.1 s (Hydra's page: --hydra-help)

        print(command_help(cmd, rest), end="")
        return 0
    if cmd == "report":
        from hppo.cli.report import report_main

        _ran["job"] = True
        return report_main(rest)
    from hppo.cli.tune import hydra_args

    try:  # tune's command line for Hydra; the hparams_search presets' old syntax
        rest = hydra_args(cmd, rest)
    except ValueError as e:
        return _fail(cmd, str(e))
    return run_hydra(cmd, rest)


#: set when the command goes on past its checks to run something (see :func:`entry`)
_ran: dict[str, bool] = {"job": False}


def entry() -> None:
    """The ``hppo`` console script: :func:`main`, then exit with its status.

    When nothing ran past the checks, the objects the imports made are frozen
    (``gc.freeze``) rather than collected once more at the interpreter's exit (~0.3 s).
    """
    try:
        code = main()
    finally:  # also for Hydra's sys.exit after --help
        if not _ran["job"]:
            # nothing ran: the interpreter's last garbage collection would go over every
            # object the imports made (~0.3 s after numba's); freeze them instead
            import gc

            gc.freeze()
    sys.exit(code)


if __name__ == "__main__":
    entry()
