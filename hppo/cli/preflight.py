"""The command line, checked before Hydra runs it (and writes anything): one line if bad.

:func:`preflight` composes the config once (bad groups, keys, values), then checks the
logger, the folder the run or the sweep will write, a resumed run's overrides and, for
one run, the first value checks of the command's task (:mod:`hppo.cli.checks`);
:func:`hppo.cli.main.run_hydra` prints what it finds as ``hppo <command>: error: ...``.
A command line that only prints (:func:`prints_only`: ``--cfg``, ``--help``, ...) is
not checked.  Hydra's and OmegaConf's composition errors are shortened to one
informative line (an unknown option names the choices, a misspelt key the nearest); so are
a sweep's bad values (each job composed first) and ``--key value`` written for ``key=value``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import itertools
import math
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def _choices(options: Any) -> list[str]:
    """A config group's options a user can choose: hppo's ``schema_*`` bases left out."""
    return sorted(o for o in options or [] if not o.startswith("schema_"))


def _explain_compose_error(e: BaseException) -> str:
    """Hydra/OmegaConf composition errors, shortened to one informative line."""
    from hydra.errors import MissingConfigException

    if isinstance(e, MissingConfigException):
        opts = _choices(e.options)
        name = str(e.missing_cfg_file or "")
        group, _, option = name.rpartition("/")
        if group and opts:
            return f"unknown {group} {option!r}; choose one of {', '.join(opts)}"
    cause = e.__cause__
    msg = str(getattr(cause, "msg", ""))
    wrong = (re.match(r"Value '(.*)' of type '\w+' could not be converted to (\w+)", msg)
             or re.match(r"Value '(.*)' is not a valid (bool)", msg))  # fmt: skip
    if wrong and getattr(cause, "full_key", None):
        kind = {"Integer": "a whole number", "Float": "a number", "bool": "true or false"}
        want = kind.get(wrong.group(2), wrong.group(2))
        return f"{cause.full_key}={wrong.group(1)!r}: {cause.full_key} must be {want}"  # type: ignore[union-attr]
    key = getattr(cause, "key", None)
    otype = getattr(cause, "object_type", None)
    if key is not None and otype is not None and dataclasses.is_dataclass(otype):
        import difflib

        fields = [f.name for f in dataclasses.fields(otype)]
        if key not in fields:
            full = getattr(cause, "full_key", key)
            near = difflib.get_close_matches(str(key), fields, n=1)
            hint = f"did you mean {near[0]!r}? " if near else ""
            if full in ("controller.balancer", "controller.switch"):  # a switched controller's
                hint = ("a switched controller's: give controller=hybrid or controller=energy "
                        "first (a model's own, with model=); ")  # fmt: skip
            return f"unknown key {full!r}; {hint}valid keys here: {', '.join(fields)}"
    foreign = re.match(r"In '([\w-]+)/([\w.-]+)': ConfigKeyError raised while composing "
                       r"config:\s+Key '(\w+)' not in '(\w+)'", str(e))  # fmt: skip
    if foreign:  # an option written for another command (experiment=realaigym_performance)
        from hppo.config.commands import COMMAND_SCHEMAS

        group, option, key, schema = foreign.groups()
        mine = [c for c, s in COMMAND_SCHEMAS.items() if s.__name__ == schema]
        readers = [c for c, s in COMMAND_SCHEMAS.items()
                   if key in {f.name for f in dataclasses.fields(s)}]  # fmt: skip
        if mine and readers:
            return (f"{group}={option} sets {key!r}, which hppo {mine[0]} does not read: the "
                    f"option is for hppo {' or hppo '.join(readers)}")  # fmt: skip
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


#: Hydra's modes, of which a command line takes one (short and long names)
_MODES = {"-m": "--multirun", "--multirun": "--multirun", "-r": "--run", "--run": "--run",
          "-c": "--cfg", "--cfg": "--cfg", "-i": "--info", "--info": "--info",
          "-sc": "--shell-completion", "--shell-completion": "--shell-completion"}  # fmt: skip


def mode_clash(args: list[str]) -> str | None:
    """Two of Hydra's modes on one command line (``-m --cfg job``): the one-line error."""
    modes = sorted({_MODES[a.split("=")[0]] for a in args if a.split("=")[0] in _MODES})
    if len(modes) < 2:
        return None
    cfg_sweep = modes == ["--cfg", "--multirun"]
    hint = " (--cfg prints one job's config: drop -m to see it)" if cfg_sweep else ""
    return (f"{' and '.join(modes)} together: give one of --run, --multirun, --cfg, --info, "
            f"--shell-completion{hint}")  # fmt: skip


