"""Run folders: the command line and environment written beside every result."""

from __future__ import annotations

import json
import platform
import shlex
import sys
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
