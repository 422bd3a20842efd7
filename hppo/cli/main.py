"""The ``hppo`` command: parse, compose the Hydra config, call hppo.commands.

Subcommands map to primary configs in ``hppo.conf`` (``conf/`` in the
checkout): ``hppo evaluate plant=acrobot`` composes ``evaluate.yaml`` with the
override ``plant=acrobot``.  Everything after the subcommand is passed to
Hydra, so ``-m`` (multirun), ``--cfg job``, ``--help`` and sweeps work as in
any Hydra app.  Bad input (an unknown plant, a misspelt key, a negative mass)
ends with one line ``hppo <command>: error: ...`` and exit status 2; the command line
is checked before Hydra runs it by :mod:`hppo.cli.preflight`.
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from hppo.cli.preflight import preflight, prints_only

USAGE = """\
usage: hppo <command> [key=value ...] [hydra flags]

commands:
  train       train PPO alone or inside the hybrid    hppo train plant=acrobot controller=hybrid
  evaluate    evaluate a controller over N episodes   hppo evaluate disturbance=impulse
  compare     the paper's Tables 1 and 2, measured    hppo compare seeds=5
  linearize   python-control checks behind the gains  hppo linearize plant=acrobot
  robustness  RealAIGym's robustness score            hppo robustness controller=energy
  export      a controller for a robot (ONNX + JSON)  hppo export model=outputs/train/<run>/best
  tune        an Optuna study of a command's runs     hppo tune hparams_search=smc_gains
  report      aggregate a sweep folder                hppo report outputs/multirun/...

`hppo <command> --help` lists its config groups and settings; `--cfg job` prints the
composed config; `-m` runs a Hydra sweep.
"""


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
#: every command: the Hydra tasks, and ``report`` (argparse, :mod:`hppo.cli.report`)
COMMANDS = (*TASKS, "report")


def _task(cmd: str) -> Callable[..., Any]:
    """Import the module the command needs; an import error surfaces as itself."""
    import importlib

    module, function = TASKS[cmd]
    fn: Callable[..., Any] = getattr(importlib.import_module(f"hppo.commands.{module}"),
                                     function)  # fmt: skip
    return fn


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
    problem = preflight(cmd, args, found)
    if problem:
        return _fail(cmd, problem)
    sweep, run = found.get("sweep"), found.get("run")
    # the task's module (torch, Stable-Baselines3, the compiled kernels, ...) only for a run:
    # --help, --cfg and the like print without it
    run_task = None if prints_only(args) else _task(cmd)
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
        status["started"] = 1
        try:
            result = (run_task or _task(cmd))(cfg, run_dir)
        except (ConfigError, ValueError, FileExistsError, OmegaConfBaseException) as e:
            status["code"] = status["refused"] = _fail(cmd, str(e))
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
    at = [f"hydra.sweep.dir={sweep}"] if sweep else []
    if run is not None:  # the folder reserved: Hydra would resolve its timestamp again
        at = [f"hydra.run.dir={_quoted(run)}"]
    sys.argv = [f"hppo {cmd}", *args, *at]
    _ran["job"] = run_task is not None
    try:
        main()
    except KeyboardInterrupt as e:  # before or after training (train handles its own)
        signum = int(getattr(e, "signum", signal.SIGINT))
        print(f"hppo {cmd}: interrupted ({signal.Signals(signum).name})", file=sys.stderr)
        return 128 + signum
    finally:
        sys.argv = old
        if run is not None and (status.get("refused") or not status.get("started")):
            from hppo.runs.folders import release

            release(run, refused=True)  # refused: no run, and no folder that looks like one
    if cmd == "robustness" and sweep is not None and sweep.is_dir():
        _compare_controllers(sweep)
    return _failed_jobs(cmd, sweep) or status["code"]


def _quoted(path: Path) -> str:
    """``path`` as a quoted Hydra override value (spaces, commas, ``=`` taken as they are).

    In Hydra's quoted values a backslash is literal except before a quote.
    """
    text = str(path).replace("'", "\\'")
    return f"'{text}'"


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
        if cmd != "robustness":  # robustness's sweep writes its report itself
            print(f"{len(jobs)} sweep jobs in {sweep}; their tables and figures side by side: "
                  f"hppo report {sweep}")  # fmt: skip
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
        import difflib

        near = difflib.get_close_matches(cmd.lower(), COMMANDS, n=1, cutoff=0.6)
        hint = f"did you mean {near[0]!r}? " if near else ""
        return _fail("", f"unknown command {cmd!r}; {hint}choose one of {', '.join(COMMANDS)}")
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