def prints_only(args: list[str]) -> bool:
    """The command line has a Hydra flag that prints something and runs nothing."""
    return any(a.split("=")[0] in _NO_RUN_FLAGS for a in args if a.startswith("-"))


#: Hydra's own flags (``hppo <command> --help`` lists them); any other ``--key`` is a slip
HYDRA_FLAGS = (*_NO_RUN_FLAGS, "-m", "--multirun", "--package", "-p", "--config-dir", "-cd",
               "--config-path", "-cp", "--config-name", "-cn", "--resolve", "--run", "-r",
               "--experimental-rerun", "--version")  # fmt: skip
#: the most sweep jobs whose configs are composed before the sweep starts, to find a bad value
MAX_CHECKED_JOBS = 16
#: Hydra's flags that take a value (the next argument, or after ``=``), by their long names
_VALUE_FLAGS = {"--config-dir": "--config-dir", "-cd": "--config-dir",
                "--config-path": "--config-path", "-cp": "--config-path",
                "--config-name": "--config-name", "-cn": "--config-name",
                "--package": "--package", "-p": "--package",
                "--experimental-rerun": "--experimental-rerun"}  # fmt: skip


def split_args(args: list[str]) -> tuple[dict[str, str | None], list[str]]:
    """The command line as Hydra's flags (long name: value or None) and the overrides.

    ``--config-dir X``, ``--config-dir=X`` and ``-cd X`` all give ``{"--config-dir": "X"}``;
    a flag's value is not an override.
    """
    flags: dict[str, str | None] = {}
    plain: list[str] = []
    it = iter(args)
    for a in it:
        if not a.startswith("-"):
            plain.append(a)
            continue
        name, eq, value = a.partition("=")
        if name in _VALUE_FLAGS:
            flags[_VALUE_FLAGS[name]] = value if eq else next(it, None)
        else:
            flags[name] = value if eq else None
    return flags, plain


@contextlib.contextmanager
def hydra_for(config_dir: str | None) -> Iterator[None]:
    """Hydra initialised as ``hppo`` runs it: hppo's configs, and ``--config-dir`` first.

    The folder is searched before hppo's own configs, as Hydra's ``--config-dir`` does
    (``hydra._internal.utils.run_hydra``).  Raises ValueError when it is not a folder.
    """
    from hydra import initialize_config_module
    from hydra.core.global_hydra import GlobalHydra

    GlobalHydra.instance().clear()
    if config_dir is None:
        with initialize_config_module("hppo.conf", version_base="1.3"):
            yield
        return
    folder = Path(config_dir).expanduser().absolute()
    if not folder.is_dir():
        raise ValueError(
            f"--config-dir {config_dir!r} is not a folder: give the folder of your "
            "config files (e.g. --config-dir my_conf, holding plant/my_plant.yaml)"
        )
    from hydra import version
    from hydra._internal.hydra import Hydra
    from hydra._internal.utils import create_automatic_config_search_path
    from hydra.core.config_search_path import SearchPathQuery

    version.setbase("1.3")
    search = create_automatic_config_search_path(None, "hppo.conf.app", None)
    search.prepend(provider="command-line", path=f"file://{folder}",
                   anchor=SearchPathQuery(provider="schema"))  # fmt: skip
    Hydra.create_main_hydra2(task_name="app", config_search_path=search)
    try:
        yield
    finally:
        GlobalHydra.instance().clear()


def _dashed_setting(args: list[str]) -> str | None:
    """``--plant acrobot`` (argparse's habit): one line saying how hppo takes settings."""
    for i, a in enumerate(args):
        if not a.startswith("--") or a.split("=")[0] in HYDRA_FLAGS:
            continue
        key, eq, value = a[2:].partition("=")
        if not eq:
            nxt = args[i + 1] if i + 1 < len(args) else ""
            value = nxt if nxt and not nxt.startswith("-") and "=" not in nxt else "<value>"
        return f"{a!r} is not a flag: settings are key=value; did you mean {key}={value}?"
    return None


