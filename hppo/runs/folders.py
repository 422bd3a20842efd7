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


def json_safe(value: Any) -> Any:
    """``value`` with every NaN or infinite number as None (JSON's null), all the way down.

    NumPy scalars become Python numbers; JSON has no NaN, and a bare ``NaN`` in a file makes
    it unreadable to most JSON readers.
    """
    import math

    if hasattr(value, "item") and not hasattr(value, "__len__"):  # a NumPy scalar
        value = value.item()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def write_json(path: str | Path, value: Any) -> None:
    """``value`` as strict JSON (:func:`json_safe`: null for NaN), written aside and renamed."""
    import os

    p = Path(path)
    tmp = p.with_name(f".{p.name}.tmp")
    tmp.write_text(json.dumps(json_safe(value), indent=2, default=str, allow_nan=False) + "\n")
    os.replace(tmp, p)


#: the file that reserves a run folder for one command (:func:`reserve`)
RESERVED = ".hppo-reserved"

#: what every command writes first into its run folder (its reservation, Hydra's ``.hydra/``
#: and ``multirun.yaml``, :func:`write_run_info`'s files), and a saved model's metadata
RUN_MARKERS: tuple[str, ...] = (
    RESERVED, ".hydra", "multirun.yaml", "command.txt", "run_info.json", "model_meta.json",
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
    import os
    import tempfile

    p = Path(folder).expanduser()
    limit = os.pathconf("/", "PC_NAME_MAX") if hasattr(os, "pathconf") else 255
    long = next((part for part in p.parts if len(part.encode()) > limit), None)
    if long is not None:
        return (
            f"{what}: a folder name of {len(long.encode())} bytes ({long[:24]}...) is "
            f"longer than the {limit} the file system allows: choose a shorter name"
        )
    found = holds_run(p)
    holder = _holder(p, running=True) if RESERVED in found else None
    if holder is not None:
        return (
            f"{what}={str(folder)!r} is taken by another hppo command ({holder}); two "
            f"commands never write into one folder: choose a new folder (or leave {what} to "
            "its timestamped default)"
        )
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


#: the folders this process reserved (:func:`reserve`), as :func:`release` may give them up
_RESERVED_HERE: set[Path] = set()
#: what a command writes into its run folder before its task starts (Hydra's ``.hydra/``
#: and job log, :func:`write_run_info`'s files): :func:`release` removes them
_BEFORE_THE_TASK = (".hydra", "command.txt", "run_info.json", "multirun.yaml")


def reserve(folder: str | Path, command: str, what: str = "hydra.run.dir") -> None:
    """Take ``folder`` for ``command``, atomically, before anything is written there.

    The folder (and its parents) is made if needed, then :data:`RESERVED` created in it
    with ``O_CREAT | O_EXCL``: of two commands given one folder, exactly one gets it.  The
    file holds this process's id and command, and what it found there, so :func:`release`
    removes only what the command made.  It stays in a run folder once the run has started
    (a run folder's marker, :data:`RUN_MARKERS`).

    Raises
    ------
    FileExistsError
        One line naming the folder and who has it, if another command reserved it first.
    """
    import os

    p = Path(folder).expanduser()
    made = [str(d) for d in reversed([p, *p.parents]) if not d.exists()]
    p.mkdir(parents=True, exist_ok=True)
    existed = sorted(c.name for c in p.iterdir())
    try:
        fd = os.open(p / RESERVED, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
    except FileExistsError:
        import time

        holder = _holder(p)
        for _ in range(25):  # the winner of a race may not have written its record yet
            if holder is not None:
                break
            time.sleep(0.02)
            holder = _holder(p)
        holder = holder or "an earlier hppo command"
        raise FileExistsError(
            f"{what}={str(folder)!r} is taken by another hppo command ({holder}); two "
            "commands never write into one folder: choose a new folder"
        ) from None
    record = {"pid": os.getpid(), "host": platform.node(), "command": command, "made": made,
              "existed": existed}  # fmt: skip
    with os.fdopen(fd, "w") as fh:
        fh.write(json.dumps(record) + "\n")
        fh.flush()
        os.fsync(fh.fileno())
    _RESERVED_HERE.add(p.resolve())


def _holder(folder: Path, running: bool = False) -> str | None:
    """Who reserved ``folder`` (``pid N on <host>: <command>``), if its reservation is readable.

    ``running``: only if that process may still run (it does on this machine, or it ran on
    another one), else None.
    """
    import os

    try:
        record = json.loads((folder / RESERVED).read_text())
        pid, host, command = int(record["pid"]), str(record["host"]), str(record["command"])
    except (OSError, ValueError, KeyError, TypeError):
        return None
    if running and host == platform.node():
        if pid == os.getpid():  # an earlier command of this process: it has ended
            return None
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return None
        except OSError:  # someone else's process: it runs
            pass
    return f"pid {pid} on {host}: {command}"


def release(folder: str | Path, *, refused: bool) -> None:
    """Give up this process's reservation of ``folder`` (:func:`reserve`); else do nothing.

    ``refused`` (the command stopped before its task ran, or its task refused the input):
    what the command wrote before the task (:data:`_BEFORE_THE_TASK`, Hydra's job log) goes
    too, and the folders :func:`reserve` made, if nothing else is in them.  Only what was
    not there before the reservation is removed.
    """
    import shutil

    p = Path(folder).expanduser()
    if p.resolve() not in _RESERVED_HERE:
        return
    _RESERVED_HERE.discard(p.resolve())
    try:
        record = json.loads((p / RESERVED).read_text())
    except (OSError, ValueError):
        return
    (p / RESERVED).unlink(missing_ok=True)
    if not refused:
        return
    existed = set(record.get("existed", ()))
    for c in list(p.iterdir()) if p.is_dir() else []:
        if c.name in existed or not (c.name in _BEFORE_THE_TASK or c.suffix == ".log"):
            continue
        if c.is_dir() and not c.is_symlink():
            shutil.rmtree(c, ignore_errors=True)
        else:
            c.unlink(missing_ok=True)
    for d in reversed(record.get("made", [])):  # the innermost first
        try:
            Path(d).rmdir()  # only if empty
        except OSError:
            break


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
