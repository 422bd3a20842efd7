"""Run folders: the command line and environment written beside every result."""

from __future__ import annotations

import json
import platform
import shlex
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import hppo

_COMMAND: str | None = None


def set_command(cmd: str, args: list[str]) -> str:
    """Record the command being run (the CLI calls this before Hydra starts)."""
    global _COMMAND
    _COMMAND = " ".join(["hppo", cmd, *map(shlex.quote, args)])
    return _COMMAND


def command_line() -> str:
    """The command as the user typed it (``hppo <command> <overrides>``)."""
    if _COMMAND is not None:
        return _COMMAND
    argv = list(sys.argv) or ["hppo"]
    prog = Path(argv[0]).name
    if prog.startswith("hppo"):  # "hppo" or, while Hydra runs, "hppo <command>"
        return " ".join([prog, *map(shlex.quote, argv[1:])])
    return " ".join(shlex.quote(a) for a in argv)


def write_run_info(run_dir: Path, command: str, extra: dict[str, Any] | None = None) -> None:
    """Write ``command.txt`` and ``run_info.json`` (versions, machine) into ``run_dir``."""
    import numpy as np

    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "command.txt").write_text(command + "\n")
    info = {
        "command": command,
        "hppo_version": hppo.__version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "cpu_count": __import__("os").cpu_count(),
        **(extra or {}),
    }
    (run_dir / "run_info.json").write_text(json.dumps(info, indent=2) + "\n")


#: what every command writes first into its run folder (Hydra's ``.hydra/`` and
#: ``multirun.yaml``, :func:`write_run_info`'s files), and a saved model's metadata
RUN_MARKERS: tuple[str, ...] = (
    ".hydra", "multirun.yaml", "command.txt", "run_info.json", "model_meta.json",
)  # fmt: skip


def present(folder: str | Path, names: Iterable[str]) -> list[str]:
    """Those of ``names`` (files or folders) that exist in ``folder``."""
    p = Path(folder)
    return [n for n in names if (p / n).exists()] if p.is_dir() else []


def holds_run(folder: str | Path) -> list[str]:
    """The run markers (:data:`RUN_MARKERS`) in ``folder``: non-empty if it holds a run."""
    return present(folder, RUN_MARKERS)


def refuse_overwrite(run_dir: str | Path, outputs: Iterable[str], command: str, *,
                     held: str | None = None, fix: str = "use a new folder") -> None:  # fmt: skip
    """The guard of every command's task: nothing is overwritten.

    FileExistsError, before anything is written, if ``run_dir`` holds any of ``outputs``
    (what ``command`` writes there); no command overwrites a result.  ``held`` names what
    those files are (``train``: a training run), ``fix`` what to do instead.

    The CLI checks the run folder before Hydra writes into it (:func:`check_output_dir`);
    this guard also holds for a task called from Python.
    """
    existing = present(run_dir, outputs)
    if not existing:
        return
    if held is None:
        raise FileExistsError(
            f"{run_dir} already holds {existing}; {command} never overwrites, {fix}"
        )
    raise FileExistsError(
        f"{run_dir} already holds {held} ({', '.join(existing)}); {command} never writes "
        f"into one: {fix}"
    )


def check_output_dir(folder: str | Path, what: str = "hydra.run.dir") -> str | None:
    """Why ``folder`` cannot take a new run (holds one, or cannot be written), else None.

    Checks before anything is written: an existing run is never written into,
    and the nearest existing parent must accept a new folder (a probe folder is
    made there and removed at once, so a read-only disk or a file in the way is
    found, also when running as root).
    """
    import tempfile

    p = Path(folder).expanduser()
    found = holds_run(p)
    if found:
        return (
            f"{what}={str(folder)!r} already holds a run ({', '.join(found)}); hppo never "
            f"writes into an earlier run: choose a new folder (or leave {what} to its "
            "timestamped default)"
        )
    if p.exists() and not p.is_dir():
        return f"{what}={str(folder)!r} is a file, not a folder: choose a folder for the run"
    parent = p
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        return f"{what}={str(folder)!r} cannot be made: {str(parent)!r} is a file"
    try:
        tempfile.TemporaryDirectory(dir=parent, prefix=".hppo-probe-").cleanup()
    except OSError as e:
        return (
            f"{what}={str(folder)!r} cannot be written ({e.strerror or e} in {str(parent)!r}): "
            f"choose a folder you can write, e.g. {what}=outputs/<name>"
        )
    return None


def scheduler_job() -> str | None:
    """The scheduler's id of the job this process runs in (submitit, SLURM), else None."""
    import os

    try:
        import submitit

        env = submitit.JobEnvironment()
        if env.activated():
            return f"{env.cluster}:{env.job_id}"
    except Exception:  # submitit not installed, or not one of its jobs
        pass
    slurm = os.environ.get("SLURM_JOB_ID")
    return None if slurm is None else f"slurm:{slurm}"


def requeued(run_dir: str | Path) -> bool:
    """True if ``run_dir`` holds an earlier attempt of this very scheduler job.

    A preempted job that submitit (or SLURM) requeues runs again with the same
    arguments, so in the same folder; its ``run_info.json`` names the job.
    """
    job = scheduler_job()
    info = Path(run_dir) / "run_info.json"
    if job is None or not info.is_file():
        return False
    try:
        return json.loads(info.read_text()).get("scheduler_job") == job  # type: ignore[no-any-return]
    except (OSError, ValueError):
        return False