def _bad_sweep_value(cmd: str, fixed: list[str], parsed: list[Any]) -> str | None:
    """A swept value no job can compose with (``-m controller=lqr,smcc``): its one line.

    Each job's config is composed and given the command's first value checks
    (:mod:`hppo.cli.checks`), for sweeps of up to :data:`MAX_CHECKED_JOBS` jobs; a value
    is bad when every job that has it fails (a key of one swept plant is fine in its own
    jobs).  Sweeps that Hydra expands lazily (``interval``, ``glob``) or larger ones are
    left to their jobs; a sweep with no values (``seed=range(0,-3)``) runs no job: refused.
    """
    from hydra import compose

    from hppo.cli.checks import check

    swept: list[tuple[str, list[str]]] = []
    for o in parsed:
        if not o.is_sweep_override():
            continue
        try:
            values = list(o.sweep_string_iterator())
        except Exception:  # an interval or a glob: no list of values
            return None
        if not values:
            return (f"-m {o.input_line}: the sweep has no values, so no job would run; give "
                    "it one or more")  # fmt: skip
        swept.append((o.get_key_element(), values))
    if not swept or math.prod(len(v) for _, v in swept) > MAX_CHECKED_JOBS:
        return None
    # a value that does not compose first (-m controller=lqr,smcc: smcc), then a bad value.
    # Every job is composed first; a job's checks (which may design a controller and import
    # what that needs) run only when its verdict is needed
    jobs: list[tuple[list[tuple[str, str]], Any]] = []
    errors: tuple[dict[tuple[str, str], str], ...] = ({}, {})
    for combo in itertools.product(*(v for _, v in swept)):
        job = [(k, v) for (k, _), v in zip(swept, combo)]
        overrides = [*fixed, *(f"{k}={v}" for k, v in job)]
        try:
            jobs.append((job, compose(cmd, overrides=overrides)))
        except Exception as e:
            null = _null_component(parsed, _undotted(cmd, overrides))
            if null:  # a fixed setting's: the sweep's values are not to blame
                return null
            for kv in job:
                errors[0].setdefault(kv, _explain_compose_error(e))
    verdicts: dict[int, str | None] = {}

    def problem(i: int) -> str | None:
        if i not in verdicts:
            verdicts[i] = check(cmd, jobs[i][1])
        return verdicts[i]

    def good(kv: tuple[str, str]) -> bool:  # a job with it composes and passes
        return any(kv in job and problem(i) is None for i, (job, _) in enumerate(jobs))

    for kind, found in enumerate(errors):
        if kind == 1:  # every job checked now, the first failure of each value kept
            for i, (job, _) in enumerate(jobs):
                failed = problem(i)
                if failed is not None:
                    for kv in job:
                        found.setdefault(kv, failed)
        for key, values in swept:
            for v in values:
                if (key, v) in found and not good((key, v)):
                    return f"-m {key}={v} (a value of the sweep): {found[(key, v)]}"
    return None


def _unread_add(cmd: str, parsed: list[Any], cfg: Any) -> str | None:
    """``+foo=1``: a key no schema has, added, that nothing would read (a silent no-op)."""
    from omegaconf import OmegaConf

    for o in parsed:
        key = str(o.key_or_group)
        if not o.is_add() or key.startswith("hydra") or o.is_sweep_override():
            continue
        if OmegaConf.is_config(OmegaConf.select(cfg, key, default=None)):
            continue  # a group (+experiment=...) or a whole section: its schema checks it
        parent, _, leaf = key.rpartition(".")
        node = cfg if not parent else OmegaConf.select(cfg, parent, default=None)
        kind = None if node is None else OmegaConf.get_type(node)
        if kind is not None and dataclasses.is_dataclass(kind):
            fields = [f.name for f in dataclasses.fields(kind)]
            if leaf not in fields:
                where = f"{parent} " if parent else f"hppo {cmd} "
                return (f"+{key}: {where}has no key {leaf!r}, so nothing would read it; "
                        f"its keys: {', '.join(fields)}")  # fmt: skip
    return None


def _resume_conflict(cmd: str, plain: list[str], fixed: list[str],
                     config_dir: str | None) -> str | None:  # fmt: skip
    """``train resume=<run> plant.pole_mass=2`` that does not compose: the resume's own line.

    The overrides are composed against train's defaults (the acrobot), not the run's
    plant; what resume refuses (any change to the run) is the error to report.
    """
    from hydra import compose

    from hppo.config.resume import SAFE_ON_RESUME, check_resume_overrides

    def key(o: str) -> str:
        return o.split("=")[0].lstrip("+~").split(".")[0].split("@")[0]

    safe = [o for o in fixed if key(o) in SAFE_ON_RESUME or key(o) == "hydra"]
    if cmd != "train" or not any(key(o) == "resume" for o in safe):
        return None
    try:
        with hydra_for(config_dir):
            cfg = compose(cmd, overrides=safe)
        check_resume_overrides(plain, cfg)
    except ValueError as e:  # the conflict (or the run cannot be read): its one line
        return str(e)
    except Exception:  # another composition error: reported as it is
        return None
    return None


def _number_for_bool(parsed: list[Any], cfg: Any) -> str | None:
    """``plots=2``: a number other than 0 or 1 for a true/false key (OmegaConf takes it)."""
    from omegaconf import OmegaConf

    for o in parsed:
        if o.is_sweep_override() or o.is_delete() or str(o.key_or_group).startswith("hydra"):
            continue
        try:
            value = o.value()
        except Exception:  # not a plain value: nothing to say here
            continue
        if isinstance(value, bool) or not isinstance(value, int | float) or value in (0, 1):
            continue
        key = str(o.key_or_group)
        if isinstance(OmegaConf.select(cfg, key, default=None), bool):
            return f"{key}={value!r}: {key} must be true or false"
    return None


_UNSET = object()


def _undotted(name: str, fixed: list[str]) -> Any:
    """The config composed without the dotted settings of ``fixed`` (None if even that fails).

    Group choices stay, at a package too (``+disturbance@disturbance.pulses=pulses``).
    """
    from hydra import compose

    def dotted(o: str) -> bool:
        key = o.split("=")[0]
        return "." in key and "@" not in key

    try:
        return compose(name, overrides=[o for o in fixed if not dotted(o)],
                       return_hydra_config=True)  # fmt: skip
    except Exception:
        return None


def _null_component(parsed: list[Any], cfg: Any) -> str | None:
    """A setting below a section that is null here: its one line, with how to add it.

    ``disturbance.pulses.horizon=10`` when the run's disturbance has no ``pulses``:
    OmegaConf cannot set a key below a null section (its own error names neither), and
    ``disturbance.pulses={}`` leaves the section null: a silent no-op.  ``cfg`` is the
    config composed without the command line's dotted settings (or with all of them: the
    second case).
    """
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    if cfg is None:
        return None
    swept = {str(o.key_or_group) for o in parsed if o.is_sweep_override()}
    for o in parsed:
        if o.is_delete() or o.is_add():
            continue
        key = str(o.key_or_group)
        parts = key.split(".")
        if key.startswith("hydra") or len(parts) < 2:
            continue
        try:
            value = None if o.is_sweep_override() else o.value()
        except Exception:  # not a plain value
            continue
        prefixes = [".".join(parts[:i]) for i in range(1, len(parts))]
        if isinstance(value, dict):
            prefixes.append(key)
        for prefix in prefixes:
            null = OmegaConf.select(cfg, prefix, default=_UNSET) is None
            if prefix in swept:  # -m plant=acrobot,cartpole plant.input_limit=5 (compare)
                if not null:
                    continue
                # Hydra composes the sweep's fixed settings before its choices: a traceback
                return (f"{o.input_line}: {prefix} is null until the sweep chooses it, and a "
                        f"sweep's fixed settings are composed before its choices; run one "
                        f"sweep per {prefix} ({prefix}=<one> -m ...)")  # fmt: skip
            if not null:
                continue
            group, _, leaf = prefix.rpartition(".")
            loader = GlobalHydra.instance().config_loader()
            if not group:  # a whole group left null (compare's plant: both plants)
                options = "|".join(_choices(loader.get_group_options(leaf))) or "<value>"
                return (f"{o.input_line}: {leaf} is null here, so it has no {parts[1]!r} to "
                        f"set; choose one first: {leaf}={options} {o.input_line}")  # fmt: skip
            choice = OmegaConf.select(cfg, f"hydra.runtime.choices.{group}", default=None)
            where = f" ({group}={choice})" if choice else ""
            if leaf in loader.get_group_options(group):
                add = f"+{group}@{prefix}={leaf}"
                fix = (f"add it with {add}" if value == {} else
                       f"add it first, then set its keys: {add} {o.input_line}")  # fmt: skip
            else:
                fix = f"choose a {group} that has it"
            return f"{o.input_line}: {prefix} is null in this run's {group}{where}; {fix}"
    return None


def preflight(cmd: str, args: list[str], found: dict[str, Path]) -> str | None:
    """Check the command line before Hydra runs (and writes anything): one line if it is bad.

    Composes the config once (bad groups, keys, values), then checks the
    folder the run (or the sweep) will write: never one that holds a run,
    never one that cannot be written.  Once every check has passed, the folder is
    reserved (:func:`hppo.runs.folders.reserve`: of two commands given one folder, one
    gets it) and, resolved, goes into ``found["run"]`` (``found["sweep"]``), where Hydra
    is told to write.  ``hppo train resume=<run>``: overrides
    that would change the run are refused (:mod:`hppo.config.resume`).
    Last, for one run, the first value checks of the command's task
    (:mod:`hppo.cli.checks`: the plant, task, disturbance, ... it builds), before the
    task's module and its heavy imports.
    """
    from hydra import compose
    from hydra.core.global_hydra import GlobalHydra
    from hydra.core.override_parser.overrides_parser import OverridesParser

    problem = mode_clash(args)
    if problem:
        return problem
    if prints_only(args):
        return None
    problem = _dashed_setting(args)
    if problem:
        return problem
    given, plain = split_args(args)
    if "--config-path" in given:  # another primary config folder: Hydra composes it
        return None
    config_dir, name = given.get("--config-dir"), given.get("--config-name") or cmd
    flags = [f for f in given if f not in ("--config-dir", "--config-name")]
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
    try:
        with hydra_for(config_dir):
            if multirun:
                problem = _bad_sweep_value(name, fixed, parsed)
                if problem:
                    return problem
            try:
                cfg = compose(name, overrides=fixed, return_hydra_config=True)
            except Exception as e:  # composition errors of every kind
                # in a sweep the fixed overrides alone may not compose (a key of one swept
                # plant)
                if multirun:
                    return _null_component(parsed, _undotted(name, fixed))
                return (_resume_conflict(cmd, plain, fixed, config_dir)
                        or _null_component(parsed, _undotted(name, fixed))
                        or _explain_compose_error(e))  # fmt: skip
            problem = _null_component(parsed, cfg)
            if problem:
                return problem
    except ValueError as e:  # hydra_for: not a folder
        return str(e)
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
    problem = _unread_add(cmd, parsed, cfg) or _number_for_bool(parsed, cfg)
    if problem:
        return problem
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
    if problem is None and cmd == "train" and not multirun and cfg.get("resume"):
        from hppo.config.base import ConfigError
        from hppo.config.resume import check_resume_overrides

        try:
            check_resume_overrides(plain, cfg)
        except (ConfigError, ValueError) as e:
            problem = str(e)
    if problem is None and not multirun and not flags:
        # the task's first value checks (hppo.cli.checks), before its heavy imports, in the
        # configs the task sees (--config-dir: what `hppo tune` composes too); a sweep's
        # jobs fail one by one
        from hppo.cli.checks import check, task_config

        with hydra_for(config_dir):
            problem = check(cmd, task_config(cfg))
    if problem is None:  # last: the folder taken, atomically, before Hydra writes into it
        from hppo.runs.folders import reserve

        try:
            reserve(folder, " ".join(["hppo", cmd, *args]), where)
        except OSError as e:  # FileExistsError: another command took it first
            return str(e) if isinstance(e, FileExistsError) else (
                f"{where}={folder!r} cannot be made ({e.strerror or e}): choose a folder you "
                "can write")  # fmt: skip
        found["sweep" if multirun else "run"] = Path(folder)
    return problem
